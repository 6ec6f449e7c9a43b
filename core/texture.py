"""Textures for Tessera: loading, mip pyramids, packing, and reference samplers.

Storage convention: linear RGBA float32, shape (h, w, 4), row 0 is the BOTTOM
of the image (v = 0 at the bottom, as in OpenGL and Blender UVs). Texel
(i, j) has its centre at u = (i + 0.5) / w, v = (j + 0.5) / h.

The samplers here are the reference the C kernel is tested against, so they
favour plain float64 arithmetic that a C loop can reproduce step by step.
"""

import os

import numpy as np

from .limits import FILTER_CODES, MAX_ANISOTROPY, WRAP_CODES

# the modes the kernels know, in code order (kernels/records.h)
WRAP_MODES = tuple(WRAP_CODES)
FILTERS = tuple(FILTER_CODES)
COLORSPACES = ("sRGB", "linear")

# Work on slabs of about this many texels so that a 16384x16384 image never
# needs full-size temporaries on top of its float32 level 0 (4 GiB).
_SLAB_TEXELS = 1 << 20

_INTEGER_MAX = {np.dtype(np.uint8): 255, np.dtype(np.uint16): 65535}
_FLOAT_DTYPES = (np.dtype(np.float16), np.dtype(np.float32), np.dtype(np.float64))


def srgb_to_linear(a):
    """IEC 61966-2-1 sRGB decoding (float64)."""
    c = np.asarray(a, dtype=np.float64)
    # The maximum keeps the power branch away from negative bases; np.where
    # evaluates both branches.
    curve = ((np.maximum(c, 0.04045) + 0.055) / 1.055) ** 2.4
    return np.where(c <= 0.04045, c / 12.92, curve)


def linear_to_srgb(a):
    """IEC 61966-2-1 sRGB encoding (float64), input clamped to [0, 1]."""
    c = np.clip(np.asarray(a, dtype=np.float64), 0.0, 1.0)
    curve = 1.055 * np.maximum(c, 0.0031308) ** (1.0 / 2.4) - 0.055
    return np.where(c <= 0.0031308, 12.92 * c, curve)


def _resolve_colorspace(colorspace, is_integer, name):
    if colorspace is None:
        return "sRGB" if is_integer else "linear"
    for known in COLORSPACES:
        if str(colorspace).lower() == known.lower():
            return known
    raise ValueError(f"{name}: unknown colorspace {colorspace!r}; expected one of {COLORSPACES}")


def _reject_bad_texels(block, first_row, name):
    bad = ~np.isfinite(block) | (block < 0)
    if not bad.any():
        return
    row, column = np.unravel_index(np.argmax(bad.any(axis=2)), bad.shape[:2])
    values = tuple(float(x) for x in block[row, column])
    raise ValueError(
        f"{name}: texel at (row {first_row + row}, column {column}) of the input image is "
        f"{values}; texels must be finite and non-negative")


