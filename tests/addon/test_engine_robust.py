"""Never crash, never silently wrong: view layers,
holdouts, stereo, what is not rendered, emission under UNLIT, the memory
budget, sample counts, Ctrl-C, non-finite vertices. The same on Blender 4.2."""
import importlib
import math
import os
import re
import signal

import bpy
import numpy as np
import OpenImageIO as oiio
import pytest

from test_engine import add_cube, add_light, read, render_to

MODULE = "bl_ext.user_default.tessera.addon"


def addon_module(name):
    return importlib.import_module(f"{MODULE}.{name}")


def layer_alpha(path):
    """{view layer: alpha plane} of a multilayer EXR."""
    img, names = read(path)
    return {n.split(".")[0]: img[..., i] for i, n in enumerate(names) if n.endswith("Combined.A")}


def new_collection(scene, name, *objects):
    coll = bpy.data.collections.new(name)
    scene.collection.children.link(coll)
    for obj in objects:
        for c in list(obj.users_collection):
            c.objects.unlink(obj)
        coll.objects.link(obj)
    return coll


def emission_material(color):
    mat = bpy.data.materials.new("Emit")
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.remove(nt.nodes["Principled BSDF"])
    em = nt.nodes.new("ShaderNodeEmission")
    em.inputs["Color"].default_value = (*color, 1)
    nt.links.new(em.outputs[0], nt.nodes["Material Output"].inputs["Surface"])
    return mat


def messages(capfd, needle):
    out = capfd.readouterr()
    return [line for line in (out.out + out.err).splitlines() if needle in line]


# ---------------------------------------------------------------- view layers, holdouts

def test_each_view_layer_gets_its_own_image(clean_scene, tmp_path):
    add_cube(clean_scene, location=(-1.5, 0, 1), name="Left")
    right = add_cube(clean_scene, location=(1.5, 0, 1), name="Right")
    new_collection(clean_scene, "Extra", right)
    second = clean_scene.view_layers.new("Second")
    second.layer_collection.children["Extra"].exclude = True
    second.use_pass_z = True
    clean_scene.view_layers[0].use_pass_z = False
    clean_scene.render.film_transparent = True
    render_to(clean_scene, tmp_path / "layers.exr", "OPEN_EXR_MULTILAYER")
    alpha = layer_alpha(tmp_path / "layers.exr")
    first_name = clean_scene.view_layers[0].name
    both, left_only = (alpha[first_name] > 0.5).mean(), (alpha["Second"] > 0.5).mean()
    assert left_only > 0.02, "the second layer is rendered"
    assert both > 1.6 * left_only, "the first layer has both cubes, the second one"
    _, names = read(tmp_path / "layers.exr")
    assert any(n.startswith("Second.") and "Depth" in n for n in names), "passes per layer"
    assert not any(n.startswith(first_name + ".") and "Depth" in n for n in names)


