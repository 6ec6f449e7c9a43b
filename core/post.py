"""The output stage: display encoding and image files through OpenImageIO.

Colour convention per format:

* ``.exr`` holds scene-linear, premultiplied RGBA (what EXR readers expect),
  optionally with the render passes as extra channels: ``Z`` (depth, +inf on
  the background), ``normal.X/Y/Z``, ``uv.U/V`` and ``<pass>.0..k`` for any
  other pass (coverage), and Cryptomatte's ``CryptoObject00.R`` ... (float32 ids
  and coverage, two ranks per layer) with its ``cryptomatte/<key>/...`` header
  (core/cryptomatte.py). Only colour, normal and uv are ever stored as half.
* ``.png`` and ``.tif``/``.tiff`` hold sRGB-encoded RGBA with *straight*
  (un-premultiplied) alpha, the only kind PNG defines; TIFF follows so the two
  display formats read back alike, and is tagged as unassociated alpha.
* ``.jpg`` has no alpha: it holds the image composited over black, sRGB-encoded.

Writes are atomic: the file appears complete under its name or not at all. A write
that runs out of room is a DiskFull error naming the file, whatever the writer said.
"""
from __future__ import annotations

import errno
import os
import secrets
from typing import Optional

import numpy as np
import OpenImageIO as oiio

from .cryptomatte import metadata
from .passes import PASSES, SPECS
from .texture import linear_to_srgb

VIEWS = ("Standard",)
# extension -> (OIIO pixel type by bit depth, default bits)
FORMATS = {
    ".png": ({8: oiio.UINT8, 16: oiio.UINT16}, 8),
    ".tif": ({8: oiio.UINT8, 16: oiio.UINT16}, 16),
    ".tiff": ({8: oiio.UINT8, 16: oiio.UINT16}, 16),
    ".jpg": ({8: oiio.UINT8}, 8),
    ".jpeg": ({8: oiio.UINT8}, 8),
    ".exr": ({16: oiio.HALF, 32: oiio.FLOAT}, 32),
}
_COLOR_NAMES = {1: ("Y",), 3: ("R", "G", "B"), 4: ("R", "G", "B", "A")}
_HALF_MAX = 65504.0
# Passes whose row names no EXR channels get "<pass>.0", "<pass>.1", ...
_PASS_CHANNELS = {spec.name: spec.exr for spec in SPECS.values() if spec.exr}
# Passes whose +inf marks the background (only NaN and -inf are broken there)
_INF_BACKGROUND = tuple(spec.name for spec in SPECS.values() if spec.clear == float("inf"))
# Ids are written as 32-bit floats, which hold every integer below 2^24 exactly
_ID_PASSES = tuple(spec.name for spec in SPECS.values() if spec.public and spec.post == "ids")
_EXACT_IDS = 1 << 24
_HALF_OK = ("color", "normal", "uv")


def to_display(color, view: str = "Standard") -> np.ndarray:
    """Linear premultiplied colour (..., 1|3|4) -> sRGB-encoded float32 in [0, 1].

    With 4 channels the result has straight alpha: colour is divided by alpha
    where alpha > 0 and is 0 where alpha is 0 (nothing shows there). The
    "Standard" view is a plain clamp, as in Blender; NaN becomes 0.
    """
    if view not in VIEWS:
        raise ValueError(f"to_display: unknown view {view!r}; known views: {VIEWS}")
    c = np.nan_to_num(np.asarray(color, dtype=np.float64), nan=0.0)
    if c.ndim == 0 or c.shape[-1] not in _COLOR_NAMES:
        raise ValueError(f"to_display: expected 1, 3 or 4 channels in the last axis, got shape {c.shape}")
    if c.shape[-1] != 4:
        return linear_to_srgb(c).astype(np.float32)
    alpha = np.clip(c[..., 3:], 0.0, 1.0)
    # clipping premultiplied colour to [0, alpha] is clamping straight colour to [0, 1]
    rgb = np.clip(c[..., :3], 0.0, alpha)
    straight = np.where(alpha > 0, rgb / np.where(alpha > 0, alpha, 1.0), 0.0)
    return np.concatenate([linear_to_srgb(straight), alpha], axis=-1).astype(np.float32)