class Texture:
    """A linear RGBA float32 texture with its complete mip pyramid.

    The constructor takes level 0 already in storage convention (linear,
    bottom row first); user images should go through from_array/from_file,
    which validate and convert.
    """

    def __init__(self, level0, name="texture"):
        level0 = np.asarray(level0)    # cast to float32 by the copy into the packed buffer below
        if level0.ndim != 3 or level0.shape[2] != 4 or 0 in level0.shape:
            raise ValueError(f"{name}: level 0 must have shape (h, w, 4) with h, w >= 1, "
                             f"got {level0.shape}")
        height, width = level0.shape[:2]
        packed = _packed_buffer(height, width)
        packed[:height * width].reshape(height, width, 4)[...] = level0
        self._finish(packed, height, width, name)

    def _finish(self, packed, height, width, name):
        """The pyramid, built straight into the one buffer the kernel reads,
        whose first height x width texels already hold level 0."""
        self.name = name
        self.height, self.width = height, width
        self._packed = packed
        self.levels = build_mip_pyramid(packed[:height * width].reshape(height, width, 4), packed,
                                        level0_in_place=True)

    @property
    def level_count(self) -> int:
        return len(self.levels)

    def __repr__(self):
        return f"Texture({self.name!r}, {self.width}x{self.height}, {self.level_count} levels)"

    def packed_levels(self) -> np.ndarray:
        """(texels, 4) float32: every level, row-major, one after the other.

        The levels are views of it, so writing into a level shows at once; if
        the list of levels was replaced, the buffer is packed again from it."""
        packed, at = self._packed, 0
        owner = packed if packed.base is None else packed.base   # a shared pack's part is a view
        for level in self.levels:
            n = level.shape[0] * level.shape[1]
            in_place = (level.base is owner and level.flags.c_contiguous and level.ndim == 3
                        and level.shape[2] == 4 and at + n <= len(packed)
                        and level.ctypes.data == packed[at:].ctypes.data)
            if not in_place:
                return self._repack()
            at += n
        return packed

    def _repack(self) -> np.ndarray:
        sizes = [level.shape[:2] for level in self.levels]
        packed = np.empty((sum(h * w for h, w in sizes), 4), np.float32)
        views = _level_views(packed, sizes)
        for view, level in zip(views, self.levels):
            view[...] = level
        self._packed, self.levels = packed, views
        return packed

    @classmethod
    def from_array(cls, pixels, colorspace=None, origin="top", name="texture"):
        """Validate and convert a user image (top row first unless origin='bottom')."""
        pixels = np.asarray(pixels)
        dtype = pixels.dtype
        if dtype not in _INTEGER_MAX and dtype not in _FLOAT_DTYPES:
            raise ValueError(f"{name}: unsupported pixel dtype {dtype}; "
                             "expected uint8, uint16, float16, float32 or float64")
        if pixels.ndim == 2:
            pixels = pixels[:, :, np.newaxis]
        if pixels.ndim != 3 or pixels.shape[2] not in (1, 2, 3, 4):
            raise ValueError(f"{name}: pixel array must have shape (h, w) or (h, w, c) with "
                             f"c in 1..4, got {pixels.shape}")
        height, width, channels = pixels.shape
        if height == 0 or width == 0:
            raise ValueError(f"{name}: image is empty ({width}x{height})")
        if origin not in ("top", "bottom"):
            raise ValueError(f"{name}: origin must be 'top' or 'bottom', got {origin!r}")
        is_integer = dtype in _INTEGER_MAX
        decode = _resolve_colorspace(colorspace, is_integer, name) == "sRGB"

        if is_integer:
            # Lookup tables are exact (the same float64 computation rounded
            # once) and far cheaper than a power per texel on large images.
            codes = np.arange(_INTEGER_MAX[dtype] + 1) / _INTEGER_MAX[dtype]
            alpha_table = codes.astype(np.float32)
            colour_table = srgb_to_linear(codes).astype(np.float32) if decode else alpha_table

        # converted straight into level 0 of the texture's buffer: a 16384 x
        # 16384 image is not copied a second time
        packed = _packed_buffer(height, width)
        level0 = packed[:height * width].reshape(height, width, 4)
        has_alpha = channels in (2, 4)
        colour_channels = slice(0, 1 if channels <= 2 else 3)
        rows_per_slab = max(1, _SLAB_TEXELS // width)
        for start in range(0, height, rows_per_slab):
            block = pixels[start:start + rows_per_slab]
            stop = start + len(block)
            flipped = origin == "top"
            dest = level0[height - stop:height - start][::-1] if flipped else level0[start:stop]
            if is_integer:
                colour = colour_table[block[..., colour_channels]]
                alpha = alpha_table[block[..., -1]] if has_alpha else 1.0
            else:
                with np.errstate(over="ignore"):  # overflow becomes inf, rejected next
                    block = block.astype(np.float32)
                _reject_bad_texels(block, start, name)
                colour = block[..., colour_channels]
                colour = srgb_to_linear(colour) if decode else colour
                alpha = block[..., -1] if has_alpha else 1.0
            dest[..., 0:3] = colour
            dest[..., 3] = alpha
        texture = cls.__new__(cls)
        texture._finish(packed, height, width, name)
        return texture

    @classmethod
    def from_file(cls, path, colorspace=None, name=None):
        """Read an image through OpenImageIO.

        Without an explicit colorspace, the file's oiio:ColorSpace attribute
        decides; failing that, integer formats are taken as sRGB and float
        formats as linear.
        """
        import OpenImageIO as oiio  # optional dependency, only needed for files

        path = os.fspath(path)
        name = path if name is None else name
        image = oiio.ImageInput.open(path)
        if image is None:
            raise ValueError(f"{name}: cannot open image file {path!r}: {oiio.geterror()}")
        try:
            spec = image.spec()
            file_format = str(spec.format)
            read_format = file_format if file_format in ("uint8", "uint16") else "float"
            pixels = image.read_image(format=read_format)
            if pixels is None:
                raise ValueError(f"{name}: cannot read image file {path!r}: {image.geterror()}")
            if colorspace is None:
                colorspace = _colorspace_from_spec(spec, file_format)
        finally:
            image.close()
        return cls.from_array(pixels, colorspace=colorspace, origin="top", name=name)


def _colorspace_from_spec(spec, file_format):
    declared = str(spec.getattribute("oiio:ColorSpace") or "").lower()
    # Linear markers win: names such as "lin_srgb" mean linear sRGB primaries.
    if "linear" in declared or "lin_" in declared:
        return "linear"
    if "srgb" in declared:
        return "sRGB"
    integer_formats = ("uint8", "int8", "uint16", "int16", "uint32", "int32")
    return "sRGB" if file_format in integer_formats else "linear"


def _box_taps(source_size, target_size):
    """Source indices and weights, each (taps, target_size), of the exact box filter.

    Interval ends are kept as integers in units of 1/target_size texel so the
    weights are exact rationals and every source texel's weights sum to
    target_size/source_size, which is what makes the filter mean-preserving.
    """
    out = np.arange(target_size, dtype=np.int64)
    start = out * source_size
    stop = start + source_size
    first = start // target_size
    indices, weights = [], []
    for offset in range(-(-source_size // target_size) + 1):
        texel = first + offset
        overlap = (np.minimum(stop, (texel + 1) * target_size)
                   - np.maximum(start, texel * target_size))
        weight = np.clip(overlap, 0, None) / source_size
        if weight.any():
            indices.append(np.minimum(texel, source_size - 1))
            weights.append(weight)
    return np.array(indices), np.array(weights)


def _downsample(level, out=None):
    height, width = level.shape[:2]
    new_height, new_width = max(1, height // 2), max(1, width // 2)
    result = np.empty((new_height, new_width) + level.shape[2:], dtype=np.float32) if out is None else out
    rows_per_slab = max(1, _SLAB_TEXELS // (2 * width))
    if height % 2 == 0 and width % 2 == 0:
        # Even sizes: each texel is the mean of a 2 x 2 block (the taps below
        # reduce to that), summed in float64 over row slabs without gathers;
        # 3x faster on a 16384 x 16384 level.
        for out_start in range(0, new_height, rows_per_slab):
            out_stop = min(new_height, out_start + rows_per_slab)
            slab = level[2 * out_start:2 * out_stop]
            rows = np.add(slab[0::2], slab[1::2], dtype=np.float64)
            np.multiply(rows[:, 0::2] + rows[:, 1::2], 0.25, out=result[out_start:out_stop], casting="same_kind")
        return result
    x_index, x_weight = _box_taps(width, new_width)
    y_index, y_weight = _box_taps(height, new_height)
    for out_start in range(0, new_height, rows_per_slab):
        out_stop = min(new_height, out_start + rows_per_slab)
        src_start = int(y_index[:, out_start:out_stop].min())
        src_stop = int(y_index[:, out_start:out_stop].max()) + 1
        slab = level[src_start:src_stop]
        # The filter is separable, so the order is free; filtering y first
        # gathers whole rows and halves the data before the costlier x gather.
        down = sum(w[out_start:out_stop, None, None]
                   * slab[i[out_start:out_stop] - src_start].astype(np.float64)
                   for i, w in zip(y_index, y_weight))
        result[out_start:out_stop] = sum(w[None, :, None] * down[:, i]
                                         for i, w in zip(x_index, x_weight))
    return result


def mip_sizes(height: int, width: int) -> list:
    """(height, width) of every level: floor halving down to 1 x 1."""
    sizes = [(height, width)]
    while sizes[-1] != (1, 1):
        h, w = sizes[-1]
        sizes.append((max(1, h // 2), max(1, w // 2)))
    return sizes


def _level_views(packed: np.ndarray, sizes) -> list:
    """(h, w, 4) views of ``packed`` ((texels, 4)), one per (h, w), one after the other."""
    views, at = [], 0
    for h, w in sizes:
        views.append(packed[at:at + h * w].reshape(h, w, 4))
        at += h * w
    return views


def _packed_buffer(height: int, width: int) -> np.ndarray:
    return np.empty((sum(h * w for h, w in mip_sizes(height, width)), 4), np.float32)


def build_mip_pyramid(level0, packed=None, level0_in_place=False):
    """[level0, level1, ..., 1x1] with floor halving and an exact area-weighted box filter.

    With ``packed`` ((texels, 4) float32, every level one after the other),
    the levels are views of it, filled in place: the kernel reads that buffer
    as it is, so a texture is never copied again."""
    level0 = np.asarray(level0)
    sizes = mip_sizes(*level0.shape[:2])
    if packed is None:
        levels = [np.ascontiguousarray(level0, dtype=np.float32)]
        for _ in sizes[1:]:
            levels.append(_downsample(levels[-1]))
        return levels
    levels = _level_views(packed, sizes)
    if not level0_in_place:
        levels[0][...] = level0
    for previous, level in zip(levels, levels[1:]):
        _downsample(previous, out=level)
    return levels


def pack_textures(textures):
    """Flatten textures for the C kernel.

    Returns (texels, level_table, texture_table):
      texels        float32 (N, 4): every level of every texture, row-major, row 0 bottom.
      level_table   int32 (total_levels, 4): (texel offset, width, height, 0).
      texture_table int32 (K, 2): (first row in level_table, level count).
    With no textures, texels is a single zero texel (shape (1, 4)) so the
    buffer handed to C is never empty; the tables are (0, 4) and (0, 2).
    """
    levels, level_rows, texture_rows, offset = [], [], [], 0
    for texture in textures:
        texture_rows.append((len(level_rows), texture.level_count))
        for level in texture.levels:
            levels.append(level)
            height, width = level.shape[:2]
            level_rows.append((offset, width, height, 0))
            offset += width * height
    if offset > np.iinfo(np.int32).max:
        raise ValueError(f"textures hold {offset} texels, more than int32 offsets can address")
    level_table = np.array(level_rows, dtype=np.int32).reshape(-1, 4)
    if len(textures) == 1:
        # a lone texture's pyramid, packed once and kept with it (a texture's
        # levels do not change after it is made): no copy per frame
        texels = textures[0].packed_levels()
    elif not textures:
        texels = np.zeros((1, 4), np.float32)
    else:
        texels = _shared_pack(textures, offset)
    texture_table = np.array(texture_rows, dtype=np.int32).reshape(-1, 2)
    return texels, level_table, texture_table


def _shared_pack(textures, total: int) -> np.ndarray:
    """One buffer holding every texture's pyramid, one after the other.

    The first frame copies them into it and makes each texture's levels views
    of its part (as ``Texture._repack`` does), so later frames that draw the
    same textures in the same order find them in place and copy nothing (2
    textures of 1024 x 512 took 9 ms a frame to copy). A texture drawn in
    another set is copied out again into that set's buffer."""
    first = textures[0].packed_levels()
    shared = first.base if first.base is not None else first
    at = 0
    for texture in textures:
        packed = texture.packed_levels()
        n = len(packed)
        if not (packed.base is shared and shared.ndim == 2 and at + n <= len(shared)
                and packed.ctypes.data == shared[at:].ctypes.data):
            break
        at += n
    else:
        if at == total and len(shared) == total:
            return shared
    shared = np.empty((total, 4), np.float32)
    at = 0
    for texture in textures:
        packed = texture.packed_levels()
        n = len(packed)
        part = shared[at:at + n]
        part[...] = packed
        sizes = [level.shape[:2] for level in texture.levels]
        texture._packed, texture.levels = part, _level_views(part, sizes)
        at += n
    return shared


def _check_mode(value, allowed, kind):
    if value not in allowed:
        raise ValueError(f"unknown {kind} {value!r}; expected one of {allowed}")


def _coords(u, v):
    """Broadcast u, v to float64; non-finite coordinates sample as zero texels."""
    u, v = np.broadcast_arrays(np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64))
    finite = np.isfinite(u) & np.isfinite(v)
    if finite.all():
        return u, v, None
    return np.where(finite, u, 0.0), np.where(finite, v, 0.0), finite


def _scaled(coord, size, wrap):
    """Coordinate in texels, after the wrap's period is taken out."""
    # Reducing before scaling keeps the fraction precise when |u| is large.
    if wrap == "REPEAT":
        return (coord - np.floor(coord)) * size
    if wrap == "MIRROR":
        return (coord - 2.0 * np.floor(coord / 2.0)) * size
    # EXTEND and CLIP give the same answer anywhere beyond the edge, so
    # clamping keeps huge coordinates from overflowing the integer cast.
    return np.clip(coord * size, -2.0, size + 2.0)


def _wrap_index(index, size, wrap):
    """Wrapped integer index and, for CLIP, the mask of in-range texels."""
    if wrap == "REPEAT":
        return np.mod(index, size), None
    if wrap == "EXTEND":
        return np.clip(index, 0, size - 1), None
    if wrap == "MIRROR":
        k = np.mod(index, 2 * size)
        return np.where(k >= size, 2 * size - 1 - k, k), None
    inside = (index >= 0) & (index < size)
    return np.clip(index, 0, size - 1), inside


def _fetch(level, i, j, wrap):
    height, width = level.shape[:2]
    column, inside_x = _wrap_index(i, width, wrap)
    row, inside_y = _wrap_index(j, height, wrap)
    texel = level[row, column].astype(np.float64)
    if inside_x is not None:
        texel *= (inside_x & inside_y)[..., np.newaxis]
    return texel


def _mask_non_finite(result, finite):
    if finite is not None:
        result *= finite[..., np.newaxis]
    return result


def sample_nearest(level, u, v, wrap="REPEAT"):
    """The texel containing (u, v) of one (h, w, 4) level; float64, shape u.shape + (4,)."""
    _check_mode(wrap, WRAP_MODES, "wrap mode")
    u, v, finite = _coords(u, v)
    height, width = level.shape[:2]
    i = np.floor(_scaled(u, width, wrap)).astype(np.int64)
    j = np.floor(_scaled(v, height, wrap)).astype(np.int64)
    return _mask_non_finite(_fetch(level, i, j, wrap), finite)


def sample_bilinear(level, u, v, wrap="REPEAT"):
    """Bilinear interpolation between texel centres of one level; float64, u.shape + (4,)."""
    _check_mode(wrap, WRAP_MODES, "wrap mode")
    u, v, finite = _coords(u, v)
    height, width = level.shape[:2]
    x = _scaled(u, width, wrap) - 0.5
    y = _scaled(v, height, wrap) - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[..., np.newaxis], (y - y0)[..., np.newaxis]
    i0, j0 = x0.astype(np.int64), y0.astype(np.int64)
    result = ((1 - fx) * (1 - fy) * _fetch(level, i0, j0, wrap)
              + fx * (1 - fy) * _fetch(level, i0 + 1, j0, wrap)
              + (1 - fx) * fy * _fetch(level, i0, j0 + 1, wrap)
              + fx * fy * _fetch(level, i0 + 1, j0 + 1, wrap))
    return _mask_non_finite(result, finite)


def mip_level(dudx, dvdx, dudy, dvdy, width, height):
    """Level of detail D = log2(L) from per-pixel uv derivatives (float64).

    L is the longer of the two screen-axis footprints measured in level-0
    texels. L = 0 gives -inf; NaN or infinite derivatives give +inf.
    """
    ux, vx = np.asarray(dudx, np.float64) * width, np.asarray(dvdx, np.float64) * height
    uy, vy = np.asarray(dudy, np.float64) * width, np.asarray(dvdy, np.float64) * height
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        footprint = np.maximum(np.sqrt(ux * ux + vx * vx), np.sqrt(uy * uy + vy * vy))
        lod = np.log2(footprint)
    return np.where(np.isnan(lod), np.inf, lod)


def sample_trilinear(texture, u, v, lod, wrap="REPEAT"):
    """Blend of bilinear samples from the two levels around lod; float64, u.shape + (4,).

    lod is clamped to [0, level_count - 1]; NaN and +inf mean the last level,
    -inf means level 0.
    """
    _check_mode(wrap, WRAP_MODES, "wrap mode")
    last = texture.level_count - 1
    u, v, lod = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64),
                                    np.asarray(lod, np.float64))
    lod = np.clip(np.nan_to_num(lod, nan=last, posinf=last, neginf=0.0), 0.0, last)
    lower = np.floor(lod).astype(np.int64)
    fraction = (lod - lower)[..., np.newaxis]
    result = np.zeros(u.shape + (4,), dtype=np.float64)
    for level in np.unique(lower):
        at = lower == level
        blended = sample_bilinear(texture.levels[level], u[at], v[at], wrap)
        if level < last:
            f = fraction[at]
            upper = sample_bilinear(texture.levels[level + 1], u[at], v[at], wrap)
            blended = (1 - f) * blended + f * upper
        result[at] = blended
    return result


def sample_anisotropic(texture, u, v, dudx, dvdx, dudy, dvdy, wrap="REPEAT", lod_bias=0.0):
    """N trilinear probes along the footprint's major axis, at the minor axis's level.

    With the axes' lengths in level-0 texels, N = min(ceil(major / minor),
    MAX_ANISOTROPY) probes sit at offsets ((i + 0.5) / N - 0.5) times the major
    axis, each at D = log2(major / N) (= log2(minor) until N is capped), and
    are averaged."""
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    d = [np.broadcast_to(np.asarray(x, np.float64), u.shape) for x in (dudx, dvdx, dudy, dvdy)]
    w, h = texture.width, texture.height
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        lx = np.sqrt((d[0] * w) ** 2 + (d[1] * h) ** 2)
        ly = np.sqrt((d[2] * w) ** 2 + (d[3] * h) ** 2)
        x_major = lx > ly
        major, minor = np.where(x_major, lx, ly), np.where(x_major, ly, lx)
        # a bias shrinks (or grows) the whole footprint: the probes' span with it
        au = np.where(x_major, d[0], d[2]) * 2.0 ** lod_bias
        av = np.where(x_major, d[1], d[3]) * 2.0 ** lod_bias
        ratio = np.where(minor > 0, np.ceil(major / np.where(minor > 0, minor, 1)), MAX_ANISOTROPY)
        n = np.where(major > 0, np.minimum(ratio, MAX_ANISOTROPY), 1).astype(np.int64)
        lod = np.where(major > 0, np.log2(major / n) + lod_bias, -np.inf)
    bad = ~(np.isfinite(major) & np.isfinite(minor))
    lod = np.where(bad, np.inf, lod)
    n = np.where(bad, 1, n)
    result = np.zeros(u.shape + (4,))
    for count in np.unique(n):
        sel = n == count
        acc = np.zeros((int(sel.sum()), 4))
        for i in range(count):
            t = (i + 0.5) / count - 0.5 if count > 1 else 0.0
            acc += sample_trilinear(texture, u[sel] + t * au[sel], v[sel] + t * av[sel], lod[sel], wrap)
        result[sel] = acc / count
    return result


def sample(texture, u, v, filter="BILINEAR", wrap="REPEAT", lod=None):
    """Sample a Texture; NEAREST and BILINEAR read level 0, TRILINEAR needs lod
    (ANISOTROPIC needs the derivatives: use sample_anisotropic)."""
    _check_mode(filter, FILTERS, "filter")
    if filter == "NEAREST":
        return sample_nearest(texture.levels[0], u, v, wrap)
    if filter == "BILINEAR":
        return sample_bilinear(texture.levels[0], u, v, wrap)
    if lod is None:
        raise ValueError(f"{texture.name}: TRILINEAR sampling needs a lod")
    return sample_trilinear(texture, u, v, lod, wrap)
