"""The render engine in headless Blender: registration, settings, rendering,
passes, errors, animation."""
import pathlib

import bpy
import numpy as np
import OpenImageIO as oiio
import pytest

from child_runs import exr_channels, multilayer_exr



def read(path):
    """All channels of an image; Blender 5 writes multilayer EXRs as one part per pass."""
    inp = oiio.ImageInput.open(str(path))
    assert inp, oiio.geterror()
    planes, names, part = [], [], 0
    try:
        while inp.seek_subimage(part, 0):
            planes.append(inp.read_image(part, 0, 0, inp.spec().nchannels, format="float"))
            names += list(inp.spec().channelnames)
            part += 1
    finally:
        inp.close()
    return np.concatenate(planes, axis=-1), names


def add_cube(scene, location=(0, 0, 1), name="Cube", color=(0.8, 0.2, 0.1, 1)):
    bpy.ops.mesh.primitive_cube_add(size=2, location=location)
    obj = bpy.context.active_object
    obj.name = name
    mat = bpy.data.materials.new(name + "Material")
    if bpy.app.version < (5, 0, 0):   # always on from Blender 5
        mat.use_nodes = True
    mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = color
    obj.data.materials.append(mat)
    return obj


def add_light(scene, kind="POINT", location=(3, -4, 5), energy=1000):
    light = bpy.data.objects.new(kind, bpy.data.lights.new(kind, kind))
    light.data.energy = energy
    light.location = location
    scene.collection.objects.link(light)
    return light


def render_to(scene, path, fmt="PNG"):
    scene.render.filepath = str(path)
    settings = scene.render.image_settings
    if fmt == "OPEN_EXR_MULTILAYER" and hasattr(settings, "media_type"):   # Blender 5: a media type
        settings.media_type = "MULTI_LAYER_IMAGE"
    settings.file_format = fmt
    result = bpy.ops.render.render(write_still=True)
    return result


def test_engine_is_registered_with_its_settings(tessera_addon):
    bpy.context.scene.render.engine = "TESSERA"   # an unknown engine id would raise TypeError
    assert bpy.context.scene.render.engine == "TESSERA"
    props = bpy.context.scene.tessera
    for name, values in (("lighting", {"BLINN_PHONG", "UNLIT"}), ("shading", {"FLAT", "GOURAUD", "PHONG"}),
                         ("texture_filter", {"NEAREST", "BILINEAR", "TRILINEAR", "ANISOTROPIC"}),
                         ("aa", {"NONE", "SSAA", "MSAA", "FXAA", "TAA"})):
        items = {i.identifier for i in props.bl_rna.properties[name].enum_items}
        assert items == values, name
    assert props.bl_rna.properties["aa_samples"].type == "INT"
    assert "TESSERA" in bpy.types.RENDER_PT_format.COMPAT_ENGINES
    assert "TESSERA" in bpy.types.DATA_PT_lens.COMPAT_ENGINES
    assert "TESSERA" in bpy.types.RENDER_PT_color_management.COMPAT_ENGINES


def test_disable_and_enable_twice(tessera_addon):
    MODULE = tessera_addon
    for _ in range(2):
        bpy.ops.preferences.addon_disable(module=MODULE)
        assert MODULE not in bpy.context.preferences.addons
        assert "TESSERA" not in bpy.types.RENDER_PT_format.COMPAT_ENGINES
        assert not hasattr(bpy.types.Scene, "tessera")
        bpy.ops.preferences.addon_enable(module=MODULE)
        assert MODULE in bpy.context.preferences.addons
        assert "TESSERA" in bpy.types.RENDER_PT_format.COMPAT_ENGINES
        assert hasattr(bpy.context.scene, "tessera")


def test_headless_render_writes_an_image(clean_scene, tmp_path):
    add_cube(clean_scene)
    add_light(clean_scene)
    clean_scene.tessera.aa = "MSAA"
    assert render_to(clean_scene, tmp_path / "cube.png") == {"FINISHED"}
    img, channels = read(tmp_path / "cube.png")
    assert img.shape[:2] == (72, 96)
    assert img[..., 0].max() > 0.3 and img.std() > 0.05     # a lit red cube, not a flat frame


