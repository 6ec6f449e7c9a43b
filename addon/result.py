"""Core's frame into Blender's render result: Combined, Depth, Normal, UV.

Blender's pass rectangles run bottom row first; the core's frames top row
first. Background depth is written as 1e10, Cycles' value, rather than inf,
so compositor setups made for Cycles and Eevee keep working.
"""
import numpy as np

BACKGROUND_DEPTH = 1e10
BAND_FLOATS = 2**26      # floats of the widest pass written at once (256 MiB)


def register_passes(engine, scene, view_layer):
    engine.register_pass(scene, view_layer, "Combined", 4, "RGBA", 'COLOR')
    if view_layer.use_pass_z:
        engine.register_pass(scene, view_layer, "Depth", 1, "Z", 'VALUE')
    if view_layer.use_pass_normal:
        engine.register_pass(scene, view_layer, "Normal", 3, "XYZ", 'VECTOR')
    if view_layer.use_pass_uv:
        engine.register_pass(scene, view_layer, "UV", 3, "UVA", 'VECTOR')


def _band_rows(width: int) -> int:
    # foreach_set counts in a C int; bands also bound the bottom-up copies.
    return max(1, BAND_FLOATS // (4 * width))


def write_frame(engine, frame, region=None, layer="", view=""):
    """Copy the frame into the result of ``layer`` and ``view``, in bands of rows."""
    H, W = frame.color.shape[:2]
    x0, y0, x1, y1 = region if region is not None else (0, 0, W, H)
    w, h = x1 - x0, y1 - y0
    # Each pass as a function of a band of frame rows (a slice), so that only a
    # band is ever converted. The region's row r (from the bottom) is row
    # H - 1 - (y0 + r) of the frame, which is stored top row first.
    planes = {"Combined": lambda rows: frame.color[rows]}
    if frame.depth is not None:
        planes["Depth"] = lambda rows: np.where(np.isfinite(frame.depth[rows]), frame.depth[rows], BACKGROUND_DEPTH)
    if frame.normal is not None:
        planes["Normal"] = lambda rows: frame.normal[rows]
    if frame.uv is not None:
        planes["UV"] = lambda rows: np.concatenate([frame.uv[rows], frame.color[rows][..., 3:4]], axis=-1)
    step = _band_rows(w)
    for r0 in range(0, h, step):
        r1 = min(h, r0 + step)
        # With a render border, the result is already placed at the border:
        # coordinates are relative to it.
        result = engine.begin_result(0, r0, w, r1 - r0, layer=layer, view=view)
        try:
            passes = result.layers[0].passes
            rows = slice(H - y0 - r1, H - y0 - r0)
            for name, band_of in planes.items():
                if passes.find(name) < 0:
                    continue
                band = band_of(rows)[:, x0:x1]
                passes[name].rect.foreach_set(np.ascontiguousarray(band[::-1], dtype=np.float32).ravel())
        finally:
            engine.end_result(result)