def check_target(path, *, passes: bool = False, bits: Optional[int] = None) -> tuple[str, int]:
    """Validate an output path before any work is done; returns (extension, bits)."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in FORMATS:
        raise ValueError(f"cannot write {path!r}: unsupported extension {ext or '(none)'!r}; "
                         f"supported: {', '.join(FORMATS)}")
    types, default_bits = FORMATS[ext]
    bits = default_bits if bits is None else bits
    if bits not in types:
        raise ValueError(f"cannot write {path!r}: {ext} supports bits {sorted(types)}, not {bits!r}")
    if passes and ext != ".exr":
        raise ValueError(f"cannot write {path!r}: render passes need an .exr file ({ext} has no extra channels)")
    parent = os.path.dirname(os.path.abspath(path))
    # Not created on demand: a typo in -o should not grow a directory tree.
    if not os.path.isdir(parent):
        raise FileNotFoundError(f"cannot write {path!r}: directory {parent!r} does not exist")
    if os.path.isdir(path):
        raise IsADirectoryError(f"cannot write {path!r}: it is a directory")
    return ext, bits


def write_image(path, frame_or_array, *, passes: bool = False, bits: Optional[int] = None,
                extra: tuple = (), attributes: Optional[dict] = None) -> None:
    """Write a Frame or a linear premultiplied array (H, W[, 1|3|4]) to ``path``.

    The extension picks the format (see the module docstring); ``bits`` picks
    8/16 for PNG and TIFF, 16 (half) / 32 (float) for EXR. ``passes=True``
    adds the frame's passes (depth, normal, uv, ...), where present, to an EXR.
    ``extra``: more EXR channels, (name, channel names, (H, W[, k]) array) each,
    written as float32; ``attributes``: header entries, name -> a string, a number,
    or a 3x3 / 4x4 matrix.
    """
    path = os.fspath(path)
    ext, bits = check_target(path, passes=passes or bool(extra), bits=bits)
    color, gathered = _gather(path, frame_or_array, passes)
    header = {}
    for layer in _cryptomatte_layers(frame_or_array) if passes else ():
        gathered += [("cryptomatte", tuple(f"{layer.type_name}{i:02d}.{c}" for c in "RGBA"), layer.rgba(i))
                     for i in range(layer.layer_count)]
        header.update(metadata(layer.type_name, layer.names))
    for name, channels, values in extra:
        values = np.asarray(values, np.float32)
        values = values[:, :, None] if values.ndim == 2 else values
        if values.shape != color.shape[:2] + (len(channels),):
            raise ValueError(f"cannot write {path!r}: {name} has shape {values.shape} "
                             f"for a {color.shape[1]}x{color.shape[0]} image")
        _reject_nonfinite(path, name, values)
        gathered.append((name, tuple(channels), values))
    pixels, spec = _encode(ext, bits, color, gathered)
    for key, value in header.items():
        spec.attribute(key, value)
    for name, value in (attributes or {}).items():
        _set_attribute(spec, name, value)
    tmp = _reserve_temp(path, ext)
    try:
        _write_with_oiio(tmp, pixels, spec, path)
        os.replace(tmp, path)
    except BaseException:
        _remove_quietly(tmp)
        raise


class DiskFull(OSError):
    """A file did not fit: its folder's file system has no room left."""


# Below this many free bytes a failed write is taken for a full disk: the partial file has
# used what room there was (OpenImageIO's and Blender's writers do not report ENOSPC).
NO_ROOM_BYTES = 1 << 20


def no_room(path, error: Optional[BaseException] = None) -> Optional[DiskFull]:
    """The DiskFull error for a failed write of ``path`` when ``error`` is ENOSPC (or EDQUOT)
    or the file system is (nearly) full; None when the failure was something else."""
    if isinstance(error, DiskFull):
        return error
    folder = os.path.dirname(os.path.abspath(os.fspath(path)))
    code = getattr(error, "errno", None)
    if code in (errno.ENOSPC, errno.EDQUOT):
        return DiskFull(f"cannot write {os.fspath(path)!r}: the disk is full ({os.strerror(code)} in {folder!r})")
    if code is not None:
        return None
    try:
        st = os.statvfs(folder)
    except OSError:
        return None
    free = st.f_bavail * st.f_frsize
    if free >= NO_ROOM_BYTES:
        return None
    return DiskFull(f"cannot write {os.fspath(path)!r}: the disk is full (no space left on the file system "
                    f"of {folder!r}: {free // 1024} KiB free)")


def check_complete(tmp: str, path) -> None:
    """Every pixel of every part of the image file ``tmp`` (to become ``path``) decodes: a
    writer that did not notice a short write is caught here. DiskFull or ValueError."""
    inp = oiio.ImageInput.open(tmp)
    problem = None if inp is not None else (oiio.geterror() or "it does not open")
    part = 0
    while problem is None and inp.seek_subimage(part, 0):
        if inp.read_image(format=oiio.FLOAT) is None or inp.has_error:
            problem = inp.geterror() or "its pixels do not decode"
        part += 1
    if inp is not None:
        inp.close()
    if problem is not None:
        raise no_room(path) or ValueError(f"cannot write {os.fspath(path)!r}: the file written does not read "
                                          f"back whole ({_first_line(problem)})")


def _first_line(text: str) -> str:
    return (text.strip().splitlines() or ["no message"])[0]