@pytest.mark.parametrize("how", ["collection", "object", "shader"])
def test_holdout_cuts_a_transparent_hole(clean_scene, tmp_path, how):
    add_cube(clean_scene, location=(0, 2, 1), name="Back", color=(0.9, 0.1, 0.1, 1))
    add_light(clean_scene, location=(0, -4, 3))
    bpy.ops.mesh.primitive_plane_add(size=0.7, location=(0, -1, 1), rotation=(math.pi / 2, 0, 0))
    front = bpy.context.active_object
    if how == "collection":
        new_collection(clean_scene, "Holdout", front)
        bpy.context.view_layer.layer_collection.children["Holdout"].holdout = True
    elif how == "object":
        front.is_holdout = True
    else:
        mat = bpy.data.materials.new("Hole")
        if bpy.app.version < (5, 0, 0):
            mat.use_nodes = True
        nt = mat.node_tree
        nt.nodes.remove(nt.nodes["Principled BSDF"])
        nt.links.new(nt.nodes.new("ShaderNodeHoldout").outputs[0], nt.nodes["Material Output"].inputs["Surface"])
        front.data.materials.append(mat)
    clean_scene.render.film_transparent = True
    clean_scene.tessera.aa = "NONE"
    render_to(clean_scene, tmp_path / "h.exr", "OPEN_EXR")
    img, _ = read(tmp_path / "h.exr")
    H, W = img.shape[:2]
    centre = img[H // 2 - 3:H // 2 + 3, W // 2 - 3:W // 2 + 3]
    assert np.all(centre == 0), "where the holdout is in front: transparent black"
    ring = img[..., 3] > 0.99
    assert ring.sum() > 100 and img[ring][:, 0].mean() > 0.2, "the cube shows around the hole"


# ---------------------------------------------------------------- stereo

def test_stereo_renders_both_eyes_where_workbench_does(clean_scene, tmp_path):
    bpy.ops.mesh.primitive_monkey_add(location=(0, 0, 1))
    clean_scene.render.film_transparent = True
    clean_scene.render.use_multiview = True
    clean_scene.render.views_format = "STEREO_3D"
    clean_scene.camera.data.stereo.interocular_distance = 0.5    # a visible parallax
    clean_scene.render.image_settings.views_format = "INDIVIDUAL"
    clean_scene.tessera.aa = "NONE"
    masks = {}
    for engine in ("TESSERA", "BLENDER_WORKBENCH"):
        clean_scene.render.engine = engine
        render_to(clean_scene, tmp_path / f"{engine}.png")
        masks[engine] = {eye: read(tmp_path / f"{engine}_{eye}.png")[0][..., 3] > 0.5 for eye in "LR"}
    t, w = masks["TESSERA"], masks["BLENDER_WORKBENCH"]
    assert t["L"].sum() > 200 and t["R"].sum() > 200, "both eyes are rendered"
    assert (t["L"] ^ t["R"]).sum() > 50, "from different cameras"
    for eye in "LR":
        iou = (t[eye] & w[eye]).sum() / (t[eye] | w[eye]).sum()
        assert iou > 0.95, (eye, iou)


# ---------------------------------------------------------------- what is not rendered

def _geometry_nodes_to(obj, node_type, socket_in, socket_out):
    ng = bpy.data.node_groups.new(node_type, "GeometryNodeTree")
    ng.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    ng.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    gi, go, node = ng.nodes.new("NodeGroupInput"), ng.nodes.new("NodeGroupOutput"), ng.nodes.new(node_type)
    ng.links.new(gi.outputs[0], node.inputs[socket_in])
    ng.links.new(node.outputs[socket_out], go.inputs[0])
    obj.modifiers.new("GN", "NODES").node_group = ng


def test_unsupported_objects_and_effects_are_named_once(clean_scene, tmp_path, capfd):
    add_cube(clean_scene, location=(0, 0, 1), name="Solid")
    add_light(clean_scene)
    _geometry_nodes_to(add_cube(clean_scene, location=(-2, 0, 1), name="Points"),
                       "GeometryNodeMeshToPoints", "Mesh", "Points")
    _geometry_nodes_to(add_cube(clean_scene, location=(2, 0, 1), name="Fog"),
                       "GeometryNodeMeshToVolume", "Mesh", "Volume")
    hair = bpy.data.objects.new("Hair", bpy.data.hair_curves.new("Hair"))
    hair.data.add_curves([4])
    clean_scene.collection.objects.link(hair)
    clean_scene.camera.data.dof.use_dof = True
    clean_scene.render.use_motion_blur = True
    capfd.readouterr()
    render_to(clean_scene, tmp_path / "u.png")
    lines = messages(capfd, "Tessera:")
    for needle in ("point clouds are not rendered: 1 object skipped ('Points')",
                   "volumes are not rendered: 1 object skipped ('Fog')",
                   "hair curves are not rendered: 1 object skipped ('Hair')",
                   "depth of field is not rendered", "motion blur is not rendered"):
        assert sum(needle in line for line in lines) == 1, (needle, lines)
    assert read(tmp_path / "u.png")[0][..., 0].max() > 0.2, "the rest renders"


@pytest.mark.parametrize("lighting", ["UNLIT", "BLINN_PHONG"])
def test_emission_only_material_shows_its_emission(clean_scene, tmp_path, lighting):
    bpy.ops.mesh.primitive_plane_add(size=6, location=(0, 0, 1), rotation=(1.4, 0, 0))
    bpy.context.active_object.data.materials.append(emission_material((0.2, 0.6, 0.9)))
    clean_scene.tessera.lighting = lighting
    clean_scene.render.film_transparent = True
    render_to(clean_scene, tmp_path / "e.exr", "OPEN_EXR")
    img, _ = read(tmp_path / "e.exr")
    covered = img[..., 3] > 0.999
    assert covered.mean() > 0.3
    assert np.allclose(img[covered][:, :3].mean(axis=0), (0.2, 0.6, 0.9), atol=0.01)


# ---------------------------------------------------------------- errors that mislead

def test_memory_budget_error_names_the_setting_once_and_writes_nothing(clean_scene, tmp_path, capfd):
    add_cube(clean_scene)
    clean_scene.render.resolution_x = clean_scene.render.resolution_y = 4096
    clean_scene.tessera.memory_budget = 0.25
    capfd.readouterr()
    with pytest.raises(RuntimeError, match=r"scene\.tessera\.memory_budget.*most of it is"):
        render_to(clean_scene, tmp_path / "big.png")
    assert len(messages(capfd, "over the memory budget")) == 1, "printed once"
    assert not (tmp_path / "big.png").exists()


def _large_textured_cube(scene, tmp_path, name="Cube"):
    path = str(tmp_path / "large.png")
    if not os.path.exists(path):
        out = oiio.ImageOutput.create(path)
        out.open(path, oiio.ImageSpec(4096, 4096, 3, "uint8"))
        out.write_image(np.zeros((4096, 4096, 3), np.uint8))
        out.close()
    image = bpy.data.images.get("large.png") or bpy.data.images.load(path)
    cube = add_cube(scene, name=name)
    nt = cube.data.materials[0].node_tree
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = image
    nt.links.new(tex.outputs["Color"], nt.nodes["Principled BSDF"].inputs["Base Color"])
    return cube, image


def test_memory_budget_is_checked_before_textures_are_loaded(clean_scene, tmp_path):
    _, image = _large_textured_cube(clean_scene, tmp_path)
    clean_scene.tessera.memory_budget = 0.1          # 4096^2 float RGBA with mips: 0.33 GiB
    with pytest.raises(RuntimeError, match=r"most of it is textures \(1 texture, the largest image 'large.png' "
                                           r"4096x4096 at 0\.33 GiB\)"):
        render_to(clean_scene, tmp_path / "t.png")
    assert not image.has_data, "the image was never loaded"
    clean_scene.tessera.memory_budget = 0.0          # automatic: renders
    assert render_to(clean_scene, tmp_path / "t.png") == {"FINISHED"}


def test_textures_of_objects_the_layer_does_not_render_do_not_count(clean_scene, tmp_path):
    add_cube(clean_scene, location=(0, 0, 1), name="Plain")
    hidden, image = _large_textured_cube(clean_scene, tmp_path, name="Elsewhere")
    new_collection(clean_scene, "Excluded", hidden)
    bpy.context.view_layer.layer_collection.children["Excluded"].exclude = True
    clean_scene.tessera.memory_budget = 0.1          # below the excluded cube's texture alone
    assert render_to(clean_scene, tmp_path / "x.png") == {"FINISHED"}
    assert not image.has_data


def test_automatic_budget_follows_the_machine(tessera_addon):
    budget = addon_module("export.budget")
    props = bpy.context.scene.tessera
    props.memory_budget = 0.0
    automatic = budget.budget_bytes(props)
    assert 0 < automatic <= 0.75 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") + 1
    props.memory_budget = 3.5
    assert budget.budget_bytes(props) == 3.5 * 2**30


@pytest.mark.parametrize("aa,given,used", [("SSAA", 8, 9), ("MSAA", 3, 2), ("MSAA", 12, 8), ("SSAA", 2, 4)])
def test_samples_invalid_for_the_mode_are_mapped_and_said(clean_scene, tmp_path, capfd, aa, given, used):
    add_cube(clean_scene)
    clean_scene.tessera.aa = aa
    clean_scene.tessera.aa_samples = given       # a script may set any pair
    capfd.readouterr()
    assert render_to(clean_scene, tmp_path / "s.png") == {"FINISHED"}
    assert len(messages(capfd, f"aa_samples {given} rendered as {used}")) == 1


def test_switching_the_mode_moves_samples_to_a_valid_count(tessera_addon):
    props = bpy.context.scene.tessera
    props.aa, props.aa_samples = "TAA", 12
    props.aa = "MSAA"
    assert props.aa_samples == 8
    props.aa = "SSAA"
    assert props.aa_samples == 9


def test_ctrl_c_is_a_cancel_without_traceback_or_file(clean_scene, tmp_path, capfd, monkeypatch):
    """A real SIGINT in the middle of the core's render, sent from its first
    progress report (between two batches of tiles): a timer a fixed time after
    render_pre raced the render, which now often ends sooner, and its signal
    then arrived in Blender's image write, after the engine had returned."""
    import tessera
    bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32, location=(0, 0, 1))
    clean_scene.render.resolution_x, clean_scene.render.resolution_y = 1920, 1080
    clean_scene.tessera.aa, clean_scene.tessera.aa_samples = "MSAA", 16
    real_render, sent = tessera.render, []

    def render_with_ctrl_c(*args, progress=None, **kwargs):
        def progress_then_ctrl_c(fraction):
            if progress is not None:
                progress(fraction)
            if not sent:
                sent.append(fraction)
                os.kill(os.getpid(), signal.SIGINT)   # what a terminal's Ctrl-C sends
        return real_render(*args, progress=progress_then_ctrl_c, **kwargs)

    monkeypatch.setattr(tessera, "render", render_with_ctrl_c)
    capfd.readouterr()
    with pytest.raises(RuntimeError, match="interrupted"):
        render_to(clean_scene, tmp_path / "i.png")
    assert sent and sent[0] < 1, f"the interrupt was not sent mid-render: {sent}"
    assert not (tmp_path / "i.png").exists()
    assert not messages(capfd, "Traceback")


