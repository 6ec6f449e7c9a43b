"""``tessera compare`` and ``tessera render FILE.blend``: the command line, run as a user runs it.

Each test runs ``python -m tessera ...`` in a child process of this interpreter
(which has bpy), in the repository, on tiny .blend files built here in another
child process, so nothing here touches this session's Blender state.
"""
import hashlib
import pathlib
import re

import numpy as np
import OpenImageIO as oiio
import pytest

from child_runs import build_in_child, tessera

W, H = 64, 48
GAP, LABEL = 2, 16          # tessera_tools/compare.py's layout: rows of Tessera | reference | FLIP map

BUILD = r'''
import os, sys
import numpy as np
import bpy
out = sys.argv[1]

def nodes(idblock):
    if bpy.app.version < (5, 0, 0):
        idblock.use_nodes = True      # always on (and deprecated) from 5.0
    return idblock.node_tree.nodes

def base(world):
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    s = bpy.context.scene
    s.render.resolution_x, s.render.resolution_y, s.render.resolution_percentage = %(W)d, %(H)d, 100
    w = bpy.data.worlds.new("World")
    s.world = w
    w.color = (0.5, 0.5, 0.5)   # Workbench's background; compare must take the node's colour instead
    bg = next(n for n in nodes(w) if n.bl_idname == "ShaderNodeBackground")
    bg.inputs["Color"].default_value = (*world, 1)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    s.collection.objects.link(cam)
    s.camera = cam
    return s, cam

def material(name, color):
    m = bpy.data.materials.new(name)   # diffuse_color stays the default grey: compare must sync it
    bsdf = next(n for n in nodes(m) if n.bl_idname == "ShaderNodeBsdfPrincipled")
    bsdf.inputs["Base Color"].default_value = (*color, 1)
    return m, bsdf

# a textured quad and a red cube
s, cam = base((0.2, 0.25, 0.3))
cam.location, cam.rotation_euler = (0, -5, 2.2), (1.17, 0, 0)
path = os.path.join(out, "grid.png")
img = bpy.data.images.new("grid", 64, 64)
y, x = np.mgrid[0:64, 0:64]
px = np.ones((64, 64, 4), np.float32)
px[..., 0], px[..., 1], px[..., 2] = (x // 8) / 8, (y // 8) / 8, ((x // 8 + y // 8) %% 2) * 0.8
img.pixels.foreach_set(px.ravel())
img.filepath_raw, img.file_format = path, "PNG"
img.save()
img.filepath = path
bpy.ops.mesh.primitive_plane_add(size=4)
m, bsdf = material("Quad", (1, 1, 1))
tex = m.node_tree.nodes.new("ShaderNodeTexImage")
tex.image = img
m.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
m.node_tree.nodes.active = bsdf      # Workbench's Texture colour needs the image node active
bpy.context.active_object.data.materials.append(m)
bpy.ops.mesh.primitive_cube_add(size=1, location=(0.6, 0.3, 0.5))
bpy.context.active_object.data.materials.append(material("Red", (0.8, 0.1, 0.05))[0])
bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "textured.blend"))

# a cube with a base colour
s, cam = base((0.2, 0.25, 0.3))
cam.location, cam.rotation_euler = (3, -4, 2.5), (1.1, 0, 0.64)
bpy.ops.mesh.primitive_cube_add(size=2)
bpy.context.active_object.data.materials.append(material("Orange", (0.9, 0.4, 0.1))[0])
bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "cube.blend"))
# the same with a video output, as a user's file set up for an animation has
fmt = s.render.image_settings
if hasattr(fmt, "media_type"):
    fmt.media_type = "VIDEO"        # Blender 5: an image format cannot be set on a video output
fmt.file_format = "FFMPEG"
bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "video.blend"))

# a lit diffuse plane under a point light
s, cam = base((0.05, 0.05, 0.05))
cam.location, cam.rotation_euler = (0, -4, 3), (0.93, 0, 0)
bpy.ops.mesh.primitive_plane_add(size=6)
m, bsdf = material("Diffuse", (0.7, 0.6, 0.5))
bsdf.inputs["Roughness"].default_value = 1.0
bsdf.inputs["Specular IOR Level"].default_value = 0.0
bpy.context.active_object.data.materials.append(m)
light = bpy.data.objects.new("Point", bpy.data.lights.new("Point", "POINT"))
light.data.energy, light.location = 300, (0.5, 0, 2)
s.collection.objects.link(light)
bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "lit.blend"))

# no camera
bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
bpy.ops.mesh.primitive_cube_add()
bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "nocam.blend"))
''' % {"W": W, "H": H}


