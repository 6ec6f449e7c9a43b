r"""Image Texture nodes -> ``tessera.Texture``: reading, colour spaces, frames.

Sources
-------
File images are read with OpenImageIO from ``bpy.path.abspath(filepath,
library=...)``; packed, generated and edited (dirty) images from
``image.pixels``. ``image.pixels`` holds byte images as stored (sRGB-encoded
for sRGB images) and float images already converted to scene linear, so byte
images are decoded according to ``image.colorspace_settings.name`` and float
buffers are taken as linear; files read directly are decoded according to the
same setting ('sRGB' -> sRGB curve, 'Non-Color' / 'Linear ...' / 'Raw' ->
linear; other colour spaces are taken as linear Rec.709 with a warning).

Image sequences and movies
--------------------------
The frame is the one the node's image user asks for at the render's frame,
by Blender's rule (``BKE_image_user_frame_get``, ``image_user_frame`` here):
``f = frame - frame_start + 1``; with Cyclic, ``f`` wraps into
``1..frame_duration``, without it is clamped to ``0..frame_duration``; then
``frame_offset`` is added. A duration of 0 gives frame 0.

* Sequence: the frame's file is the image's file with the last run of digits
  in its name (before the extension) replaced by the frame number, zero-padded
  to the run's length (``BLI_path_sequence_decode/encode``; no digits: the
  number goes before the extension; negative numbers become 0). It is read
  through OpenImageIO and cached per frame path like any file. A missing or
  unreadable frame renders magenta with a warning naming the image and the
  frame's path, never another frame.
* Movie: frame N is subimage N - 1 (clamped to the movie's length, as
  Blender's ``load_movie_single``) read through OpenImageIO, when its build
  has the FFmpeg reader (``ffmpeg`` in its ``format_list``). Without it
  Blender's Python API offers no way to get frame N (``image.pixels`` holds
  whatever frame Blender loaded last), so the movie renders magenta with a
  warning naming the image.

Bad texels
----------
Core takes finite, non-negative texels only. Float images may hold NaN,
infinities or negatives (HDR files, compositing results); those channel
values are replaced by 0 (as Cycles does for non-finite texels), with one
warning per image giving the number of texels affected.

Caching
-------
Textures are cached across exports in ``texture_cache.TEXTURES`` (bounded in
bytes, dropped on file load, on image deletion and after a failed render: see
texture_cache.py). Keys: the image (name and session id), colour space, file
path + mtime + size (per frame for sequences and movies), or packed size and
generated settings; edited images are re-read every time. The warnings of a
read are kept with its texture and repeated whenever the cached texture is
used. A missing or unreadable image becomes a 1x1 magenta texture, with a
warning naming the material and the path.
"""
from __future__ import annotations

import os
import re
from typing import Optional

import numpy as np

import tessera

from .texture_cache import TEXTURES, TextureCache, image_owner

MAGENTA = (1.0, 0.0, 1.0)
_SLAB_TEXELS = 1 << 20     # bad texels are looked for in slabs of about this many: small temporaries
_LINEAR_SPACES = ("Non-Color", "Linear Rec.709", "Linear", "Raw", "Linear sRGB", "Working Space",
                  "Scene Linear", "scene_linear")
_LAST_DIGITS = re.compile(r"([0-9]+)(?=[^0-9]*$)")

_MAGENTA_TEXTURE = None


def magenta_texture():
    global _MAGENTA_TEXTURE
    if _MAGENTA_TEXTURE is None:
        _MAGENTA_TEXTURE = tessera.Texture(np.array([[[*MAGENTA, 1.0]]], np.float32), name="missing image")
    return _MAGENTA_TEXTURE


def colorspace_mode(image, log) -> str:
    name = image.colorspace_settings.name
    if name == "sRGB" or name.lower() == "srgb":
        return "sRGB"
    if name in _LINEAR_SPACES or name.startswith("Linear"):
        if name.startswith("Linear") and name not in ("Linear Rec.709", "Linear"):
            log.warn(f"image '{image.name}': colour space '{name}' taken as linear Rec.709 "
                     "(no gamut conversion)")
        return "linear"
    if name.startswith("sRGB"):
        log.warn(f"image '{image.name}': colour space '{name}' decoded with the sRGB curve, "
                 "its primaries are not converted")
        return "sRGB"
    log.warn(f"image '{image.name}': colour space '{name}' is not supported; taken as linear")
    return "linear"


# ---------------------------------------------------------------- frames

def image_user_frame(frame: int, duration: int, start: int = 1, offset: int = 0, cyclic: bool = False) -> int:
    """The image frame an image user shows at scene frame ``frame`` (Blender's BKE_image_user_frame_get)."""
    if duration == 0:
        return 0
    f = frame - start + 1
    if cyclic:
        f %= duration           # Python's modulo is already in 0..duration-1
        if f == 0:
            f = duration
    f = min(max(f, 0), duration)
    return f + offset


def node_frame(image_user, frame: int) -> int:
    """``image_user_frame`` with an Image Texture node's image user settings."""
    return image_user_frame(frame, image_user.frame_duration, image_user.frame_start,
                            image_user.frame_offset, image_user.use_cyclic)