@pytest.mark.parametrize("lighting,shading", [("UNLIT", "PHONG"), ("BLINN_PHONG", "FLAT"),
                                              ("BLINN_PHONG", "GOURAUD"), ("BLINN_PHONG", "PHONG")])
def test_every_mode_renders(clean_scene, tmp_path, lighting, shading):
    add_cube(clean_scene)
    add_light(clean_scene)
    clean_scene.tessera.lighting = lighting
    clean_scene.tessera.shading = shading
    clean_scene.render.film_transparent = True
    assert render_to(clean_scene, tmp_path / "m.exr", "OPEN_EXR") == {"FINISHED"}
    img, _ = read(tmp_path / "m.exr")
    covered = img[..., 3] > 0.99
    assert covered.sum() > 200
    if lighting == "UNLIT":   # base colour exactly
        assert np.allclose(img[covered][:, :3], [0.8, 0.2, 0.1], atol=1e-3)


def test_passes_are_written_to_a_multilayer_exr(clean_scene, tmp_path):
    add_cube(clean_scene)
    add_light(clean_scene)
    layer = clean_scene.view_layers[0]
    layer.use_pass_z = layer.use_pass_normal = layer.use_pass_uv = True
    clean_scene.tessera.aa = "NONE"
    assert render_to(clean_scene, tmp_path / "passes.exr", "OPEN_EXR_MULTILAYER") == {"FINISHED"}
    img, channels = read(tmp_path / "passes.exr")
    for wanted in ("Depth.Z", "Normal.X", "UV.U"):
        assert any(c.endswith(wanted) for c in channels), (wanted, channels)
    z = img[..., [i for i, c in enumerate(channels) if c.endswith("Depth.Z")][0]]
    # the cube's nearest face (y = -1) is 5 units from the camera along its axis: depth in (4.5, 7)
    centre = z[36, 48]
    assert 4.5 < centre < 7.5
    assert z.max() >= 1e9   # background
    normal = img[..., [i for i, c in enumerate(channels) if c.split(".")[-2:] in (["Normal", "X"], ["Normal", "Y"], ["Normal", "Z"])]]
    assert np.allclose(np.linalg.norm(normal[36, 48]), 1, atol=1e-4)


def test_render_region_is_honoured(clean_scene, tmp_path):
    add_cube(clean_scene)
    add_light(clean_scene)
    r = clean_scene.render
    r.use_border, r.use_crop_to_border = True, False
    r.border_min_x, r.border_max_x, r.border_min_y, r.border_max_y = 0.25, 0.75, 0.25, 0.75
    assert render_to(clean_scene, tmp_path / "border.exr", "OPEN_EXR") == {"FINISHED"}
    img, _ = read(tmp_path / "border.exr")
    assert img.shape[:2] == (72, 96)
    assert img[:10, :10, 3].max() == 0 and img[-10:, -10:, 3].max() == 0
    assert img[30:42, 40:56, 3].min() > 0.99