def read_image(path) -> np.ndarray:
    """Pixels as stored, float32 (H, W, C): integer formats scaled to [0, 1], alpha left straight."""
    inp = _open_for_reading(path)
    try:
        spec = inp.spec()
        pixels = inp.read_image("float")
        if pixels is None:
            raise ValueError(f"cannot read {os.fspath(path)!r}: {inp.geterror() or oiio.geterror()}")
    finally:
        inp.close()
    return np.asarray(pixels, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)


def channel_names(path) -> tuple[str, ...]:
    inp = _open_for_reading(path)
    try:
        return tuple(inp.spec().channelnames)
    finally:
        inp.close()


def _open_for_reading(path):
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"cannot read {path!r}: no such file")
    config = oiio.ImageSpec()
    # OIIO would otherwise premultiply PNG/TIFF on read, hiding what the file holds.
    config.attribute("oiio:UnassociatedAlpha", 1)
    inp = oiio.ImageInput.open(path, config)
    if inp is None:
        raise ValueError(f"cannot read {path!r}: {oiio.geterror()}")
    return inp


def _gather(path, frame_or_array, passes):
    """Validated colour (H, W, C) and passes [(pass, channel names, (H, W, k) array)]."""
    is_frame = hasattr(frame_or_array, "color") and hasattr(frame_or_array, "report")
    color = np.asarray(frame_or_array.color if is_frame else frame_or_array)
    if color.dtype.kind not in "fiu":
        raise ValueError(f"cannot write {path!r}: expected numeric pixels, got dtype {color.dtype}")
    color = color.astype(np.float32)
    if color.ndim == 2:
        color = color[:, :, None]
    if color.ndim != 3 or color.shape[2] not in _COLOR_NAMES or 0 in color.shape:
        raise ValueError(f"cannot write {path!r}: expected pixels of shape (H, W) or (H, W, 1|3|4), "
                         f"got {color.shape}")
    _reject_nonfinite(path, "colour", color)
    extra = []
    for attr in PASSES if passes and is_frame else ():
        value = getattr(frame_or_array, attr, None)
        if value is None:
            continue
        if attr in _ID_PASSES and value.size and int(np.max(value)) >= _EXACT_IDS:
            raise ValueError(f"cannot write {path!r}: {attr} pass ids reach {int(np.max(value))}, "
                             f"beyond the {_EXACT_IDS} a 32-bit float channel holds exactly")
        value = np.asarray(value, dtype=np.float32)
        value = value[:, :, None] if value.ndim == 2 else value
        names = _PASS_CHANNELS.get(attr) or tuple(f"{attr}.{i}" for i in range(value.shape[-1]))
        if value.shape != color.shape[:2] + (len(names),):
            raise ValueError(f"cannot write {path!r}: {attr} pass has shape {value.shape} "
                             f"for a {color.shape[1]}x{color.shape[0]} image")
        # +inf marks the background in depth; only NaN and -inf are broken there
        _reject_nonfinite(path, f"{attr} pass",
                          np.where(value == np.inf, 0, value) if attr in _INF_BACKGROUND else value)
        extra.append((attr, names, value))
    return color, extra


def _cryptomatte_layers(frame) -> list:
    """The frame's Cryptomatte types, ranked with the scene's names (float32 channels: ids are bit patterns)."""
    samples = getattr(frame, "cryptomatte", None)
    return [] if samples is None else list(samples.layers().values())


def _reject_nonfinite(path, what, values):
    bad = ~np.isfinite(values)
    if bad.any():
        row, column, channel = (int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"cannot write {path!r}: {what} at (row {row}, column {column}) channel {channel} "
                         f"is {values[row, column, channel]}; pixels must be finite")


def _encode(ext, bits, color, extra):
    """The pixel block to hand to OIIO and its ImageSpec."""
    height, width = color.shape[:2]
    pixel_type = FORMATS[ext][0][bits]
    if ext == ".exr":
        names, formats, blocks = [], [], []
        for attr, channels, values in [("color", _COLOR_NAMES[color.shape[2]], color)] + extra:
            # half suits colour and directions; depth in half would step by 1/32 at 50 units
            keep_float = bits == 32 or attr not in _HALF_OK
            names += channels
            formats += [oiio.FLOAT if keep_float else oiio.HALF] * len(channels)
            # beyond half's range lies inf
            blocks.append(values if keep_float else np.clip(values, -_HALF_MAX, _HALF_MAX))
        pixels = np.ascontiguousarray(np.concatenate(blocks, axis=2), dtype=np.float32)
        spec = oiio.ImageSpec(width, height, len(names), pixel_type)
        spec.channelnames = tuple(names)
        spec.channelformats = tuple(formats)
        spec.alpha_channel = names.index("A") if "A" in names else -1
        spec.z_channel = names.index("Z") if "Z" in names else -1
        spec.attribute("oiio:ColorSpace", "lin_rec709_scene")
    else:
        if ext in (".jpg", ".jpeg") and color.shape[2] == 4:
            color = color[:, :, :3]  # premultiplied colour is the image over black
        display = to_display(color)
        scale = 255.0 if bits == 8 else 65535.0
        pixels = np.round(display * scale).astype(np.uint8 if bits == 8 else np.uint16)
        spec = oiio.ImageSpec(width, height, display.shape[2], pixel_type)
        spec.channelnames = _COLOR_NAMES[display.shape[2]]
        spec.alpha_channel = 3 if display.shape[2] == 4 else -1
        spec.attribute("oiio:ColorSpace", "srgb_rec709_scene")
        spec.attribute("oiio:UnassociatedAlpha", 1)
        if ext in (".jpg", ".jpeg"):
            spec.attribute("CompressionQuality", 95)
    spec.attribute("Software", f"Tessera {_version()}")
    return pixels, spec


