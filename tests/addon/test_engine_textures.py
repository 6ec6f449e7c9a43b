"""Image textures in headless renders: image sequences and movies at the render's
frame (Blender's image-user rule), and float images with NaN, infinite or
negative texels (replaced, with one warning)."""
import importlib
import math

import bpy
import numpy as np
import OpenImageIO as oiio
import pytest

RED, GREEN, BLUE = (0.9, 0.1, 0.1), (0.1, 0.9, 0.1), (0.1, 0.1, 0.9)


@pytest.fixture
def textures(tessera_addon):
    """The installed extension's texture module (the code Blender runs)."""
    return importlib.import_module(tessera_addon + ".addon.export.textures")


def write_image(path, pixels, fmt="uint8"):
    pixels = np.ascontiguousarray(pixels, np.float32)
    h, w, c = pixels.shape
    out = oiio.ImageOutput.create(str(path))
    assert out is not None, oiio.geterror()
    assert out.open(str(path), oiio.ImageSpec(w, h, c, fmt)), out.geterror()
    assert out.write_image(pixels), out.geterror()
    out.close()
    return path


def solid(colour, size=8):
    a = np.ones((size, size, 4), np.float32)
    a[..., :3] = colour
    return a


def write_sequence(directory, colours=(RED, GREEN, BLUE), name="rseq_{:04d}.png"):
    paths = [write_image(directory / name.format(i), solid(c)) for i, c in enumerate(colours, start=1)]
    return paths


def textured_plane(scene, image):
    """A plane filling the middle of the clean_scene camera, its base colour the image; UNLIT, transparent film."""
    bpy.ops.mesh.primitive_plane_add(size=4, location=(0, 0, 1), rotation=(math.pi / 2, 0, 0))
    obj = bpy.context.active_object
    mat = bpy.data.materials.new("Tex")
    if mat.node_tree is None:   # Blender 4.x: nodes are opt-in
        mat.use_nodes = True
    node = mat.node_tree.nodes.new("ShaderNodeTexImage")
    node.image = image
    node.interpolation = "Closest"
    mat.node_tree.links.new(node.outputs["Color"], mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"])
    obj.data.materials.append(mat)
    scene.tessera.lighting = "UNLIT"
    scene.tessera.aa = "NONE"
    scene.render.film_transparent = True
    return obj, node


def render_colour(scene, path, frame=None):
    """The mean colour of the covered pixels of an F12 render (as written to a float EXR)."""
    if frame is not None:
        scene.frame_set(frame)
    scene.render.filepath = str(path)
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):
        settings.media_type = "IMAGE"
    settings.file_format = "OPEN_EXR"
    assert bpy.ops.render.render(write_still=True) == {"FINISHED"}
    inp = oiio.ImageInput.open(str(path))
    img = inp.read_image(format="float")
    inp.close()
    assert np.isfinite(img).all()
    covered = img[..., 3] > 0.99
    assert covered.sum() > 500
    return img[covered][:, :3].mean(axis=0)


def srgb_decoded(c):
    c = np.asarray(c, float)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def assert_colour(got, srgb_colour, what=""):
    assert np.allclose(got, srgb_decoded(srgb_colour), atol=0.01), (what, got, srgb_colour)


def sequence_image(path, duration, start=1, offset=0, cyclic=False):
    image = bpy.data.images.load(str(path))
    image.source = "SEQUENCE"
    return image, dict(frame_duration=duration, frame_start=start, frame_offset=offset, use_cyclic=cyclic)


def set_user(node, settings):
    for k, v in settings.items():
        setattr(node.image_user, k, v)


# ---------------------------------------------------------------- sequences

def test_sequence_follows_the_render_frame(clean_scene, tmp_path, capfd):
    """r04: frames 1, 2, 3, 1, 2, 3 render red, green, blue, red, green, blue (magenta and a stuck frame before)."""
    first = write_sequence(tmp_path)[0]
    image, user = sequence_image(first, 3)
    _, node = textured_plane(clean_scene, image)
    set_user(node, user)
    for i, frame in enumerate((1, 2, 3, 1, 2, 3)):
        got = render_colour(clean_scene, tmp_path / f"f{i}.exr", frame)
        assert_colour(got, (RED, GREEN, BLUE)[frame - 1], f"frame {frame}")
        if i == 0:
            # what the viewport or any Blender engine does: load the image's buffer (here Workbench)
            clean_scene.render.engine = "BLENDER_WORKBENCH"
            clean_scene.display.shading.color_type = "TEXTURE"
            clean_scene.render.filepath = str(tmp_path / "wb.png")
            bpy.ops.render.render(write_still=True)
            clean_scene.render.engine = "TESSERA"
    out = capfd.readouterr()
    assert "(sequence)" not in out.out + out.err and "magenta" not in out.out + out.err