@pytest.fixture(scope="module")
def blends(tmp_path_factory):
    out = tmp_path_factory.mktemp("blends")
    build_in_child(BUILD, out)
    return out


def metrics(stdout, renderer):
    """(seconds, PSNR, mean FLIP, SSIM) from the printed table's line for ``renderer``."""
    line = next(l for l in stdout.splitlines() if l.startswith(renderer))
    return tuple(float(v) for v in line.split()[-4:])


def image(path):
    buf = oiio.ImageBuf(str(path))
    assert not buf.has_error, buf.geterror()
    spec = buf.spec()
    return buf.get_pixels(oiio.FLOAT).reshape(spec.height, spec.width, spec.nchannels)


def digest(path):
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


def test_unlit_textured_scene_matches_workbench_flat(blends, tmp_path):
    """AA off on both: Tessera samples bilinearly like Workbench; measured 65 dB, FLIP 0.008.
    A wrong setting (AgX, the viewport colour instead of the base colour, the wrong background,
    a trilinear texture) costs more than 20 dB here."""
    src = blends / "textured.blend"
    before = digest(src)
    out = tmp_path / "cmp.png"
    done = tessera("compare", src, "-o", out, "--aa-samples", "0")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "Traceback" not in done.stderr
    pixels = image(out)
    assert pixels.shape[:2] == (LABEL + H, 3 * W + 2 * GAP)     # one row: Tessera | Workbench | FLIP
    seconds, psnr, flip, ssim = metrics(done.stdout, "Workbench")
    assert psnr > 40 and flip < 0.02 and ssim > 0.99, done.stdout
    assert digest(src) == before                                 # the user's file is never saved
    tessera_panel = pixels[LABEL:, :W, :3]
    assert len(np.unique(tessera_panel.reshape(-1, 3), axis=0)) > 20   # texture, cube and sky all there


def test_unlit_cube_with_anti_aliasing(blends, tmp_path):
    """MSAA 8 against Workbench's 16 samples: their filters differ at edges (a 1-pixel box against
    Workbench's jittered ~2-pixel filter); measured 39.8 dB, FLIP 0.031."""
    out = tmp_path / "cmp.png"
    done = tessera("compare", blends / "cube.blend", "-o", out, "--aa-samples", "8")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "Workbench Flat/Texture, AA 16" in done.stdout
    seconds, psnr, flip, ssim = metrics(done.stdout, "Workbench")
    assert psnr > 33 and flip < 0.06, done.stdout


def test_supersampled_textures_with_anti_aliasing(blends, tmp_path):
    """With AA on, Workbench averages bilinear lookups over jittered samples; Tessera's TAA with
    anisotropic filtering is the nearest to that: measured 34.2 dB, FLIP 0.049 (MSAA 8 with
    trilinear 29.3 dB: one mip lookup per pixel blurs the receding quad)."""
    done = tessera("compare", blends / "textured.blend", "-o", tmp_path / "cmp.png",
                   "--aa", "TAA", "--aa-samples", 16, "--texture-filter", "ANISOTROPIC")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "Tessera UNLIT, TAA 16" in done.stdout and "Workbench Flat/Texture, AA 16" in done.stdout
    seconds, psnr, flip, ssim = metrics(done.stdout, "Workbench")
    assert psnr > 30 and flip < 0.08, done.stdout


def test_bad_sample_count_is_a_clear_error(blends, tmp_path):
    done = tessera("compare", blends / "cube.blend", "-o", tmp_path / "cmp.png", "--aa", "SSAA", "--aa-samples", 5)
    assert done.returncode == 2
    assert "SSAA takes 4, 9, 16 samples, not 5" in done.stderr and "Traceback" not in done.stderr


@pytest.mark.slow
def test_lit_diffuse_plane_matches_eevee(blends, tmp_path):
    """Tessera Blinn-Phong against Eevee (16 samples, shadows off) on a diffuse plane under a point
    light: measured 59.4 dB, FLIP 0.009. The bound, 40 dB and FLIP 0.05, is what Eevee's noise
    and version changes may take; the errors it must catch cost more: the light 5 % too weak
    measured 36.3 dB (FLIP 0.11), the world's ambient left out or doubled 34 dB (FLIP 0.11)."""
    out = tmp_path / "cmp.png"
    done = tessera("compare", blends / "lit.blend", "-o", out, "--eevee")
    assert done.returncode == 0, done.stdout + done.stderr
    pixels = image(out)
    assert pixels.shape[:2] == (2 * (LABEL + H) + GAP, 3 * W + 2 * GAP)   # Workbench row, Eevee row
    seconds, psnr, flip, ssim = metrics(done.stdout, "Eevee")
    assert psnr > 40 and flip < 0.05, done.stdout
    assert seconds > 0