# ---------------------------------------------------------------- one bad vertex

def test_non_finite_vertices_drop_only_their_triangles(clean_scene, tmp_path, capfd):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=10, y_subdivisions=10, size=4, location=(0, 0, 1),
                                    rotation=(1.4, 0, 0))
    grid = bpy.context.active_object
    grid.name = "Grid"
    grid.data.vertices[5].co = (float("nan"), 0, 0)
    grid.data.vertices[17].co = (0, float("nan"), 0)
    clean_scene.render.film_transparent = True
    capfd.readouterr()
    assert render_to(clean_scene, tmp_path / "n.png") == {"FINISHED"}
    lines = messages(capfd, "are not finite numbers")
    assert len(lines) == 1, lines
    found = re.search(r"mesh 'Grid': (\d+) of 200 triangles", lines[0])
    # an edge vertex is in 1 to 3 triangles, an inner one in 2 to 8, by how the quads are split
    assert found and 3 <= int(found.group(1)) <= 11, lines
    img = read(tmp_path / "n.png")[0]
    assert np.isfinite(img).all() and (img[..., 3] > 0.5).mean() > 0.3, "the rest of the grid renders"


def test_frame_written_in_bands_is_the_same_image(clean_scene, tmp_path):
    """Frames are written in bands of rows (each flipped into a reused buffer): every pass,
    with a border, the same whether a band is five rows or the whole frame."""
    add_cube(clean_scene)
    layer = clean_scene.view_layers[0]
    layer.use_pass_z = layer.use_pass_normal = layer.use_pass_uv = True
    clean_scene.render.use_border = True
    clean_scene.render.border_min_x, clean_scene.render.border_max_x = 0.1, 0.85
    clean_scene.render.border_min_y, clean_scene.render.border_max_y = 0.2, 0.9
    result = addon_module("result")
    saved = result.BAND_FLOATS
    try:
        result.BAND_FLOATS = 4 * 96 * 5          # five rows a band
        render_to(clean_scene, tmp_path / "bands.exr", "OPEN_EXR_MULTILAYER")
        result.BAND_FLOATS = 2**26               # the whole frame in one band
        render_to(clean_scene, tmp_path / "whole.exr", "OPEN_EXR_MULTILAYER")
    finally:
        result.BAND_FLOATS = saved
    (whole, names), bands = read(tmp_path / "whole.exr"), read(tmp_path / "bands.exr")[0]
    assert any(n.endswith("Depth.Z") for n in names) and any(n.endswith("UV.A") for n in names), names
    assert any(n.endswith("Normal.X") for n in names), names
    assert np.array_equal(whole, bands)
    assert (whole[..., 3] > 0.5).sum() > 100