def _set_attribute(spec, name: str, value) -> None:
    if isinstance(value, str):
        spec.attribute(name, value)
    elif isinstance(value, (bool, int, np.integer)):
        spec.attribute(name, int(value))
    elif np.ndim(value) == 0:
        spec.attribute(name, float(value))
    else:
        m = np.asarray(value, np.float32)
        kinds = {(3, 3): "matrix33", (4, 4): "matrix44"}
        if m.shape not in kinds:
            raise ValueError(f"header attribute {name!r}: expected a string, a number or a 3x3/4x4 matrix, "
                             f"got shape {m.shape}")
        spec.attribute(name, oiio.TypeDesc(kinds[m.shape]), tuple(m.reshape(-1).tolist()))


def _version() -> str:
    from . import __version__  # at call time: the package imports this module while initializing
    return __version__


def _reserve_temp(path, ext) -> str:
    """A fresh file next to ``path`` ending in ``ext`` (OIIO picks the format by extension).

    Created with the umask's permissions, unlike mkstemp's 0600, because it
    becomes the final file.
    """
    directory, name = os.path.split(os.path.abspath(path))
    for _ in range(100):
        tmp = os.path.join(directory, f".{name}.tessera-{secrets.token_hex(4)}{ext}")
        try:
            os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
            return tmp
        except FileExistsError:
            continue
        except OSError as e:
            raise no_room(path, e) or type(e)(f"cannot write {path!r}: {e.strerror or e}") from e
    raise FileExistsError(f"cannot write {path!r}: no free temporary name in {directory!r}")


def _write_with_oiio(tmp: str, pixels: np.ndarray, spec, path: str) -> None:
    out = oiio.ImageOutput.create(tmp)
    if out is None:
        raise ValueError(f"cannot write {path!r}: {oiio.geterror()}")
    if not out.open(tmp, spec):
        raise ValueError(f"cannot write {path!r}: {out.geterror() or oiio.geterror()}")
    # a short write can leave write_image True with the error only in geterror (PNG)
    ok = out.write_image(pixels) and not out.has_error
    error = "" if ok else out.geterror()
    if not out.close() and ok:
        ok, error = False, out.geterror()
    if ok and os.path.getsize(tmp) == 0:
        ok, error = False, "nothing was written"
    if not ok:
        error = _first_line(error or oiio.geterror() or "OpenImageIO failed")
        raise no_room(path) or ValueError(f"cannot write {path!r}: {error}")


def _remove_quietly(path: str) -> None:
    try:
        os.remove(path)
    except FileNotFoundError:
        pass


def fxaa(color: np.ndarray) -> np.ndarray:
    """FXAA 3.11 (quality preset 12: edge threshold 0.166, minimum 0.0833, sub-pixel
    0.75, luma 0.299 R + 0.587 G + 0.114 B) on a linear RGBA frame.

    FXAA's thresholds are perceptual, so it runs on the sRGB-encoded image
    (clamped to [0, 1]) and the pixels it changes are decoded back to linear;
    pixels it leaves alone keep their exact linear values (HDR included)."""
    from . import _kernels  # noqa: PLC0415
    from .texture import srgb_to_linear  # noqa: PLC0415

    color = np.ascontiguousarray(color, np.float32)
    H, W = color.shape[:2]
    display = np.empty_like(color)
    display[..., :3] = linear_to_srgb(color[..., :3])
    display[..., 3] = np.clip(color[..., 3], 0, 1)
    out = np.empty_like(display)
    changed = np.zeros((H, W), np.uint8)
    _kernels.fxaa(display, out, changed, W, H)
    result = color.copy()
    touched = changed.astype(bool)
    result[touched, :3] = srgb_to_linear(out[touched, :3])
    result[touched, 3] = out[touched, 3]
    return result
