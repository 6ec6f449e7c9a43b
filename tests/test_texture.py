import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tessera.texture import (
    FILTERS, WRAP_MODES, Texture, build_mip_pyramid, linear_to_srgb, mip_level,
    pack_textures, sample, sample_bilinear, sample_nearest, sample_trilinear,
    srgb_to_linear)


def random_level(height, width, seed=0):
    return np.random.default_rng(seed).random((height, width, 4), dtype=np.float32)


def texel_rows(*rows):
    """A bottom-origin level from rows of scalar values, replicated into RGBA."""
    values = np.array(rows, dtype=np.float32)
    return np.ascontiguousarray(np.repeat(values[:, :, None], 4, axis=2))


# --- colour ------------------------------------------------------------------

def test_srgb_known_values():
    assert srgb_to_linear(0.5) == pytest.approx(0.21404114, abs=1e-8)
    assert srgb_to_linear(0.0) == 0.0
    assert srgb_to_linear(1.0) == pytest.approx(1.0, abs=1e-15)
    assert srgb_to_linear(0.04045) == pytest.approx(0.04045 / 12.92, abs=1e-15)
    assert linear_to_srgb(0.21404114) == pytest.approx(0.5, abs=1e-7)


def test_srgb_round_trip_and_clamp():
    c = np.linspace(0.0, 1.0, 10001)
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(c)), c, atol=1e-12)
    np.testing.assert_allclose(linear_to_srgb([-0.5, 2.0]), [0.0, 1.0], atol=1e-15)


def test_srgb_decodes_colour_but_never_alpha():
    pixels = np.full((1, 1, 4), 128, dtype=np.uint8)
    texel = Texture.from_array(pixels).levels[0][0, 0]
    np.testing.assert_array_equal(texel[:3], np.float32(srgb_to_linear(128 / 255)))
    assert texel[3] == np.float32(128 / 255)


def test_float_input_defaults_to_linear_and_srgb_float_is_decoded():
    pixels = np.full((1, 1, 4), 0.5, dtype=np.float32)
    np.testing.assert_array_equal(Texture.from_array(pixels).levels[0][0, 0], 0.5)
    decoded = Texture.from_array(pixels, colorspace="sRGB").levels[0][0, 0]
    np.testing.assert_allclose(decoded, [0.21404114] * 3 + [0.5], atol=1e-7)


def test_channel_expansion():
    grey = Texture.from_array(np.array([[0.25]], np.float32)).levels[0][0, 0]
    np.testing.assert_array_equal(grey, [0.25, 0.25, 0.25, 1.0])
    grey_alpha = np.array([[[0, 65535]]], np.uint16)
    np.testing.assert_array_equal(
        Texture.from_array(grey_alpha, colorspace="linear").levels[0][0, 0], [0, 0, 0, 1])
    rgb = Texture.from_array(np.array([[[0.1, 0.2, 0.3]]], np.float64)).levels[0][0, 0]
    np.testing.assert_allclose(rgb, [0.1, 0.2, 0.3, 1.0], rtol=1e-7)


def test_origin_top_flips_rows_and_bottom_keeps_them():
    pixels = np.arange(6, dtype=np.float32).reshape(3, 2)
    top = Texture.from_array(pixels).levels[0][..., 0]
    bottom = Texture.from_array(pixels, origin="bottom").levels[0][..., 0]
    np.testing.assert_array_equal(top, pixels[::-1])
    np.testing.assert_array_equal(bottom, pixels)


# --- validation --------------------------------------------------------------

@pytest.mark.parametrize("bad", [np.nan, np.inf, -0.25])
def test_bad_texel_is_named_in_input_coordinates(bad):
    pixels = np.zeros((4, 5, 3), np.float32)
    pixels[1, 3, 2] = bad
    pixels[3, 0, 0] = bad  # later in input order, must not be the one reported
    with pytest.raises(ValueError, match=r"bricks.*row 1, column 3"):
        Texture.from_array(pixels, name="bricks")


def test_float64_overflowing_float32_is_rejected():
    with pytest.raises(ValueError, match="row 0, column 0"):
        Texture.from_array(np.array([[1e300]]))


@pytest.mark.parametrize("shape", [(0, 4, 4), (4, 0, 3), (0, 0)])
def test_empty_image_rejected(shape):
    with pytest.raises(ValueError, match="wall.*empty"):
        Texture.from_array(np.zeros(shape, np.float32), name="wall")