def test_a_missing_camera_is_an_error_not_a_traceback(clean_scene, tmp_path, capsys):
    add_cube(clean_scene)
    clean_scene.camera = None
    with pytest.raises(RuntimeError, match="camera"):
        render_to(clean_scene, tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


def test_animation_reexports_each_frame(clean_scene, tmp_path):
    cube = add_cube(clean_scene)
    add_light(clean_scene)
    clean_scene.frame_start, clean_scene.frame_end = 1, 3
    for frame, x in ((1, -2.0), (3, 2.0)):
        cube.location.x = x
        cube.keyframe_insert("location", frame=frame)
    clean_scene.render.filepath = str(tmp_path / "anim_")
    clean_scene.render.image_settings.file_format = "PNG"
    assert bpy.ops.render.render(animation=True) == {"FINISHED"}
    frames = [read(tmp_path / f"anim_{i:04d}.png")[0] for i in (1, 2, 3)]
    centroids = []
    for img in frames:
        mask = img[..., 0] > 0.2
        assert mask.sum() > 50
        centroids.append(np.nonzero(mask)[1].mean())
    assert centroids[0] < centroids[1] < centroids[2]     # the cube moves right in every frame


def test_taa_animation_carries_history_between_frames(clean_scene, tmp_path):
    cube = add_cube(clean_scene)
    add_light(clean_scene)
    clean_scene.tessera.aa = "TAA"
    clean_scene.tessera.aa_samples = 2
    clean_scene.tessera.taa_carry_history = True
    clean_scene.frame_start, clean_scene.frame_end = 1, 3
    cam = clean_scene.camera
    for frame, x in ((1, 0.0), (3, 0.3)):
        cam.location.x = x
        cam.keyframe_insert("location", frame=frame)
    clean_scene.render.filepath = str(tmp_path / "taa_")
    assert bpy.ops.render.render(animation=True) == {"FINISHED"}
    frames = [read(tmp_path / f"taa_{i:04d}.png")[0] for i in (1, 2, 3)]
    assert all(np.isfinite(f).all() and f[..., 0].max() > 0.2 for f in frames)


@pytest.mark.parametrize("aa,samples", [("SSAA", 4), ("MSAA", 8), ("FXAA", 1), ("TAA", 4)])
def test_every_anti_aliasing_mode_renders_from_the_add_on(clean_scene, tmp_path, aa, samples):
    add_cube(clean_scene)
    add_light(clean_scene)
    clean_scene.render.film_transparent = True
    clean_scene.tessera.aa, clean_scene.tessera.aa_samples = aa, samples
    assert render_to(clean_scene, tmp_path / "aa.exr", "OPEN_EXR") == {"FINISHED"}
    img, _ = read(tmp_path / "aa.exr")
    alpha = img[..., 3]
    assert np.isfinite(img).all() and (alpha > 0.99).sum() > 200
    if aa in ("SSAA", "MSAA", "TAA"):
        assert ((alpha > 0.01) & (alpha < 0.99)).any()   # fractional coverage on the edges


def test_index_passes_are_cycles_indexob_and_indexma(clean_scene, tmp_path):
    """A script written for Cycles switches on Object Index and Material Index and reads them from the
    multilayer EXR: each object's pass_index, each material's pass_index, 0 for background, never blended."""
    scene = clean_scene
    layer = scene.view_layers[0]
    layer.use_pass_object_index = layer.use_pass_material_index = True
    objects = []
    for i, x in enumerate((-1.2, 1.2)):
        bpy.ops.mesh.primitive_cube_add(size=1.6, location=(x, 0, 1))
        obj = bpy.context.object
        obj.pass_index = 300 + i * 30000            # above 255 (Blender keeps at most 32767)
        mat = bpy.data.materials.new(f"M{i}")
        mat.pass_index = 7 + i
        obj.data.materials.append(mat)
        objects.append(obj)
    scene.tessera.aa = "MSAA"
    multilayer_exr(scene, tmp_path / "idx.exr")
    bpy.ops.render.render(write_still=True)
    channels = exr_channels(tmp_path / "idx.exr")
    ob = next(v for n, v in channels.items() if n.endswith((".IndexOB.X", ".Object Index.X")))
    ma = next(v for n, v in channels.items() if n.endswith((".IndexMA.X", ".Material Index.X")))
    assert set(np.unique(ob)) == {0.0, 300.0, 30300.0}
    assert set(np.unique(ma)) == {0.0, 7.0, 8.0}
    assert ((ob == 300) == (ma == 7)).all() and ((ob == 30300) == (ma == 8)).all()


def scatter_cubes(obj, size):
    """A geometry-nodes modifier on ``obj`` putting a cube of ``size`` on each of its vertices."""
    tree = bpy.data.node_groups.new("Scatter", "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    inp, out = tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")
    to_points = tree.nodes.new("GeometryNodeMeshToPoints")
    cube = tree.nodes.new("GeometryNodeMeshCube")
    cube.inputs["Size"].default_value = (size, size, size)
    on_points = tree.nodes.new("GeometryNodeInstanceOnPoints")
    tree.links.new(inp.outputs[0], to_points.inputs["Mesh"])
    tree.links.new(to_points.outputs["Points"], on_points.inputs["Points"])
    tree.links.new(cube.outputs["Mesh"], on_points.inputs["Instance"])
    tree.links.new(on_points.outputs[0], out.inputs[0])
    obj.modifiers.new("scatter", "NODES").node_group = tree


def test_distance_and_instance_passes(clean_scene, tmp_path):
    """view_layer.tessera's passes: Distance (Euclidean, 1e10 for background) and InstanceID, one per
    depsgraph instance: two objects sharing one mesh get two ids, and so does each of a geometry-nodes
    instancer's instances (more than 300)."""
    scene = clean_scene
    layer = scene.view_layers[0]
    layer.use_pass_z = True
    layer.tessera.use_pass_distance = layer.tessera.use_pass_instance = True
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=(-1.5, 0, 1))
    first = bpy.context.object
    twin = first.copy()                                   # shares first's mesh
    twin.location = (-0.8, 0, 1)
    scene.collection.objects.link(twin)
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=20, y_subdivisions=15, size=2.0, location=(1.2, 0, 1),
                                    rotation=(1.5708, 0, 0))
    grid = bpy.context.object
    scatter_cubes(grid, 0.06)
    scene.render.resolution_x, scene.render.resolution_y = 480, 360
    multilayer_exr(scene, tmp_path / "ids.exr")
    bpy.ops.render.render(write_still=True)
    channels = exr_channels(tmp_path / "ids.exr")
    ids = next(v for n, v in channels.items() if n.endswith("InstanceID.X"))
    distance = next(v for n, v in channels.items() if n.endswith("Distance.Z"))
    depth = next(v for n, v in channels.items() if n.endswith("Depth.Z"))
    seen = set(np.unique(ids)) - {0.0}
    deps = bpy.context.evaluated_depsgraph_get()
    instances = sum(1 for inst in deps.object_instances if inst.object.type == "MESH" and inst.show_self)
    assert instances >= len(grid.data.vertices) + 2 > 300
    assert len(seen) >= 200 and 255 < max(seen) <= instances      # most seen, each its own id, above 255
    assert (ids == 0).any() and ((ids == 0) == (depth >= 1e10)).all()
    hit = depth < 1e10
    assert (distance[~hit] == 1e10).all() and (distance[hit] >= depth[hit] * (1 - 1e-6)).all()


