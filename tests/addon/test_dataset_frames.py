"""``tessera render FILE.blend --passes ... --frames A-B -o out/frame_####.exr``, data-set
frames from the command line: per frame a multilayer EXR, an .npz and a JSON sidecar whose passes are the
engine's own (F12's Depth, IndexOB, IndexMA, InstanceID), the conventions in the EXR's
header; passes-only leaves the colour work out and says so; bad input writes nothing.

The .blend (a textured cube moving over three frames, its linked duplicate, a floor) and
F12's multilayer EXRs of its frames are made in a child process, and every command runs
as a user runs it, ``python -m tessera``, so this session's Blender is left alone.
"""
import json
import subprocess
import sys

import numpy as np
import pytest

from child_runs import build_in_child, exr_channels, exr_header, tessera
W, H = 64, 48
PASSES = "depth,normal,object_index,material_index,instance"

BUILD = r'''
import os, sys
import numpy as np
import bpy
from tessera_addon.session import ensure_registered
out = sys.argv[1]
ensure_registered()
bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
s = bpy.context.scene
s.render.resolution_x, s.render.resolution_y, s.render.resolution_percentage = %(W)d, %(H)d, 100
cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
s.collection.objects.link(cam)
s.camera = cam
cam.location, cam.rotation_euler = (0, -7, 2.5), (1.25, 0, 0)
img = bpy.data.images.new("grid", 16, 16)
px = np.ones((16, 16, 4), np.float32)
px[::2, :, :3] = 0.2
img.pixels.foreach_set(px.ravel())
img.filepath_raw = os.path.join(out, "grid.png")
img.file_format = "PNG"
img.save()
def material(name, index, textured):
    m = bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):
        m.use_nodes = True
    m.pass_index = index
    if textured:
        nodes = m.node_tree.nodes
        tex = nodes.new("ShaderNodeTexImage")
        tex.image = img
        bsdf = next(n for n in nodes if n.bl_idname == "ShaderNodeBsdfPrincipled")
        m.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    return m
bpy.ops.mesh.primitive_plane_add(size=20, location=(0, 0, 0))
floor = bpy.context.object
floor.pass_index = 2
floor.data.materials.append(material("Floor", 4, False))
bpy.ops.mesh.primitive_cube_add(size=1.5, location=(-1.5, 0, 0.75))
cube = bpy.context.object
cube.pass_index = 300
cube.data.materials.append(material("Crate", 9, True))
for f, x in ((1, -1.5), (2, -0.5), (3, 0.5)):
    cube.location.x = x
    cube.keyframe_insert("location", frame=f)
twin = bpy.data.objects.new("CubeTwin", cube.data)      # a linked duplicate: its own instance id
s.collection.objects.link(twin)
twin.location = (2.2, 1.0, 0.75)
twin.pass_index = 301
light = bpy.data.objects.new("Light", bpy.data.lights.new("Light", "POINT"))
light.data.energy, light.location = 800, (1, -3, 4)
s.collection.objects.link(light)
s.frame_start, s.frame_end = 1, 3
bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "anim.blend"))
# F12's passes of each frame, the reference
layer = bpy.context.view_layer
layer.use_pass_z = layer.use_pass_normal = layer.use_pass_object_index = layer.use_pass_material_index = True
layer.tessera.use_pass_instance = True
s.render.engine = "TESSERA"
settings = s.render.image_settings
if hasattr(settings, "media_type"):
    settings.media_type = "MULTI_LAYER_IMAGE"
settings.file_format, settings.color_depth = "OPEN_EXR_MULTILAYER", "32"
s.render.use_file_extension = False
for f in (1, 2, 3):
    s.frame_set(f)
    s.render.filepath = os.path.join(out, f"f12_{f}.exr")
    bpy.ops.render.render(write_still=True)
sys.stdout.flush()
os._exit(0)   # bpy 4.2 segfaults at exit once the add-on is registered (tessera_tools.common.exit_process)
''' % {"W": W, "H": H}