@pytest.mark.parametrize("shape", [(4,), (2, 2, 2, 2), (2, 2, 5)])
def test_bad_shape_rejected(shape):
    with pytest.raises(ValueError, match="texture.*shape"):
        Texture.from_array(np.zeros(shape, np.float32))


@pytest.mark.parametrize("dtype", [np.complex64, object, np.int32, bool])
def test_bad_dtype_rejected(dtype):
    with pytest.raises(ValueError, match="unsupported pixel dtype"):
        Texture.from_array(np.zeros((2, 2, 4), dtype))


def test_bad_colorspace_and_origin_rejected():
    with pytest.raises(ValueError, match="colorspace"):
        Texture.from_array(np.zeros((1, 1)), colorspace="ACES")
    with pytest.raises(ValueError, match="origin"):
        Texture.from_array(np.zeros((1, 1)), origin="left")


# --- from_file ---------------------------------------------------------------

oiio = pytest.importorskip("OpenImageIO")


def write_image(path, pixels, fmt):
    height, width, channels = pixels.shape
    out = oiio.ImageOutput.create(str(path))
    assert out is not None, oiio.geterror()
    assert out.open(str(path), oiio.ImageSpec(width, height, channels, fmt)), out.geterror()
    assert out.write_image(pixels), out.geterror()
    out.close()


def test_from_file_png_is_srgb_and_rows_flip(tmp_path):
    pixels = np.full((3, 5, 4), 128, np.uint8)
    pixels[0, 0] = (255, 0, 0, 255)  # top-left of the file
    path = tmp_path / "tile.png"
    write_image(path, pixels, "uint8")
    texture = Texture.from_file(path)
    level = texture.levels[0]
    assert (texture.width, texture.height) == (5, 3)
    np.testing.assert_array_equal(level[2, 0], [1, 0, 0, 1])
    np.testing.assert_array_equal(level[0, 0, :3], np.float32(srgb_to_linear(128 / 255)))
    assert level[0, 0, 3] == np.float32(128 / 255)
    assert texture.name == str(path)


def test_from_file_exr_is_linear(tmp_path):
    pixels = np.full((2, 4, 4), 0.3, np.float32)
    pixels[0, 0] = (2.5, 0.0, 0.0, 1.0)
    path = tmp_path / "light.exr"
    write_image(path, pixels, "float")
    level = Texture.from_file(path, name="light").levels[0]
    np.testing.assert_array_equal(level[0, 0], np.float32(0.3))
    np.testing.assert_array_equal(level[1, 0], [2.5, 0.0, 0.0, 1.0])


def test_from_file_explicit_colorspace_overrides(tmp_path):
    path = tmp_path / "data.png"
    write_image(path, np.full((1, 1, 4), 51, np.uint8), "uint8")
    assert Texture.from_file(path, colorspace="linear").levels[0][0, 0, 0] == np.float32(0.2)


def test_from_file_16_bit_grey_is_srgb(tmp_path):
    path = tmp_path / "height.tif"
    write_image(path, np.array([[[0]], [[32768]]], np.uint16), "uint16")
    level = Texture.from_file(path).levels[0]
    expected = np.float32(srgb_to_linear(32768 / 65535))
    np.testing.assert_array_equal(level[0, 0], [expected] * 3 + [1])  # last file row
    np.testing.assert_array_equal(level[1, 0], [0, 0, 0, 1])


def test_from_file_missing_raises_with_path(tmp_path):
    path = tmp_path / "nope.png"
    with pytest.raises(ValueError, match="nope.png"):
        Texture.from_file(path)


# --- mip pyramid -------------------------------------------------------------