def test_camera_space_normals(clean_scene, tmp_path):
    """NormalCamera: a wall facing the camera is (0, 0, 1) in the camera's axes (x right, y up, z to the
    camera), the ground below the view points up the image (+y), both rotations of the world Normal."""
    scene = clean_scene
    layer = scene.view_layers[0]
    layer.use_pass_normal = True
    layer.tessera.use_pass_normal_camera = True
    cam = scene.camera
    cam.location, cam.rotation_euler = (0.0, -6.0, 0.0), (1.5707963, 0.0, 0.0)   # looking along +y, level
    bpy.ops.mesh.primitive_plane_add(size=3.0, location=(0, 0, 0.6), rotation=(1.5707963, 0, 0))   # the wall
    bpy.ops.mesh.primitive_plane_add(size=20.0, location=(0, 0, -1.5))                           # the ground
    multilayer_exr(scene, tmp_path / "n.exr")
    scene.tessera.aa = "NONE"
    bpy.ops.render.render(write_still=True)
    ch = exr_channels(tmp_path / "n.exr")
    cam_n = np.stack([next(v for n, v in ch.items() if n.endswith(f"NormalCamera.{a}")) for a in "XYZ"], -1)
    world_n = np.stack([next(v for n, v in ch.items() if n.endswith(f"Normal.{a}")) for a in "XYZ"], -1)
    h, w = cam_n.shape[:2]
    facing = np.abs(cam_n[h // 2, w // 2])                  # the wall, at the image centre (either side)
    assert facing == pytest.approx((0.0, 0.0, 1.0), abs=1e-5)
    assert cam_n[h - 2, w // 2] == pytest.approx((0.0, 1.0, 0.0), abs=1e-5)   # the ground, bottom row
    assert world_n[h - 2, w // 2] == pytest.approx((0.0, 0.0, 1.0), abs=1e-5)
    assert np.allclose(np.linalg.norm(cam_n, axis=-1), np.linalg.norm(world_n, axis=-1), atol=1e-5)