@pytest.mark.parametrize("user,frames,expected", [
    (dict(start=2), (2, 3, 4, 9), (RED, GREEN, BLUE, BLUE)),              # starts at scene frame 2, holds the last
    (dict(offset=1), (1, 2, 5), (GREEN, BLUE, BLUE)),                      # offset 1: image frames 2, 3, 3
    (dict(cyclic=True), (3, 4, 5, 7), (BLUE, RED, GREEN, RED)),            # wraps after 3 frames
    (dict(start=5, cyclic=True), (5, 4, 3, 8), (RED, BLUE, GREEN, RED)),  # wraps before the start too
])
def test_sequence_start_offset_and_cyclic(clean_scene, tmp_path, user, frames, expected):
    first = write_sequence(tmp_path)[0]
    duration = 2 if "offset" in user else 3
    image, settings = sequence_image(first, duration, **user)
    _, node = textured_plane(clean_scene, image)
    set_user(node, settings)
    for frame, colour in zip(frames, expected):
        assert_colour(render_colour(clean_scene, tmp_path / f"f{frame}.exr", frame), colour, f"frame {frame}")


def test_missing_sequence_frame_is_magenta_with_a_warning_not_a_stale_frame(clean_scene, tmp_path, capfd):
    first = write_sequence(tmp_path)[0]
    image, settings = sequence_image(first, 5)
    _, node = textured_plane(clean_scene, image)
    set_user(node, settings)
    assert_colour(render_colour(clean_scene, tmp_path / "a.exr", 2), GREEN)
    capfd.readouterr()
    got = render_colour(clean_scene, tmp_path / "b.exr", 4)
    assert np.allclose(got, (1, 0, 1), atol=1e-3)
    out = capfd.readouterr()
    text = out.out + out.err
    assert "rseq_0001.png" in text and "rseq_0004.png" in text and "frame 4" in text and "magenta" in text, text


def test_frame_rule_and_frame_path_match_blender(clean_scene, textures):
    """image_user_frame against Blender's own computation (the evaluated image user's
    frame_current) and sequence_frame_path against Image.filepath_from_user."""
    image = bpy.data.images.new("seq", 4, 4)
    image.source = "FILE"
    image.filepath = "/tmp/tex/shot_v2_frame_007.exr"
    image.source = "SEQUENCE"
    obj, node = textured_plane(clean_scene, image)
    node.image_user.use_auto_refresh = True   # Blender recomputes the frame on every frame change
    checked = 0
    for duration, start, offset, cyclic in ((3, 1, 0, False), (3, 1, 0, True), (3, 5, 2, True),
                                            (4, -2, -3, False), (0, 1, 5, False), (7, 3, 10, True)):
        set_user(node, dict(frame_duration=duration, frame_start=start, frame_offset=offset, use_cyclic=cyclic))
        for frame in range(-4, 13):
            clean_scene.frame_set(frame)
            evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
            user = evaluated.material_slots[0].material.node_tree.nodes[node.name].image_user
            ours = textures.node_frame(node.image_user, frame)
            assert ours == user.frame_current, (duration, start, offset, cyclic, frame)
            path = textures.sequence_frame_path(image.filepath, ours)
            assert path == image.filepath_from_user(image_user=user), (path, ours)
            checked += 1
    assert checked == 6 * 17
    # no digits: Blender puts the number before the extension
    assert textures.sequence_frame_path("/a/b.c/tex.png", 12) == "/a/b.c/tex12.png"


# ---------------------------------------------------------------- movies

def write_movie(path):
    """A 3-frame red/green/blue movie (FFV1 in Matroska), written by Blender's own FFmpeg."""
    scene = bpy.data.scenes.new("movie")
    scene.render.resolution_x = scene.render.resolution_y = 16
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    editor = scene.sequence_editor_create()
    strips = editor.strips if hasattr(editor, "strips") else editor.sequences
    for i, colour in enumerate((RED, GREEN, BLUE)):
        span = {"length": 1} if bpy.app.version >= (5, 0, 0) else {"frame_end": i + 2}
        strips.new_effect(name=f"c{i}", type="COLOR", channel=1, frame_start=i + 1, **span).color = colour
    scene.frame_start, scene.frame_end = 1, 3
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):
        settings.media_type = "VIDEO"
    settings.file_format = "FFMPEG"
    scene.render.ffmpeg.format, scene.render.ffmpeg.codec = "MKV", "FFV1"
    scene.render.filepath = str(path)
    scene.render.use_file_extension = False
    with bpy.context.temp_override(scene=scene):
        assert bpy.ops.render.render(animation=True, scene=scene.name) == {"FINISHED"}
    bpy.data.scenes.remove(scene)
    assert path.stat().st_size > 0
    return path