def expected_sizes(width, height):
    sizes = [(width, height)]
    while sizes[-1] != (1, 1):
        w, h = sizes[-1]
        sizes.append((max(1, w // 2), max(1, h // 2)))
    return sizes


@pytest.mark.parametrize("width, height", [(1000, 600), (1, 7), (17, 3), (1, 1), (256, 256)])
def test_pyramid_sizes_and_mean(width, height):
    levels = build_mip_pyramid(random_level(height, width, seed=width + height))
    assert [(lv.shape[1], lv.shape[0]) for lv in levels] == expected_sizes(width, height)
    assert levels[-1].shape == (1, 1, 4)
    for level in levels:
        assert level.dtype == np.float32 and level.flags.c_contiguous
        np.testing.assert_allclose(level.mean(axis=(0, 1), dtype=np.float64),
                                   levels[0].mean(axis=(0, 1), dtype=np.float64), atol=1e-6)


def extra_texels(width, height):
    return sum(w * h for w, h in expected_sizes(width, height)[1:])


def test_pyramid_extra_memory_one_third_for_near_square():
    for width, height in [(1000, 600), (16384, 16384), (4096, 4096), (333, 333), (1, 1)]:
        assert extra_texels(width, height) <= width * height / 3


@given(st.integers(1, 5000), st.integers(1, 5000))
def test_pyramid_extra_memory_bound_any_size(width, height):
    # Once one side reaches 1 each level only halves, so thin textures exceed
    # 1/3; what floor halving does guarantee is the weaker bound below.
    extra = extra_texels(width, height)
    assert extra <= width * height / 3 + max(width, height)
    assert extra < width * height or width * height == 1


def test_non_square_textures_can_exceed_one_third():
    assert extra_texels(1, 7) == 4 and extra_texels(17, 3) == 15
    # Even 2:1 power-of-two exceeds it, by the final 1x1 level.
    assert extra_texels(4096, 2048) == 4096 * 2048 // 3 + 1


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40), st.integers(0, 2**32 - 1))
def test_pyramid_preserves_mean_any_size(width, height, seed):
    levels = build_mip_pyramid(random_level(height, width, seed))
    mean = levels[0].mean(axis=(0, 1), dtype=np.float64)
    for level in levels[1:]:
        np.testing.assert_allclose(level.mean(axis=(0, 1), dtype=np.float64), mean, atol=1e-6)


def test_power_of_two_level_is_2x2_average():
    level0 = random_level(8, 16)
    level1 = build_mip_pyramid(level0)[1]
    quads = level0.astype(np.float64).reshape(4, 2, 8, 2, 4).mean(axis=(1, 3))
    np.testing.assert_allclose(level1, quads, atol=1e-7)


def test_npot_box_weights_are_exact():
    # 5 -> 2: output 0 covers [0, 2.5) -> texels 0, 1 and half of 2.
    level0 = texel_rows([1.0, 2.0, 4.0, 8.0, 16.0])
    level1 = build_mip_pyramid(level0)[1][..., 0]
    np.testing.assert_allclose(level1, [[(1 + 2 + 2) / 2.5, (2 + 8 + 16) / 2.5]], rtol=1e-7)


def test_constant_texture_stays_constant():
    level0 = np.full((37, 23, 4), 0.7, np.float32)
    for level in build_mip_pyramid(level0):
        np.testing.assert_allclose(level, 0.7, rtol=1e-6)


# --- samplers ----------------------------------------------------------------

def ramp_level(width, height):
    u = (np.arange(width) + 0.5) / width
    v = (np.arange(height) + 0.5) / height
    uu, vv = np.meshgrid(u, v)
    channels = [0.3 * uu + 2.0 * vv + 0.1, 1.5 * uu - 0.2 * vv + 1.0, 0.9 * vv + 0.05, 0 * uu + 1]
    return np.stack(channels, axis=-1).astype(np.float32)


@pytest.mark.parametrize("width, height", [(8, 8), (13, 5)])
def test_bilinear_exact_on_linear_ramp(width, height):
    level = ramp_level(width, height)
    rng = np.random.default_rng(3)
    u = rng.uniform(0.5 / width, 1 - 0.5 / width, 2000)
    v = rng.uniform(0.5 / height, 1 - 0.5 / height, 2000)
    got = sample_bilinear(level, u, v, "EXTEND")
    np.testing.assert_allclose(got[:, 0], 0.3 * u + 2.0 * v + 0.1, atol=1e-6)
    np.testing.assert_allclose(got[:, 1], 1.5 * u - 0.2 * v + 1.0, atol=1e-6)
    np.testing.assert_allclose(got[:, 2], 0.9 * v + 0.05, atol=1e-6)


def test_nearest_returns_containing_texel():
    level = random_level(5, 7)
    rng = np.random.default_rng(1)
    u, v = rng.random((2, 3, 50))
    got = sample_nearest(level, u, v, "REPEAT")
    assert got.shape == (3, 50, 4)
    expected = level[np.floor(v * 5).astype(int), np.floor(u * 7).astype(int)]
    np.testing.assert_array_equal(got, expected)


def test_nearest_at_texel_centres_on_each_level():
    level = random_level(4, 6)
    jj, ii = np.mgrid[0:4, 0:6]
    got = sample_nearest(level, (ii + 0.5) / 6, (jj + 0.5) / 4, "CLIP")
    np.testing.assert_array_equal(got, level)


ROW = texel_rows([10.0, 20.0, 30.0])  # 3x1


@pytest.mark.parametrize("wrap, u, expected", [
    ("REPEAT", -0.25, 30.0), ("REPEAT", 1.25, 10.0), ("REPEAT", 2.5, 20.0),
    ("EXTEND", -0.25, 10.0), ("EXTEND", 1.25, 30.0), ("EXTEND", -1e300, 10.0),
    ("CLIP", -0.25, 0.0), ("CLIP", 1.25, 0.0), ("CLIP", 0.5, 20.0), ("CLIP", 1e300, 0.0),
    ("MIRROR", -0.25, 10.0), ("MIRROR", 1.25, 30.0), ("MIRROR", 1.9, 10.0),
    ("MIRROR", -1.1, 30.0), ("MIRROR", 2.1, 10.0),
])
def test_nearest_wrap_modes(wrap, u, expected):
    assert sample_nearest(ROW, u, 0.5, wrap)[0] == expected


def test_clip_zero_in_alpha_too():
    np.testing.assert_array_equal(sample_nearest(ROW, 0.5, 1.5, "CLIP"), [0, 0, 0, 0])
    np.testing.assert_array_equal(sample_bilinear(ROW, -0.5, 0.5, "CLIP"), [0, 0, 0, 0])


def test_repeat_precision_at_large_u():
    level = random_level(2, 2)
    far = sample_nearest(level, 1e6 + 0.3, 0.7, "REPEAT")
    np.testing.assert_array_equal(far, sample_nearest(level, 0.3, 0.7, "REPEAT"))
    # Reduction happens before scaling, so bilinear sees exactly the same
    # fraction as the reduced coordinate (u - 1e6 is exact in float64).
    level = random_level(3, 3)
    u = np.array([1e6 + 0.3, -1e6 + 0.3, 1e9 + 0.77])
    near = u - np.array([1e6, -1e6, 1e9])
    np.testing.assert_array_equal(sample_bilinear(level, u, 0.7, "REPEAT"),
                                  sample_bilinear(level, near, 0.7, "REPEAT"))


@pytest.mark.parametrize("sampler", [sample_nearest, sample_bilinear])
def test_mirror_is_symmetric(sampler):
    level = random_level(3, 5)
    u = np.random.default_rng(2).uniform(0.01, 0.99, 100)
    v = np.full_like(u, 0.4)
    base = sampler(level, u, v, "MIRROR")
    np.testing.assert_allclose(sampler(level, -u, v, "MIRROR"), base, atol=1e-12)
    np.testing.assert_allclose(sampler(level, 2 - u, v, "MIRROR"), base, atol=1e-12)
    np.testing.assert_allclose(sampler(level, 2 + u, v, "MIRROR"), base, atol=1e-9)


def test_bilinear_wrap_across_edge():
    # u = 0 lies halfway between texel 0 and its wrapped neighbour.
    assert sample_bilinear(ROW, 0.0, 0.5, "REPEAT")[0] == pytest.approx(20.0)
    assert sample_bilinear(ROW, 0.0, 0.5, "EXTEND")[0] == pytest.approx(10.0)
    assert sample_bilinear(ROW, 0.0, 0.5, "CLIP")[0] == pytest.approx(5.0)
    assert sample_bilinear(ROW, 0.0, 0.5, "MIRROR")[0] == pytest.approx(10.0)


def test_non_finite_coordinates_give_zero():
    got = sample_bilinear(ROW, [np.nan, np.inf, 0.5], 0.5, "REPEAT")
    np.testing.assert_array_equal(got[:2], 0.0)
    assert got[2, 0] == 20.0


def test_unknown_wrap_and_filter_rejected():
    texture = Texture(random_level(2, 2))
    with pytest.raises(ValueError, match="wrap"):
        sample_nearest(texture.levels[0], 0.5, 0.5, "CLAMP")
    with pytest.raises(ValueError, match="filter"):
        sample(texture, 0.5, 0.5, "CUBIC")
    with pytest.raises(ValueError, match="lod"):
        sample(texture, 0.5, 0.5, "TRILINEAR")
    assert "REPEAT" in WRAP_MODES and "TRILINEAR" in FILTERS


# --- level of detail and trilinear ---------------------------------------------

def test_mip_level_uniform_footprint():
    width, height = 300, 170
    lod = mip_level(4 / width, 0.0, 0.0, 4 / height, width, height)
    assert abs(lod - 2.0) < 1e-12


def test_mip_level_takes_the_longer_axis():
    width, height = 64, 32
    # x footprint is 3-4-5 = 5 texels, y footprint 2 texels.
    lod = mip_level(3 / width, 4 / height, 2 / width, 0.0, width, height)
    assert lod == pytest.approx(math.log2(5), abs=1e-12)
    swapped = mip_level(2 / width, 0.0, 3 / width, 4 / height, width, height)
    assert swapped == pytest.approx(math.log2(5), abs=1e-12)


def test_mip_level_degenerate():
    lods = mip_level(np.array([0.0, np.nan, np.inf]), 0.0, 0.0, 0.0, 16, 16)
    assert lods[0] == -np.inf and lods[1] == np.inf and lods[2] == np.inf
    assert lods.dtype == np.float64


@pytest.fixture(scope="module")
def pyramid_texture():
    return Texture(random_level(16, 32, seed=7), name="pyramid")


def random_uv(n=200):
    return np.random.default_rng(5).uniform(-1.5, 2.5, (2, n))


@pytest.mark.parametrize("wrap", WRAP_MODES)
def test_trilinear_integer_lod_is_bilinear(pyramid_texture, wrap):
    u, v = random_uv()
    for level_index, level in enumerate(pyramid_texture.levels):
        got = sample_trilinear(pyramid_texture, u, v, float(level_index), wrap)
        np.testing.assert_allclose(got, sample_bilinear(level, u, v, wrap), atol=1e-12)


def test_trilinear_fractional_and_clamped_lod(pyramid_texture):
    u, v = random_uv()
    levels = pyramid_texture.levels
    first, second, last = (sample_bilinear(levels[i], u, v) for i in (1, 2, -1))
    np.testing.assert_allclose(sample_trilinear(pyramid_texture, u, v, 1.25),
                               0.75 * first + 0.25 * second, atol=1e-12)
    level0 = sample_bilinear(levels[0], u, v)
    for low in (-3.0, -np.inf):
        np.testing.assert_allclose(sample_trilinear(pyramid_texture, u, v, low), level0)
    for high in (pyramid_texture.level_count + 2.5, np.inf, np.nan):
        np.testing.assert_allclose(sample_trilinear(pyramid_texture, u, v, high), last)


def test_trilinear_per_element_lod(pyramid_texture):
    u, v = random_uv(6)
    lod = np.array([0.0, 0.5, 1.25, 3.0, 4.9, 9.0])
    got = sample(pyramid_texture, u, v, "TRILINEAR", "REPEAT", lod=lod)
    for k in range(6):
        one = sample_trilinear(pyramid_texture, u[k], v[k], lod[k])
        np.testing.assert_allclose(got[k], one, atol=1e-12)


def test_sample_dispatch(pyramid_texture):
    u, v = random_uv(10)
    level0 = pyramid_texture.levels[0]
    np.testing.assert_array_equal(sample(pyramid_texture, u, v, "NEAREST", "MIRROR"),
                                  sample_nearest(level0, u, v, "MIRROR"))
    np.testing.assert_array_equal(sample(pyramid_texture, u, v, "BILINEAR", "CLIP"),
                                  sample_bilinear(level0, u, v, "CLIP"))


# --- packing -------------------------------------------------------------------

def test_pack_layout_and_round_trip():
    textures = [Texture(random_level(h, w, seed=w), name=f"t{w}") for w, h in
                [(8, 4), (1, 1), (17, 3), (5, 9)]]
    texels, level_table, texture_table = pack_textures(textures)
    assert texels.dtype == np.float32 and texels.shape[1] == 4
    assert level_table.dtype == np.int32 and texture_table.dtype == np.int32
    assert texture_table.shape == (4, 2)
    assert level_table.shape == (sum(t.level_count for t in textures), 4)
    expected_offset = 0
    for k, texture in enumerate(textures):
        first, count = texture_table[k]
        assert count == texture.level_count
        for l, level in enumerate(texture.levels):
            offset, width, height, pad = level_table[first + l]
            assert (offset, width, height, pad) == (expected_offset, level.shape[1],
                                                    level.shape[0], 0)
            expected_offset += width * height
            j, i = np.mgrid[0:height, 0:width]
            np.testing.assert_array_equal(texels[offset + j * width + i], level)
    assert texels.shape[0] == expected_offset


def test_a_set_of_textures_is_packed_once_and_stays_live():
    """Several textures are copied into one buffer on the first frame and their
    levels become views of it: the next frame with the same set copies nothing,
    and a write into a level after that is what the kernel reads."""
    a, b = (Texture(random_level(h, w, seed=w), name=f"t{w}") for w, h in [(16, 8), (5, 3)])
    first, level_table, _ = pack_textures([a, b])
    again, _, _ = pack_textures([a, b])
    assert again is first
    a.levels[0][2, 3] = (0.25, 0.5, 0.75, 1.0)
    b.levels[1][0, 1] = (1.0, 2.0, 3.0, 4.0)
    texels, level_table, _ = pack_textures([a, b])
    assert texels is first
    np.testing.assert_array_equal(texels[level_table[0, 0] + 2 * 16 + 3], (0.25, 0.5, 0.75, 1.0))
    offset, width = level_table[a.level_count + 1, :2]
    np.testing.assert_array_equal(texels[offset + 1], (1.0, 2.0, 3.0, 4.0))
    # another order is another buffer, with the written texels carried over
    swapped, swapped_table, _ = pack_textures([b, a])
    assert swapped is not first
    np.testing.assert_array_equal(swapped[swapped_table[b.level_count, 0] + 2 * 16 + 3], (0.25, 0.5, 0.75, 1.0))
    alone, _, _ = pack_textures([a])
    np.testing.assert_array_equal(alone[2 * 16 + 3], (0.25, 0.5, 0.75, 1.0))


def test_pack_empty_has_one_dummy_texel():
    texels, level_table, texture_table = pack_textures([])
    assert texels.shape == (1, 4) and not texels.any()
    assert level_table.shape == (0, 4) and texture_table.shape == (0, 2)
    assert level_table.dtype == np.int32 and texture_table.dtype == np.int32


def test_texture_attributes():
    texture = Texture.from_array(np.zeros((6, 10, 3), np.uint8), name="t")
    assert (texture.width, texture.height, texture.level_count) == (10, 6, 4)
    assert texture.name == "t"


def test_a_replaced_or_shortened_level_list_is_what_the_kernel_reads():
    """Texture.levels is public: a shorter list, or levels that are not views of
    the packed buffer (copies, transposes), are packed again before rendering."""
    from tessera import Material, Mesh, RenderSettings, Scene, render
    from helpers import pixel_camera
    tex = Texture.from_array(np.full((64, 64, 3), 0.5, np.float32), colorspace="linear")
    tex.levels = tex.levels[:1]
    assert tex.level_count == 1
    texels, level_table, texture_table = pack_textures([tex])
    assert texture_table.tolist() == [[0, 1]] and len(level_table) == 1
    pos = np.array([(0, 0, 0), (8, 0, 0), (8, 8, 0), (0, 8, 0)], np.float32)
    tris = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    mesh = Mesh(pos, tris, uvs=(pos[:, :2] / 8)[tris])
    scene = Scene([mesh], [Material("m", kd=tex, filter="TRILINEAR")], [], pixel_camera(8, 8))
    c = render(scene, RenderSettings(8, 8, lighting="UNLIT")).color
    np.testing.assert_allclose(c[..., :3], 0.5, atol=1e-6)
    # a transposed level 0 (same shape, another layout): read as the user sees it
    ramp = np.linspace(0, 1, 16, dtype=np.float32)
    tex = Texture.from_array(np.repeat(ramp[None, :, None], 16, axis=0).repeat(3, axis=2), colorspace="linear")
    tex.levels[0] = tex.levels[0].transpose(1, 0, 2)
    packed = tex.packed_levels()
    np.testing.assert_array_equal(packed[:256].reshape(16, 16, 4), tex.levels[0])