@pytest.fixture(scope="module")
def blends(tmp_path_factory):
    out = tmp_path_factory.mktemp("anim")
    build_in_child(BUILD, out, timeout=600)
    return out


def channels(path) -> dict:
    """exr_channels without Blender's view-layer prefix."""
    return {name.split(".", 1)[1] if name.startswith("ViewLayer.") else name: values
            for name, values in exr_channels(path).items()}


header = exr_header


def test_frames_are_written_as_exr_npz_json_triples_with_the_engine_s_passes(blends, tmp_path):
    done = tessera("render", blends / "anim.blend", "--passes", PASSES, "--frames", "1-3",
                   "-o", tmp_path / "frame_####.exr")
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    names = sorted(p.name for p in tmp_path.iterdir())       # and the farm's job folder (test_farm.py)
    assert names == sorted([".tessera-job"] + [f"frame_{f:04d}.{ext}" for f in (1, 2, 3) for ext in ("exr", "json", "npz")])
    depths = []
    for f in (1, 2, 3):
        ours, ref = channels(tmp_path / f"frame_{f:04d}.exr"), channels(blends / f"f12_{f}.exr")
        background = ref["Depth.Z"] == 1e10
        assert background.any() and (~background).any()
        assert np.isinf(ours["Z"][background]).all()
        assert np.array_equal(ours["Z"][~background], ref["Depth.Z"][~background])
        for mine, blender in (("object_index", ("IndexOB.X", "Object Index.X")),
                              ("material_index", ("IndexMA.X", "Material Index.X")),
                              ("instance", ("InstanceID.X",))):
            assert np.array_equal(ours[mine], next(ref[n] for n in blender if n in ref)), (f, mine)
        for axis in "XYZ":
            assert np.array_equal(ours[f"normal.{axis}"], ref[f"Normal.{axis}"]), (f, axis)
        assert set(np.unique(ours["object_index"])) == {0, 2, 300, 301}
        assert len(np.unique(ours["instance"])) == 4              # background and three instances
        arrays = np.load(tmp_path / f"frame_{f:04d}.npz")
        for name in ("object_index", "material_index", "instance"):
            assert np.array_equal(arrays[name], ours[name]), name
        assert np.array_equal(arrays["depth"], ours["Z"])
        record = json.loads((tmp_path / f"frame_{f:04d}.json").read_text())
        assert set(record["passes"]) == {"depth", "normal", "object_index", "material_index", "instance"}
        got = header(tmp_path / f"frame_{f:04d}.exr")
        assert "axial" in got["tessera/depth/meaning"] and got["tessera/normal/space"] == "world"
        assert np.shape(got["tessera/K_opencv"]) in ((9,), (3, 3))
        assert np.allclose(np.reshape(got["tessera/camera_to_world_blender"], (4, 4))[:3, 3], (0, -7, 2.5),
                           atol=1e-5)
        depths.append(ours["Z"])
    assert not np.array_equal(depths[0], depths[2])                # the cube moved


def test_passes_only_leaves_the_colour_work_out_and_says_so(blends, tmp_path):
    done = tessera("render", blends / "anim.blend", "--passes", "depth,instance", "--frame", 2, "--passes-only",
                   "--exr-compression", "none", "-o", tmp_path / "one.exr")
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    out = done.stdout
    assert "passes only" in out and "data passes depth, mesh" in out
    for line in ("lighting", "texture"):
        assert any(row.split()[:2] == [line, "skipped"] for row in out.splitlines()), line
    assert "left unread (passes only)" in out                      # the export read no image
    ours, ref = channels(tmp_path / "one.exr"), channels(blends / "f12_2.exr")
    assert np.array_equal(ours["instance"], ref["InstanceID.X"])
    finite = ref["Depth.Z"] < 1e10
    assert np.array_equal(ours["Z"][finite], ref["Depth.Z"][finite])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one.exr", "one.json", "one.npz"]
    assert "normal" not in json.loads((tmp_path / "one.json").read_text())["passes"]
    assert header(tmp_path / "one.exr")["compression"] == "none"


