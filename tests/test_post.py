import os

import numpy as np
import OpenImageIO as oiio
import pytest

import tessera
from tessera import post
from tessera.demo import demo_scene, demo_settings

SRGB_HALF = 0.7353569830524495  # linear 0.5, exact sRGB curve


def premultiplied_image(height=6, width=5, seed=0):
    rng = np.random.default_rng(seed)
    alpha = rng.uniform(0.1, 1.0, (height, width, 1))
    straight = rng.uniform(0.0, 1.0, (height, width, 3))
    return np.concatenate([straight * alpha, alpha], axis=2).astype(np.float32)


@pytest.fixture(scope="module")
def frame_with_passes():
    return tessera.render(demo_scene(32, 24), demo_settings(32, 24, passes=("depth", "normal", "uv")))


def by_channel(path):
    pixels = post.read_image(path)
    return {name: pixels[:, :, i] for i, name in enumerate(post.channel_names(path))}


# --- to_display ----------------------------------------------------------------

def test_to_display_known_values():
    out = post.to_display([[0.5, 0.0, 2.0, 1.0]])
    np.testing.assert_allclose(out, [[SRGB_HALF, 0.0, 1.0, 1.0]], atol=1e-7)
    np.testing.assert_allclose(post.to_display([0.5, 0.5, 0.5]), [SRGB_HALF] * 3, atol=1e-7)
    assert out.dtype == np.float32


def test_to_display_unpremultiplies_and_clears_transparent_pixels():
    out = post.to_display([[0.25, 0.25, 0.25, 0.5], [0.3, 0.2, 0.1, 0.0]])
    np.testing.assert_allclose(out, [[SRGB_HALF] * 3 + [0.5], [0, 0, 0, 0]], atol=1e-7)


def test_to_display_never_returns_nan():
    out = post.to_display([[np.nan, 0.5, np.inf, 1.0], [0.5, 0.5, 0.5, np.nan], [-np.inf, 1, 1, np.inf]])
    assert np.isfinite(out).all() and out.min() >= 0 and out.max() <= 1
    assert out[0, 0] == 0 and out[0, 2] == 1
    assert (out[1] == 0).all()


def test_to_display_rejects_unknown_view_and_channel_count():
    with pytest.raises(ValueError, match="view"):
        post.to_display([0.5, 0.5, 0.5], view="Filmic")
    with pytest.raises(ValueError, match="channels"):
        post.to_display([[0.5, 0.5]])


# --- round trips ---------------------------------------------------------------

@pytest.mark.parametrize("ext,bits", [(".png", 8), (".png", 16), (".tif", 16), (".tiff", 8)])
def test_display_formats_store_straight_srgb(tmp_path, ext, bits):
    color = premultiplied_image()
    path = tmp_path / f"img{ext}"
    post.write_image(path, color, bits=bits)
    back = post.read_image(path)
    assert back.shape == color.shape
    np.testing.assert_allclose(back, post.to_display(color), atol=0.5 / (2 ** bits - 1) + 1e-6)


def test_png_defaults_to_8_bits(tmp_path):
    post.write_image(tmp_path / "a.png", premultiplied_image())
    inp = oiio.ImageInput.open(str(tmp_path / "a.png"))
    assert inp.spec().format == oiio.UINT8
    inp.close()


def test_jpeg_is_the_image_over_black(tmp_path):
    color = np.zeros((16, 16, 4), np.float32)
    color[..., 0], color[..., 3] = 0.25, 0.5  # half-covered, straight red 0.5
    post.write_image(tmp_path / "a.jpg", color)
    back = post.read_image(tmp_path / "a.jpg")
    assert back.shape == (16, 16, 3)
    np.testing.assert_allclose(back[..., 0], post.to_display(color[..., :3])[..., 0], atol=3 / 255)


def test_exr_float_round_trip_is_exact(tmp_path):
    color = premultiplied_image() * np.float32(7.5)  # scene-linear: beyond 1 is kept
    post.write_image(tmp_path / "a.exr", color)
    back = post.read_image(tmp_path / "a.exr")
    np.testing.assert_array_equal(back, color)
    assert post.channel_names(tmp_path / "a.exr") == ("R", "G", "B", "A")


def test_exr_half_rounds_to_half(tmp_path):
    color = premultiplied_image()
    color[0, 0, 0] = 1e6  # beyond half's range: clamped, not inf
    post.write_image(tmp_path / "a.exr", color, bits=16)
    back = post.read_image(tmp_path / "a.exr")
    np.testing.assert_array_equal(back, np.clip(color, 0, 65504).astype(np.float16).astype(np.float32))