def test_movie_renders_the_asked_frame_or_says_why_not(clean_scene, tmp_path, textures, capfd):
    movie = bpy.data.images.load(str(write_movie(tmp_path / "rgb.mkv")))
    assert movie.source == "MOVIE" and movie.frame_duration == 3
    _, node = textured_plane(clean_scene, movie)
    set_user(node, dict(frame_duration=3))
    capfd.readouterr()
    got = render_colour(clean_scene, tmp_path / "m.exr", 2)
    out = capfd.readouterr()
    text = out.out + out.err
    if textures.movie_reader_available():
        assert_colour(got, GREEN)
    else:
        # the OpenImageIO wheels of PyPI (and Blender's own) come without FFmpeg: magenta, and why
        assert np.allclose(got, (1, 0, 1), atol=1e-3)
        assert "image 'rgb.mkv' is a movie" in text and "FFmpeg" in text and "frame 2" in text, text


def test_a_movie_frame_is_its_subimage_clamped_to_the_length(tmp_path, textures):
    """The frame -> subimage step of the movie reader, on a real 3-page TIFF read through OpenImageIO."""
    path = str(tmp_path / "pages.tif")
    pages = [solid(c, 4) for c in (RED, GREEN, BLUE)]
    out = oiio.ImageOutput.create(path)
    assert out.supports("multiimage")
    assert out.open(path, [oiio.ImageSpec(4, 4, 4, "float")] * 3), out.geterror()
    for i, page in enumerate(pages):
        if i:
            assert out.open(path, oiio.ImageSpec(4, 4, 4, "float"), "AppendSubimage"), out.geterror()
        assert out.write_image(page), out.geterror()
    out.close()
    for index, colour in ((0, RED), (1, GREEN), (2, BLUE), (7, BLUE), (-1, RED)):
        texture, warnings = textures._read_file(path, "linear", "pages", frame_index=index)
        assert np.allclose(texture.levels[0][0, 0, :3], colour, atol=1e-6), index
        assert warnings == []


# ---------------------------------------------------------------- bad texels

def test_nan_inf_and_negative_texels_are_replaced_with_one_warning(clean_scene, tmp_path, tessera_addon, capfd):
    pixels = solid((0.25, 0.5, 0.75), 16)
    pixels[0, 0, 0] = pixels[3, 5, 1] = pixels[7, 7, :3] = np.nan     # 3 texels with NaN
    pixels[10, 2, 2] = np.inf                                           # 1 with inf
    pixels[12, 12, 0] = -2.0                                            # 1 negative
    path = write_image(tmp_path / "bad.exr", pixels, "float")
    image = bpy.data.images.load(str(path))
    image.colorspace_settings.name = "Non-Color"
    textured_plane(clean_scene, image)
    export = importlib.import_module(tessera_addon + ".addon.export")
    for attempt in range(2):   # read, then from the cache: the warning comes with the texture each time
        ex = export.export_scene(bpy.context.evaluated_depsgraph_get())
        bad = [w for w in ex.warnings if "bad.exr" in w]
        assert len(bad) == 1, ex.warnings
        assert "5 of 256 texels" in bad[0] and "4 NaN or infinite" in bad[0] and "1 negative" in bad[0], bad
        level0 = ex.scene.materials[0].texture.levels[0]
        assert np.isfinite(level0).all() and level0.min() >= 0
        # storage runs bottom row first: the file's row 0 is row 15; only the bad channels are 0
        assert np.allclose(level0[15, 0, :3], (0.0, 0.5, 0.75)) and np.allclose(level0[8, 7, :3], 0.0)
        assert np.allclose(level0[15, 1, :3], (0.25, 0.5, 0.75))
    assert any("1 from cache" in n for n in ex.notes)
    capfd.readouterr()
    colour = render_colour(clean_scene, tmp_path / "out.exr")          # no NaN pixel (checked inside)
    assert np.allclose(colour, (0.25, 0.5, 0.75), atol=0.02)
    out = capfd.readouterr()
    assert (out.out + out.err).count("5 of 256 texels") == 1
