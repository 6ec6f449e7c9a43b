"""What a frame read, recorded and checked on resume (tessera_tools.frame_inputs, tessera_farm.resume):
a texture file edited between two runs of the same command renders the frames that read it
again, and the command names the file; an untouched one keeps them. And a single data-set
sample (no --frame) opens the file once the add-on is registered, its .npz deflated."""
import json
import zipfile

import numpy as np
import OpenImageIO as oiio
import pytest

from child_runs import build_in_child, tessera

BUILD = r'''
import os, sys
import bpy
out = sys.argv[1]
bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
s = bpy.context.scene
s.render.resolution_x, s.render.resolution_y, s.render.resolution_percentage = 64, 48, 100
s.frame_start, s.frame_end, s.frame_current = 1, 4, 3
s.view_settings.view_transform = "Standard"
cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
s.collection.objects.link(cam)
s.camera = cam
cam.location, cam.rotation_euler = (0, -6, 0), (1.5707963, 0, 0)
bpy.ops.mesh.primitive_plane_add(size=4, location=(0, 0, 0), rotation=(1.5707963, 0, 0))
plane = bpy.context.object
plane.keyframe_insert("location", frame=1)
plane.location.x = 0.5
plane.keyframe_insert("location", frame=4)
m = bpy.data.materials.new("Tex")
m.use_nodes = True
tex = m.node_tree.nodes.new("ShaderNodeTexImage")
tex.image = bpy.data.images.load(os.path.join(out, "tex.png"))
tex.image.filepath = "//tex.png"
m.node_tree.links.new(tex.outputs["Color"], m.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
plane.data.materials.append(m)
bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "textured.blend"))
'''


def write_texture(path, rgb):
    pixels = np.zeros((16, 16, 3), np.float32)
    pixels[:] = rgb
    assert oiio.ImageBuf(pixels).write(str(path)), oiio.geterror()


def mean_colour(path):
    return oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT)[..., :3].reshape(-1, 3).mean(0)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    out = tmp_path_factory.mktemp("textured")
    write_texture(out / "tex.png", (0, 0, 1))
    build_in_child(BUILD, out)
    return out


def test_a_texture_edited_between_runs_renders_its_frames_again(scene, tmp_path):
    argv = ("render", scene / "textured.blend", "--frames", "1-4", "--lighting", "UNLIT", "-o", tmp_path / "f_####.png")
    first = tessera(*argv, timeout=600)
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    blue = mean_colour(tmp_path / "f_0002.png")
    assert blue[2] > 2 * blue[0]
    records = [json.loads(line) for job in (tmp_path / ".tessera-job").iterdir()
               for line in (job / "frames.jsonl").read_text().splitlines()]
    texture = str(scene / "tex.png")
    assert all(texture in r["inputs"] and len(r["inputs"][texture]["sha256"]) == 64 for r in records), records[0]

    same = tessera(*argv, timeout=600)
    assert same.returncode == 0 and "(4 skipped, 0 rendered)" in same.stdout, same.stdout[-2000:]

    write_texture(scene / "tex.png", (1, 1, 0))
    again = tessera(*argv, timeout=600)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert f"4 frames (frames 1, 2, 3, 4): {texture} has changed since it was rendered" in again.stdout
    assert "(0 skipped, 4 rendered)" in again.stdout
    yellow = mean_colour(tmp_path / "f_0002.png")
    assert yellow[0] > 2 * yellow[2]

    # the same bytes under a new modification time are the same texture: nothing to render
    (scene / "tex.png").write_bytes((scene / "tex.png").read_bytes())
    last = tessera(*argv, timeout=600)
    assert last.returncode == 0 and "(4 skipped, 0 rendered)" in last.stdout, last.stdout[-2000:]


def test_a_sample_of_the_file_s_frame_opens_it_with_the_engine_registered(scene, tmp_path):
    done = tessera("render", scene / "textured.blend", "--passes", "depth,normal", "-o", tmp_path / "s.exr")
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert "not available" not in done.stdout + done.stderr and "ERROR" not in done.stdout + done.stderr
    assert "frame 3: wrote" in done.stdout                      # the file's current frame
    with zipfile.ZipFile(tmp_path / "s.npz") as npz:
        assert {i.compress_type for i in npz.infolist()} == {zipfile.ZIP_DEFLATED}
    with np.load(tmp_path / "s.npz") as arrays:
        assert {"color", "depth", "normal", "K_opencv"} <= set(arrays.files)
        assert np.isfinite(arrays["depth"]).any() and arrays["color"].shape == (48, 64, 4)