@pytest.mark.parametrize("bits", [32, 16])
def test_exr_passes(tmp_path, frame_with_passes, bits):
    f = frame_with_passes
    post.write_image(tmp_path / "p.exr", f, passes=True, bits=bits)
    ch = by_channel(tmp_path / "p.exr")
    assert set(ch) == {"R", "G", "B", "A", "Z", "normal.X", "normal.Y", "normal.Z", "uv.U", "uv.V"}
    # depth stays 32-bit float even in a half file; +inf background survives
    np.testing.assert_array_equal(ch["Z"], f.depth)
    assert np.isinf(ch["Z"]).any() and np.isfinite(ch["Z"]).any()
    tol = 0 if bits == 32 else 2e-3
    for i, axis in enumerate("XYZ"):
        np.testing.assert_allclose(ch[f"normal.{axis}"], f.normal[..., i], atol=tol)
    np.testing.assert_allclose(ch["uv.U"], f.uv[..., 0], rtol=tol)
    np.testing.assert_allclose(ch["uv.V"], f.uv[..., 1], rtol=tol)
    np.testing.assert_allclose(ch["A"], f.color[..., 3], atol=tol)


def test_exr_without_passes_flag_holds_colour_only(tmp_path, frame_with_passes):
    post.write_image(tmp_path / "p.exr", frame_with_passes)
    assert post.channel_names(tmp_path / "p.exr") == ("R", "G", "B", "A")


# --- atomic writes and errors --------------------------------------------------

def existing_target(tmp_path, name="keep.png"):
    target = tmp_path / name
    target.write_bytes(b"original content")
    return target


def assert_untouched(tmp_path, target):
    assert target.read_bytes() == b"original content"
    assert sorted(os.listdir(tmp_path)) == [target.name]


def test_nan_is_refused_and_target_kept(tmp_path):
    target = existing_target(tmp_path)
    color = premultiplied_image()
    color[2, 3, 1] = np.nan
    with pytest.raises(ValueError, match=r"row 2, column 3"):
        post.write_image(target, color)
    assert_untouched(tmp_path, target)


def test_nan_in_a_pass_is_refused(tmp_path, frame_with_passes):
    target = existing_target(tmp_path, "keep.exr")
    broken = tessera.Frame(color=frame_with_passes.color, depth=frame_with_passes.depth.copy(),
                           normal=None, uv=None, report=frame_with_passes.report)
    broken.depth[0, 0] = np.nan
    with pytest.raises(ValueError, match="depth pass"):
        post.write_image(target, broken, passes=True)
    assert_untouched(tmp_path, target)


def test_unsupported_channel_count_is_refused(tmp_path):
    target = existing_target(tmp_path)
    with pytest.raises(ValueError, match="1|3|4"):
        post.write_image(target, np.zeros((4, 4, 2), np.float32))
    assert_untouched(tmp_path, target)


def test_failure_while_writing_removes_the_temporary(tmp_path, monkeypatch):
    target = existing_target(tmp_path)

    def half_written(tmp, pixels, spec, path):
        with open(tmp, "wb") as f:
            f.write(b"\x89PNG truncated")
        raise ValueError(f"cannot write {path!r}: disk full")

    monkeypatch.setattr(post, "_write_with_oiio", half_written)
    with pytest.raises(ValueError, match="disk full"):
        post.write_image(target, premultiplied_image())
    assert_untouched(tmp_path, target)


def test_failure_to_rename_removes_the_temporary(tmp_path, monkeypatch):
    target = existing_target(tmp_path)

    def refuse(src, dst):
        raise PermissionError("no")

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(PermissionError):
        post.write_image(target, premultiplied_image())
    monkeypatch.undo()
    assert_untouched(tmp_path, target)


def test_overwrite_replaces_and_leaves_nothing_behind(tmp_path):
    target = existing_target(tmp_path)
    post.write_image(target, premultiplied_image())
    assert post.read_image(target).shape == (6, 5, 4)
    assert os.listdir(tmp_path) == [target.name]
    umask = os.umask(0)
    os.umask(umask)
    assert os.stat(target).st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600


def test_unsupported_extension(tmp_path):
    with pytest.raises(ValueError, match=r"'\.bmp'.*\.png.*\.exr"):
        post.write_image(tmp_path / "a.bmp", premultiplied_image())
    with pytest.raises(ValueError, match="none"):
        post.write_image(tmp_path / "noext", premultiplied_image())
    assert os.listdir(tmp_path) == []


def test_missing_directory_is_not_created(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        post.write_image(tmp_path / "missing" / "a.png", premultiplied_image())
    assert not (tmp_path / "missing").exists()


def test_directory_as_target(tmp_path):
    (tmp_path / "d.png").mkdir()
    with pytest.raises(IsADirectoryError):
        post.write_image(tmp_path / "d.png", premultiplied_image())


def test_bad_bits_and_passes_outside_exr(tmp_path, frame_with_passes):
    with pytest.raises(ValueError, match="bits"):
        post.write_image(tmp_path / "a.png", premultiplied_image(), bits=12)
    with pytest.raises(ValueError, match="exr"):
        post.write_image(tmp_path / "a.png", frame_with_passes, passes=True)


def test_read_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        post.read_image(tmp_path / "nope.png")
