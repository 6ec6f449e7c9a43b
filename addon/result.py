"""Core's frame into Blender's render result: Combined, Depth, Normal, UV.

Blender's pass rectangles run bottom row first; the core's frames top row
first. Background depth is written as 1e10, Cycles' value, rather than inf,
so compositor setups made for Cycles and Eevee keep working.
"""
import numpy as np

BACKGROUND_DEPTH = 1e10


def register_passes(engine, scene, view_layer):
    engine.register_pass(scene, view_layer, "Combined", 4, "RGBA", 'COLOR')
    if view_layer.use_pass_z:
        engine.register_pass(scene, view_layer, "Depth", 1, "Z", 'VALUE')
    if view_layer.use_pass_normal:
        engine.register_pass(scene, view_layer, "Normal", 3, "XYZ", 'VECTOR')
    if view_layer.use_pass_uv:
        engine.register_pass(scene, view_layer, "UV", 3, "UVA", 'VECTOR')


def _bottom_up(image, region):
    if region is not None:
        x0, y0, x1, y1 = region
        H = image.shape[0]
        image = image[H - y1:H - y0, x0:x1]
    return np.ascontiguousarray(image[::-1], dtype=np.float32)


def write_frame(engine, frame, region=None):
    H, W = frame.color.shape[:2]
    x0, y0, x1, y1 = region if region is not None else (0, 0, W, H)
    # With a render border, the result is already placed at the border:
    # coordinates are relative to it.
    result = engine.begin_result(0, 0, x1 - x0, y1 - y0)
    try:
        passes = result.layers[0].passes
        passes["Combined"].rect.foreach_set(_bottom_up(frame.color, region).ravel())
        if frame.depth is not None and passes.find("Depth") >= 0:
            depth = np.where(np.isfinite(frame.depth), frame.depth, BACKGROUND_DEPTH)
            passes["Depth"].rect.foreach_set(_bottom_up(depth, region).ravel())
        if frame.normal is not None and passes.find("Normal") >= 0:
            passes["Normal"].rect.foreach_set(_bottom_up(frame.normal, region).ravel())
        if frame.uv is not None and passes.find("UV") >= 0:
            uva = np.concatenate([frame.uv, frame.color[..., 3:4]], axis=-1)
            passes["UV"].rect.foreach_set(_bottom_up(uva, region).ravel())
    finally:
        engine.end_result(result)