def test_vector_and_cryptomatte_are_written_with_their_conventions(blends, tmp_path):
    """The moving cube's Vector (frame 2, between -1.5 and 0.5 in x) and the Cryptomatte layers,
    with Blender's object and material names in the manifest and the header Blender's node reads."""
    done = tessera("render", blends / "anim.blend", "--passes", "vector,cryptomatte,object_index", "--frame", 2,
                   "-o", tmp_path / "two.exr")
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    ours = channels(tmp_path / "two.exr")
    vector = np.stack([ours[f"vector.{a}"] for a in "XYZW"], -1)
    cube = ours["object_index"] == 300
    still = ours["object_index"] == 2                               # the floor
    assert cube.sum() > 20 and still.sum() > 20
    assert (vector[cube][:, 0] < -1).all() and (vector[cube][:, 2] < -1).all()   # it moves +x: previous is left
    assert np.abs(vector[still]).max() < 1e-4 and (vector[ours["object_index"] == 0] == 0).all()   # round-off only
    for kind in ("CryptoObject", "CryptoMaterial"):
        assert all(f"{kind}{i:02d}.{c}" in ours for i in range(3) for c in "RGBA"), kind
    got = header(tmp_path / "two.exr")
    names = {v: k for k, v in got.items() if k.startswith("cryptomatte/") and k.endswith("/name")}
    assert set(names) == {"CryptoObject", "CryptoMaterial"}
    manifest = json.loads(got[names["CryptoObject"].replace("/name", "/manifest")])
    assert {"Cube", "CubeTwin"} <= set(manifest)
    assert "Crate" in json.loads(got[names["CryptoMaterial"].replace("/name", "/manifest")])
    record = json.loads((tmp_path / "two.json").read_text())
    assert "vector" in record["passes"] and set(record["cryptomatte"]) == {"CryptoObject", "CryptoMaterial"}
    total = sum(ours[f"CryptoObject{i:02d}.{c}"] for i in range(3) for c in "GA")   # every rank's coverage
    assert total.max() <= 1 + 1e-6 and total.min() >= 0
    inner = cube.copy()
    inner[1:-1, 1:-1] &= cube[:-2, 1:-1] & cube[2:, 1:-1] & cube[1:-1, :-2] & cube[1:-1, 2:]
    inner[[0, -1], :] = inner[:, [0, -1]] = False
    assert inner.sum() > 10 and (ours["CryptoObject00.G"][inner] == 1).all()   # wholly the cube's


@pytest.mark.parametrize("argv,message", [
    (["--passes", "depth,depthh", "--frames", "1-3"], "unknown pass 'depthh'"),
    (["--passes", "depth,vectors", "--frames", "1-3"], "unknown pass 'vectors'"),
    (["--passes", "depth", "--frames", "3-1"], "ends before it starts"),
    (["--passes", "depth", "--frames", "1..3"], "expected N or A-B"),
    (["--passes", "depth", "--frames", "1-3", "--frame", "2"], "not both"),
])
def test_bad_input_is_a_clear_error_and_writes_nothing(blends, tmp_path, argv, message):
    done = tessera("render", blends / "anim.blend", *argv, "-o", tmp_path / "frame_####.exr")
    assert done.returncode == 2, done.stdout[-2000:] + done.stderr[-2000:]
    assert message in done.stderr and "Traceback" not in done.stderr
    assert list(tmp_path.iterdir()) == []


def test_bad_output_is_a_clear_error_and_writes_nothing(blends, tmp_path):
    done = tessera("render", blends / "anim.blend", "--passes", "depth", "--frames", "1-2", "-o", tmp_path / "f.exr")
    assert done.returncode == 2 and "need #### in the file name" in done.stderr
    (tmp_path / "a_file").write_text("")
    done = tessera("render", blends / "anim.blend", "--passes", "depth", "--frames", "1-2",
                   "-o", tmp_path / "a_file" / "f_####.exr")
    assert done.returncode == 2 and "is a file, not a folder" in done.stderr
    done = tessera("render", blends / "anim.blend", "--passes", "depth", "--frames", "1", "-o", tmp_path / "f.png")
    assert done.returncode == 2 and "must be an .exr" in done.stderr
    assert [p.name for p in tmp_path.iterdir()] == ["a_file"]