def sequence_frame_path(path: str, number: int) -> str:
    """The file of frame ``number`` of the sequence that ``path`` belongs to (see the module doc)."""
    directory, base = os.path.split(path)
    stem, ext = os.path.splitext(base)
    digits = _LAST_DIGITS.search(stem)
    width = len(digits.group(1)) if digits else 0
    # C's "%.*d": precision 0 prints nothing for 0
    text = "" if width == 0 and number <= 0 else str(max(0, number)).zfill(width)
    stem = stem[:digits.start()] + text + stem[digits.end():] if digits else stem + text
    return os.path.join(directory, stem + ext)


def movie_reader_available() -> bool:
    import OpenImageIO as oiio  # noqa: PLC0415

    return "ffmpeg" in oiio.get_string_attribute("format_list").split(",")


# ---------------------------------------------------------------- reading

def replace_bad_texels(pixels: np.ndarray, name: str) -> Optional[str]:
    """Replace NaN, infinite and negative values of a float image, (h, w) or (h, w, c),
    by 0 in place; the warning to give (None if every texel was fine)."""
    if pixels.dtype.kind != "f":
        return None
    height, width = pixels.shape[:2]
    per_texel = (lambda a: a.any(axis=-1)) if pixels.ndim == 3 else (lambda a: a)
    non_finite = negative = texels = 0
    rows = max(1, _SLAB_TEXELS // max(1, width))
    for start in range(0, height, rows):
        block = pixels[start:start + rows]
        not_finite = ~np.isfinite(block)
        with np.errstate(invalid="ignore"):
            below = block < 0
        bad = not_finite | below
        if not bad.any():
            continue
        non_finite += int(np.count_nonzero(per_texel(not_finite)))
        negative += int(np.count_nonzero(per_texel(below)))
        texels += int(np.count_nonzero(per_texel(bad)))
        block[bad] = 0
    if not texels:
        return None
    kinds = ", ".join(f"{n} {kind}" for n, kind in ((non_finite, "NaN or infinite"), (negative, "negative")) if n)
    return (f"image '{name}': {texels} of {height * width} texels hold NaN, infinite or negative values "
            f"({kinds}), rendered as 0 in those channels")


def texture_bytes(texture) -> int:
    return int(sum(level.nbytes for level in texture.levels))


def _read_file(path: str, colorspace: str, name: str, frame_index: Optional[int] = None):
    """(Texture, warnings) from a file; ``frame_index``: a movie's frame (subimage), clamped to its length."""
    import OpenImageIO as oiio  # noqa: PLC0415

    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise OSError(oiio.geterror() or "cannot open")
    try:
        subimage = 0 if frame_index is None else _seek_frame(inp, frame_index)
        fmt = str(inp.spec().format)
        pixels = inp.read_image(subimage, 0, 0, inp.spec().nchannels,
                                format=fmt if fmt in ("uint8", "uint16") else "float")
        if pixels is None:
            raise OSError(inp.geterror() or "cannot read")
    finally:
        inp.close()
    pixels = np.asarray(pixels)
    warning = replace_bad_texels(pixels, name)
    texture = tessera.Texture.from_array(pixels, colorspace=colorspace, origin="top", name=name)
    return texture, [warning] if warning else []


def _seek_frame(inp, index: int) -> int:
    """Seek a movie's frame ``index`` (0-based subimage), clamped to its frames as Blender does."""
    index = max(index, 0)
    if inp.seek_subimage(index, 0):
        return index
    count = int(inp.spec().get_int_attribute("oiio:subimages", 0))
    if count < 1:
        count = 1
        while count < index and inp.seek_subimage(count, 0):
            count += 1
    if not inp.seek_subimage(count - 1, 0):
        raise OSError(inp.geterror() or "no frame can be read")
    return count - 1


def _read_pixels(image, colorspace: str):
    """(Texture, warnings) from Blender's pixel buffer; (None, []) if it has none."""
    w, h = image.size[:]
    if w * h == 0:
        return None, []
    buf = np.empty(w * h * 4, np.float32)
    image.pixels.foreach_get(buf)
    buf = buf.reshape(h, w, 4)
    warning = replace_bad_texels(buf, image.name)
    # Float buffers are already scene linear; byte buffers are as stored.
    cs = "linear" if image.is_float else colorspace
    texture = tessera.Texture.from_array(buf, colorspace=cs, origin="bottom", name=image.name)
    return texture, [warning] if warning else []


def image_path(image) -> str:
    import bpy  # noqa: PLC0415

    path = bpy.path.abspath(image.filepath, library=image.library)
    if image.source == "TILED" and "<UDIM>" in path:
        tile = image.tiles[0].number if len(image.tiles) else 1001
        path = path.replace("<UDIM>", str(tile))
    return os.path.normpath(path) if path else path


# ---------------------------------------------------------------- cache use

class _Lookup:
    """One image's trip through the cache: repeats a hit's warnings, stores a read's."""

    def __init__(self, cache: TextureCache, image, log):
        self.cache, self.image, self.log = cache, image, log
        self.owner = image_owner(image)

    def hit(self, key):
        found = self.cache.get(key)
        if found is None:
            return None
        texture, warnings = found
        for w in warnings:
            self.log.warn(w)
        return texture

    def store(self, key, texture, warnings):
        for w in warnings:
            self.log.warn(w)
        nbytes = texture_bytes(texture)
        if not self.cache.put(key, (texture, tuple(warnings)), nbytes, self.owner) and key is not None:
            self.log.note(f"image '{self.image.name}' ({nbytes / 2**20:.0f} MiB as a texture) is larger than "
                          f"the texture cache ({self.cache.budget / 2**20:.0f} MiB): read again every render")
        return texture


def texture_for_image(image, material_name: str, log, cache: TextureCache = TEXTURES,
                      image_user=None, frame: int = 1):
    """(Texture, cached?) for a Blender image at scene frame ``frame`` (sequences and movies
    through ``image_user``); magenta with a warning when it cannot be read."""
    if image is None:
        log.warn(f"material '{material_name}': Image Texture node has no image (rendered magenta)")
        return magenta_texture(), False
    cs = colorspace_mode(image, log)
    lookup = _Lookup(cache, image, log)
    if image.source in ("SEQUENCE", "MOVIE"):
        number = node_frame(image_user, frame) if image_user is not None else image_user_frame(frame, 100)
        return _frame_texture(image, number, cs, lookup, material_name)
    if image.source == "TILED":
        log.warn(f"image '{image.name}': UDIM tiles are not supported, only the first tile is used")
    from_file = image.source in ("FILE", "TILED") and image.packed_file is None and not image.is_dirty
    if from_file:
        path = image_path(image)
        try:
            st = os.stat(path)
        except (OSError, ValueError):
            if image.has_data:  # loaded earlier, file gone since: Blender renders the buffer
                log.note(f"image '{image.name}': file '{path}' is missing, using the loaded pixels")
                from_file = False
            else:
                log.warn(f"material '{material_name}': image '{image.name}' not found at '{path}' "
                         "(rendered magenta)")
                return magenta_texture(), False
        if from_file:
            key = ("file", lookup.owner, path, st.st_mtime_ns, st.st_size, cs)
            tex = lookup.hit(key)
            if tex is not None:
                return tex, True
            try:
                return lookup.store(key, *_read_file(path, cs, image.name)), False
            except (OSError, ValueError, RuntimeError) as e:
                reason = str(e)
            # OpenImageIO cannot read it (a format only Blender reads?): try Blender's buffer.
            return _pixels_or_magenta(image, cs, key, lookup, material_name,
                                      f"at '{path}' cannot be read ({reason})")
    # Packed, generated or edited images: Blender's own buffer.
    if image.is_dirty:
        key = None  # edited in Blender: the buffer changes without anything we can key on
    else:
        packed = image.packed_file.size if image.packed_file is not None else 0
        gen = (image.generated_type, tuple(image.generated_color), image.generated_width,
               image.generated_height, image.use_generated_float) if image.source == "GENERATED" else ()
        key = ("pixels", lookup.owner, image.source, packed, gen, cs)
    tex = lookup.hit(key)
    if tex is not None:
        return tex, True
    return _pixels_or_magenta(image, cs, key, lookup, material_name, f"has no pixels ({image.source.lower()})")


def _pixels_or_magenta(image, cs, key, lookup, material_name, problem):
    """The texture from Blender's own pixel buffer, cached under ``key``; magenta
    and a warning ("image ... <problem>") if there is none. (texture, from cache?)"""
    try:
        tex, warnings = _read_pixels(image, cs)
    except (ValueError, RuntimeError):
        tex = None
    if tex is None:
        lookup.log.warn(f"material '{material_name}': image '{image.name}' {problem} (rendered magenta)")
        return magenta_texture(), False
    return lookup.store(key, tex, warnings), False


def _frame_texture(image, number: int, cs, lookup, material_name):
    """Frame ``number`` of a sequence or movie, read from its file; magenta with a warning otherwise."""
    log = lookup.log
    movie = image.source == "MOVIE"
    base = image_path(image)
    path = base if movie else sequence_frame_path(base, number)
    what = f"frame {number} of the {'movie' if movie else 'sequence'}"
    where = f"material '{material_name}': image '{image.name}'"
    if movie and not movie_reader_available():
        log.warn(f"{where} is a movie and this OpenImageIO has no FFmpeg reader: {what} cannot be read "
                 "(rendered magenta; an image sequence of the movie renders)")
        return magenta_texture(), False
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        log.warn(f"{where}: {what} is missing: '{path}' (rendered magenta)")
        return magenta_texture(), False
    key = ("movie" if movie else "file", lookup.owner, path, st.st_mtime_ns, st.st_size, cs,
           number if movie else None)
    tex = lookup.hit(key)
    if tex is not None:
        return tex, True
    try:
        return lookup.store(key, *_read_file(path, cs, image.name, number - 1 if movie else None)), False
    except (OSError, ValueError, RuntimeError) as e:
        log.warn(f"{where}: {what} at '{path}' cannot be read ({e}) (rendered magenta)")
        return magenta_texture(), False