def test_missing_file_is_a_clear_error(tmp_path):
    done = tessera("compare", tmp_path / "nowhere.blend", "-o", tmp_path / "cmp.png")
    assert done.returncode == 2
    assert "nowhere.blend" in done.stderr and "no such file" in done.stderr
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "cmp.png").exists()


def test_no_camera_is_a_clear_error(blends, tmp_path):
    done = tessera("compare", blends / "nocam.blend", "-o", tmp_path / "cmp.png")
    assert done.returncode == 2
    assert "no camera" in done.stderr and "Traceback" not in done.stderr


def test_render_blend_writes_the_image(blends, tmp_path):
    out = tmp_path / "out.png"
    done = tessera("render", blends / "cube.blend", "-o", out)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "Tessera render report" in done.stdout
    assert re.search(rf"wrote .*out\.png: {W}x{H}", done.stdout), done.stdout
    pixels = image(out)
    assert pixels.shape == (H, W, 4)
    assert len(np.unique(pixels.reshape(-1, 4), axis=0)) > 10      # a lit cube, not a blank frame


def test_render_blend_options_and_exr(blends, tmp_path):
    out = tmp_path / "out.exr"
    done = tessera("render", blends / "cube.blend", "-o", out, "--width", 40, "--height", 30,
                   "--lighting", "UNLIT", "--aa-samples", 4)
    assert done.returncode == 0, done.stdout + done.stderr
    pixels = image(out)
    assert pixels.shape[:2] == (30, 40)
    # UNLIT: the cube's face is its base colour, linear in the EXR
    assert np.isclose(pixels[15, 20, :3], (0.9, 0.4, 0.1), atol=0.02).all(), pixels[15, 20]


def test_render_blend_errors(blends, tmp_path):
    done = tessera("render", tmp_path / "nowhere.blend", "-o", tmp_path / "out.png")
    assert done.returncode == 2 and "no such file" in done.stderr and "Traceback" not in done.stderr
    (tmp_path / "a_file").write_text("")
    done = tessera("render", blends / "cube.blend", "-o", tmp_path / "a_file" / "out.png")
    assert done.returncode == 2 and "is a file, not a folder" in done.stderr and "Traceback" not in done.stderr
    done = tessera("render", blends / "cube.blend", "-o", tmp_path / "out.exr", "--backface-culling")
    assert done.returncode == 2 and "not available for a .blend" in done.stderr


def test_a_single_image_into_a_missing_folder_makes_it_as_frames_do(blends, tmp_path):
    out = tmp_path / "new folder" / "deeper" / "out.png"
    done = tessera("render", blends / "cube.blend", "-o", out, "--width", 16, "--height", 12)
    assert done.returncode == 0, done.stdout + done.stderr
    assert image(out).shape[:2] == (12, 16)


def test_a_file_with_a_video_output_is_compared_and_rendered_to_images(blends, tmp_path):
    """The tools switch the output to still images in memory; the file keeps its video output."""
    src = blends / "video.blend"
    before = digest(src)
    done = tessera("compare", src, "-o", tmp_path / "cmp.png")
    assert done.returncode == 0 and "Traceback" not in done.stderr, done.stdout[-2000:] + done.stderr[-2000:]
    assert image(tmp_path / "cmp.png").shape[1] > 2 * W
    for name in ("out.png", "out.exr"):
        done = tessera("render", src, "-o", tmp_path / name)
        assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
        assert image(tmp_path / name).shape[:2] == (H, W)
    assert digest(src) == before


@pytest.mark.parametrize("flags", [("--width", 1), ("--height", 3), ("--width", 70000)])
def test_a_size_blender_cannot_render_is_refused_before_blender_starts(blends, tmp_path, flags):
    """Blender clamps a side to 4 ... 65536 pixels without a word; the command says so instead."""
    for command in (("render", blends / "cube.blend"), ("render", blends / "cube.blend", "--frames", "1-2"),
                    ("compare", blends / "cube.blend")):
        out = tmp_path / ("f_####.png" if "--frames" in command else "out.png")
        done = tessera(*command, "-o", out, *flags)
        assert done.returncode == 2, done.stdout[-1000:] + done.stderr[-1000:]
        assert f"{flags[0]} {flags[1]}" in done.stderr and "4 to 65536" in done.stderr
        assert "Traceback" not in done.stderr and not list(tmp_path.iterdir())