def test_a_missing_output_folder_is_made_as_blender_makes_it(blends, tmp_path):
    done = tessera("render", blends / "anim.blend", "--passes", "depth", "--frame", 1,
                   "-o", tmp_path / "out" / "nested" / "f_####.exr")
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert sorted(p.name for p in (tmp_path / "out" / "nested").iterdir()) == ["f_0001.exr", "f_0001.json",
                                                                               "f_0001.npz"]


def test_the_python_api_renders_frames_in_a_script(blends, tmp_path):
    script = ("import sys\nfrom tessera_tools.render_frames import render_frames\n"
              "done = render_frames(sys.argv[1], '2-3', sys.argv[2], ('depth', 'alpha'), {'passes_only': True})\n"
              "print([(f.number, f.report.ran('passes only')) for f in done])\n"
              "from tessera_tools.common import exit_process\nexit_process(0)\n")
    done = subprocess.run([sys.executable, "-c", script, str(blends / "anim.blend"), str(tmp_path / "s_##.exr")],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "[(2, True), (3, True)]" in done.stdout
    assert (tmp_path / "s_03.npz").exists() and not (tmp_path / "s_01.npz").exists()
    alpha = np.load(tmp_path / "s_02.npz")["alpha"]
    assert alpha.shape == (H, W) and alpha.max() == 1.0


def test_frames_are_caught_from_the_installed_extension_when_it_is_the_engine_blender_runs(
        blends, extension_zip, tmp_path):
    """With the extension installed and enabled (bl_ext.user_default.tessera), the script's
    frames come from that engine's listeners: the add-on is not registered a second time under
    the checkout's name, and no frame is lost between the two copies."""
    script = ("import os, sys, tempfile\n"
              "os.environ['BLENDER_USER_RESOURCES'] = tempfile.mkdtemp()\n"
              "import bpy\n"
              "bpy.ops.extensions.package_install_files(filepath=sys.argv[3], repo='user_default', "
              "enable_on_install=True)\n"
              "from tessera_addon.session import registered_engine\n"
              "from tessera_tools.render_frames import render_frames\n"
              "done = render_frames(sys.argv[1], '2', sys.argv[2], ('depth',))\n"
              "print('engine', registered_engine('TESSERA').__module__, [f.number for f in done])\n"
              "from tessera_tools.common import exit_process\nexit_process(0)\n")
    done = subprocess.run([sys.executable, "-c", script, str(blends / "anim.blend"), str(tmp_path / "s_##.exr"),
                           str(extension_zip)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    assert "engine bl_ext.user_default.tessera.addon.engine [2]" in done.stdout, done.stdout[-2000:]
    assert np.load(tmp_path / "s_02.npz")["depth"].shape == (H, W)


def test_f12_s_multilayer_exr_carries_the_conventions_in_its_header(blends):
    """The engine adds the sidecar's facts to Blender's stamp data: F12's EXR has them."""
    got = header(blends / "f12_2.exr")
    assert "axial" in got["tessera/depth/meaning"]
    assert float(got["tessera/depth/background"]) == 1e10          # Blender's Depth: Cycles' background
    assert got["tessera/normal/space"] == "world"
    K = np.array(json.loads(got["tessera/K_opencv"]))
    assert K.shape == (3, 3) and np.isclose(K[0, 2], (W - 1) / 2) and np.isclose(K[1, 2], (H - 1) / 2)
    to_world = np.array(json.loads(got["tessera/camera_to_world_blender"]))
    assert np.allclose(to_world[:3, 3], (0, -7, 2.5), atol=1e-5)
    assert got["tessera/version"] and "metres" in got["tessera/units"]
