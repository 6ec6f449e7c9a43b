"""The sample .blend files in sample_blends/: each opens, holds what it is there
to test, finds its textures by relative path, and renders headless in Workbench;
and build_samples.py rebuilds the same scenes. No add-on needed."""
import importlib.util
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import bpy  # noqa: E402  (the main environment has Blender as a module)
import OpenImageIO as oiio  # noqa: E402
from mathutils import Vector  # noqa: E402  (exists only once bpy is imported)

REPO = pathlib.Path(__file__).resolve().parents[2]
SAMPLES = REPO / "sample_blends"
SCRIPT = SAMPLES / "build_samples.py"


def _scene_names():
    spec = importlib.util.spec_from_file_location("build_samples", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return list(mod.SCENES)


NAMES = _scene_names()


def open_blend(path):
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    return bpy.context.scene


@pytest.fixture(scope="module", autouse=True)
def _empty_file_afterwards():
    yield
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)


@pytest.fixture
def sample(request):
    return open_blend(SAMPLES / f"{request.param}.blend")


def image_nodes(mat):
    return [n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeTexImage"]


def base_color_image(mat):
    """The image linked straight into the Principled BSDF's Base Color, or None."""
    bsdf = mat.node_tree.nodes.get("Principled BSDF")
    links = bsdf.inputs["Base Color"].links
    if links and links[0].from_node.bl_idname == "ShaderNodeTexImage":
        return links[0].from_node
    return None


def read_png(path):
    inp = oiio.ImageInput.open(str(path))
    assert inp, oiio.geterror()
    try:
        return inp.read_image(format="uint8")
    finally:
        inp.close()


def pixel_size(scene, distance):
    """Width of one pixel, in metres, at `distance` in front of the scene camera."""
    cam = scene.camera.data
    fov = 2 * math.atan(cam.sensor_width / (2 * cam.lens))  # sensor fit AUTO, landscape
    return 2 * distance * math.tan(fov / 2) / scene.render.resolution_x


# --------------------------------------------------------------------------
# every file
# --------------------------------------------------------------------------

def test_every_scene_has_a_small_file():
    files = sorted(p.stem for p in SAMPLES.glob("*.blend"))
    assert files == sorted(NAMES)
    for name in NAMES:
        assert (SAMPLES / f"{name}.blend").stat().st_size < 512 * 1024, name


@pytest.mark.parametrize("sample", NAMES, indirect=True)
def test_common_setup(sample):
    scene = sample
    assert scene.camera is not None and scene.camera.type == "CAMERA"
    assert scene.world is not None
    assert scene.view_settings.view_transform == "Standard"
    assert scene.view_settings.look == "None"
    r = scene.render
    assert (r.resolution_x, r.resolution_y, r.resolution_percentage) == (320, 240, 100)
    assert r.engine == "BLENDER_WORKBENCH"
    assert (scene.display.shading.light, scene.display.shading.color_type) == ("FLAT", "TEXTURE")
    lights = [o for o in scene.objects if o.type == "LIGHT"]
    assert lights and not any(o.data.use_shadow for o in lights)
    meshes = [o for o in scene.objects if o.type == "MESH"]
    assert meshes
    for obj in meshes:
        for mat in obj.data.materials:
            assert mat.node_tree.nodes.get("Principled BSDF") is not None, mat.name
            for node in image_nodes(mat):
                assert base_color_image(mat) == node, mat.name
                assert mat.node_tree.nodes.active == node, mat.name  # what Workbench shows


@pytest.mark.parametrize("sample", NAMES, indirect=True)
def test_textures_resolve_by_relative_path(sample):
    for img in bpy.data.images:
        if img.source != "FILE":
            continue
        assert img.filepath.startswith("//textures/"), img.filepath
        assert img.packed_file is None, img.name
        path = pathlib.Path(bpy.path.abspath(img.filepath))
        assert path.is_file(), path
        assert path.parent == SAMPLES / "textures"
    for mat in bpy.data.materials:
        for node in image_nodes(mat):
            assert node.image is not None and tuple(node.image.size) != (0, 0), mat.name  # it loads


@pytest.mark.parametrize("sample", NAMES, indirect=True)
def test_workbench_renders(sample, tmp_path):
    scene = sample
    out = tmp_path / "workbench.png"
    scene.render.filepath = str(out)
    scene.render.image_settings.file_format = "PNG"
    assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
    px = read_png(out)[..., :3].astype(np.float64)
    assert px.shape == (240, 320, 3)
    assert px.std(axis=(0, 1)).max() > 10.0            # not one flat colour
    assert len(np.unique(px.reshape(-1, 3), axis=0)) > 8


# --------------------------------------------------------------------------
# what each scene is for
# --------------------------------------------------------------------------

@pytest.mark.parametrize("sample", ["horizon_plane"], indirect=True)
def test_horizon_plane(sample):
    scene = sample
    plane = scene.objects["CheckerPlane"]
    assert len(plane.data.uv_layers) == 1
    node = base_color_image(plane.data.materials[0])
    assert node is not None and node.extension == "REPEAT"
    assert tuple(node.image.size) == (1024, 1024)
    uv = np.empty(len(plane.data.loops) * 2, np.float32)
    plane.data.uv_layers.active.uv.foreach_get("vector", uv)
    assert uv.max() - uv.min() >= 100                   # the texture repeats many times
    size = max(plane.dimensions)
    cam = scene.camera
    view = cam.matrix_world.to_3x3() @ Vector((0, 0, -1))
    assert 0 < cam.location.z < 2 and size > 500 * cam.location.z
    assert -0.3 < view.z < 0                            # low, looking along the plane
    assert cam.data.clip_end >= size / 2


@pytest.mark.parametrize("sample", ["suzanne_two_lights"], indirect=True)
def test_suzanne_two_lights(sample):
    scene = sample
    suz = scene.objects["Suzanne"]
    (mod,) = suz.modifiers
    assert mod.type == "SUBSURF" and mod.levels == mod.render_levels == 2
    assert all(p.use_smooth for p in suz.data.polygons)
    evaluated = suz.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    assert len(evaluated.polygons) >= 15 * len(suz.data.polygons)  # 16x the quads
    bsdf = suz.data.materials[0].node_tree.nodes["Principled BSDF"]
    assert bsdf.inputs["Specular IOR Level"].default_value > 0.3
    assert bsdf.inputs["Roughness"].default_value < 0.5
    lights = [o.data for o in scene.objects if o.type == "LIGHT"]
    assert [lt.type for lt in lights] == ["POINT", "POINT"]
    assert tuple(lights[0].color) != tuple(lights[1].color)


@pytest.mark.parametrize("sample", ["no_uv_textured"], indirect=True)
def test_no_uv_textured(sample):
    scene = sample
    torus = scene.objects["Torus"]
    assert len(torus.data.uv_layers) == 0
    assert len(torus.data.polygons) >= 1000
    node = base_color_image(torus.data.materials[0])
    assert node is not None and node.image is not None
    for obj in scene.objects:
        if obj.type == "MESH":
            assert len(obj.data.uv_layers) == 0, obj.name


@pytest.mark.parametrize("sample", ["instanced_grid"], indirect=True)
def test_instanced_grid(sample):
    scene = sample
    depsgraph = bpy.context.evaluated_depsgraph_get()
    by_parent, negative = {}, []
    for inst in depsgraph.object_instances:
        if inst.is_instance:
            parent = inst.parent.original.name
            by_parent[parent] = by_parent.get(parent, 0) + 1
            if inst.matrix_world.determinant() < 0:
                negative.append(parent)
    empties = [o for o in scene.objects if o.type == "EMPTY" and o.instance_type == "COLLECTION"]
    assert len(empties) == 20
    assert all(by_parent.get(e.name) == 1 for e in empties)     # one object in the collection
    assert by_parent.get("SphereField") == 30                   # geometry-nodes Instance on Points
    assert sum(by_parent.values()) >= 50
    assert negative == ["CrateMirrored"]
    assert scene.view_layers[0].layer_collection.children["CrateSource"].exclude
    (mod,) = scene.objects["SphereField"].modifiers
    kinds = {n.bl_idname for n in mod.node_group.nodes}
    assert "GeometryNodeInstanceOnPoints" in kinds and "GeometryNodeRealizeInstances" not in kinds


@pytest.mark.parametrize("sample", ["thin_wires"], indirect=True)
def test_thin_wires(sample):
    scene = sample
    wires = scene.objects["Wires_Vertical"].data
    co = np.empty(len(wires.vertices) * 3)
    wires.vertices.foreach_get("co", co)
    co = co.reshape(16, -1, 3)                          # 16 cylinders, vertices in order
    diameter_px = np.ptp(co[:, :, 0], axis=1) / pixel_size(scene, 5.0)
    assert diameter_px.min() < 0.15 and diameter_px.max() > 1.5
    assert np.any((diameter_px > 0.8) & (diameter_px < 1.25))
    names = {o.name for o in scene.objects if o.type == "MESH"}
    assert {"Wall", "Wires_Vertical", "Wires_Fan", "Wires_Horizontal", "Planks"} <= names
    colours = [o.data.materials[0].node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value
               for o in (scene.objects["Wall"], scene.objects["Wires_Fan"])]
    assert colours[0][0] - colours[1][0] > 0.8          # high contrast


@pytest.mark.parametrize("sample", ["sun_spot"], indirect=True)
def test_sun_spot(sample):
    scene = sample
    lights = sorted((o.data for o in scene.objects if o.type == "LIGHT"), key=lambda lt: lt.type)
    assert [lt.type for lt in lights] == ["SPOT", "SUN"]
    spot = lights[0]
    assert 0 < spot.spot_size < math.pi and 0 < spot.spot_blend < 1
    meshes = [o for o in scene.objects if o.type == "MESH"]
    assert "Floor" in scene.objects and len(meshes) >= 4


@pytest.mark.parametrize("sample", ["camera_in_room"], indirect=True)
def test_camera_in_room(sample):
    scene = sample
    room = scene.objects["Room"]
    corners = np.array([room.matrix_world @ Vector(c) for c in room.bound_box])
    cam = scene.camera
    eye = np.array(cam.matrix_world.translation)
    assert np.all(corners.min(0) < eye) and np.all(eye < corners.max(0))
    assert cam.data.clip_start <= 0.01
    me = room.data
    centre = corners.mean(0)
    normals = np.empty(len(me.polygons) * 3)
    me.polygons.foreach_get("normal", normals)
    centers = np.empty(len(me.polygons) * 3)
    me.polygons.foreach_get("center", centers)
    inward = np.einsum("ij,ij->i", normals.reshape(-1, 3), centre - centers.reshape(-1, 3))
    assert np.all(inward > 0)                           # every face looks into the room
    # triangles of the room that cross the near plane
    me.calc_loop_triangles()
    tris = np.empty(len(me.loop_triangles) * 3, np.int32)
    me.loop_triangles.foreach_get("vertices", tris)
    co = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", co)
    to_cam = np.array(cam.matrix_world.inverted() @ room.matrix_world)
    depth = -(co.reshape(-1, 3) @ to_cam[2, :3] + to_cam[2, 3])
    d = depth[tris.reshape(-1, 3)]
    crossing = (d.min(1) < cam.data.clip_start) & (d.max(1) > cam.data.clip_start)
    assert crossing.sum() >= 50
    assert {"Table", "Cabinet", "Sofa", "Shelf"} <= set(scene.objects.keys())


# --------------------------------------------------------------------------
# the script rebuilds the same scenes
# --------------------------------------------------------------------------

def summary(path):
    """What a scene holds, without timestamps: objects, data, materials, images."""
    scene = open_blend(path)
    objs = []
    for o in sorted(scene.objects, key=lambda o: o.name):
        row = [o.name, o.type, tuple(round(v, 4) for v in o.matrix_world.col[3][:3])]
        if o.type == "MESH":
            row += [len(o.data.vertices), len(o.data.polygons), len(o.data.uv_layers),
                    [m.name for m in o.data.materials], [m.type for m in o.modifiers]]
        elif o.type == "LIGHT":
            row += [o.data.type, round(o.data.energy, 4)]
        elif o.type == "EMPTY":
            row += [o.instance_type, o.instance_collection.name if o.instance_collection else None]
        objs.append(row)
    images = sorted((i.name, i.filepath) for i in bpy.data.images if i.source == "FILE")
    return {"objects": objs, "images": images, "camera": scene.camera.name,
            "world": tuple(round(c, 4) for c in scene.world.color)}


def test_build_script_reproduces_the_scenes(tmp_path):
    out = subprocess.run([sys.executable, str(SCRIPT), "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert sorted(p.stem for p in tmp_path.glob("*.blend")) == sorted(NAMES)
    assert not list(tmp_path.glob("*.blend1")) and not list(tmp_path.glob("*.tmp*"))
    for name in NAMES:
        assert summary(tmp_path / f"{name}.blend") == summary(SAMPLES / f"{name}.blend"), name
    committed = sorted(p.name for p in (SAMPLES / "textures").glob("*.png"))
    assert sorted(p.name for p in (tmp_path / "textures").glob("*.png")) == committed
    for tex in committed:
        assert np.array_equal(read_png(tmp_path / "textures" / tex), read_png(SAMPLES / "textures" / tex)), tex


@pytest.mark.parametrize("sample", ["turntable"], indirect=True)
def test_turntable(sample):
    scene = sample
    assert (scene.frame_start, scene.frame_end) == (1, 24)
    eyes, cubes = [], []
    for f in (1, 7, 13, 24):
        scene.frame_set(f)
        eyes.append(np.array(scene.camera.matrix_world.translation))
        cubes.append(np.array(scene.objects["Cube"].matrix_world.translation))
    radius = [np.hypot(*e[:2]) for e in eyes]
    assert np.allclose(radius, radius[0], atol=1e-4) and radius[0] > 5     # a circle about Suzanne
    angles = np.degrees([math.atan2(e[1], e[0]) for e in eyes])
    steps = np.diff(np.unwrap(np.radians(angles)))
    assert np.allclose(np.degrees(steps[:2]), 6 * 15.0, atol=1e-3)           # 15 degrees a frame, linear
    assert cubes[0][0] < -2 and cubes[-1][0] > 2                              # the cube crosses the frame
    assert len(scene.objects["Suzanne"].modifiers) == 1
