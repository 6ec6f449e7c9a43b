"""Core's frame into Blender's render result: Combined, Depth, Normal, UV.

Blender's pass rectangles run bottom row first; the core's frames top row
first. Background depth is written as 1e10, Cycles' value, rather than inf,
so compositor setups made for Cycles and Eevee keep working.
"""
import numpy as np

BACKGROUND_DEPTH = 1e10
# Floats of the widest pass written at once: 2 MiB, so that the band, flipped into
# a buffer reused for every band, is still in cache when Blender copies it into
# its result (end_result). Whole-frame bands cost a fresh 33 MB copy per pass at
# 1080p and the merge read it back from memory: about 4x the time.
BAND_FLOATS = 2**19


def register_passes(engine, scene, view_layer):
    engine.register_pass(scene, view_layer, "Combined", 4, "RGBA", 'COLOR')
    if view_layer.use_pass_z:
        engine.register_pass(scene, view_layer, "Depth", 1, "Z", 'VALUE')
    if view_layer.use_pass_normal:
        engine.register_pass(scene, view_layer, "Normal", 3, "XYZ", 'VECTOR')
    if view_layer.use_pass_uv:
        engine.register_pass(scene, view_layer, "UV", 3, "UVA", 'VECTOR')


def _band_rows(width: int) -> int:
    # foreach_set counts in a C int, so bands also keep each call well inside it.
    return max(1, BAND_FLOATS // (4 * width))


def _copy_depth(out, band):
    np.copyto(out, band)
    np.copyto(out, BACKGROUND_DEPTH, where=~np.isfinite(out))


def _copy_uv(frame):
    def copy(out, rows, cols):
        np.copyto(out[..., :2], frame.uv[rows][::-1, cols])
        np.copyto(out[..., 2], frame.color[rows][::-1, cols, 3])
    return copy


def write_frame(engine, frame, region=None, layer="", view=""):
    """Copy the frame into the result of ``layer`` and ``view``, in bands of rows."""
    H, W = frame.color.shape[:2]
    x0, y0, x1, y1 = region if region is not None else (0, 0, W, H)
    w, h = x1 - x0, y1 - y0
    cols = slice(x0, x1)
    # Each pass: its channel count and how to copy a band of frame rows (a slice)
    # into Blender's order, bottom row first, in one pass over the band.
    planes = {"Combined": (4, lambda out, rows, cols: np.copyto(out, frame.color[rows][::-1, cols]))}
    if frame.depth is not None:
        planes["Depth"] = (1, lambda out, rows, cols: _copy_depth(out, frame.depth[rows][::-1, cols]))
    if frame.normal is not None:
        planes["Normal"] = (3, lambda out, rows, cols: np.copyto(out, frame.normal[rows][::-1, cols]))
    if frame.uv is not None:
        planes["UV"] = (3, _copy_uv(frame))
    step = _band_rows(w)
    buffers = {}   # one per pass and band height, reused by every band
    for r0 in range(0, h, step):
        r1 = min(h, r0 + step)
        # With a render border, the result is already placed at the border:
        # coordinates are relative to it. The region's row r (from the bottom)
        # is row H - 1 - (y0 + r) of the frame, which is stored top row first.
        result = engine.begin_result(0, r0, w, r1 - r0, layer=layer, view=view)
        try:
            passes = result.layers[0].passes
            rows = slice(H - y0 - r1, H - y0 - r0)
            for name, (channels, copy) in planes.items():
                if passes.find(name) < 0:
                    continue
                shape = (r1 - r0, w, channels) if channels > 1 else (r1 - r0, w)
                out = buffers.get((name, shape))
                if out is None:
                    out = buffers[(name, shape)] = np.empty(shape, np.float32)
                copy(out, rows, cols)
                passes[name].rect.foreach_set(out.reshape(-1))
        finally:
            engine.end_result(result)
