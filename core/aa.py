"""Anti-aliasing: sample positions inside a pixel.

MSAA uses the standard sample locations of D3D/Vulkan (given there in 1/16
pixel, y down); they are converted to this renderer's y-up fixed-point offsets.
Without anti-aliasing there is one sample, at the pixel centre (+0.5), and no
per-sample buffer beyond the one-sample tile buffer.
"""
from __future__ import annotations

import numpy as np

from .limits import SUBPIXEL_ONE

# Vulkan "standard sample locations", in sixteenths of a pixel, y down.
STANDARD_SAMPLES_16THS = {
    1: [(8, 8)],
    2: [(12, 12), (4, 4)],
    4: [(6, 2), (14, 6), (2, 10), (10, 14)],
    8: [(9, 5), (7, 11), (13, 9), (5, 3), (3, 13), (1, 7), (11, 15), (15, 1)],
    16: [(9, 9), (7, 5), (5, 10), (12, 7), (3, 6), (10, 13), (13, 11), (11, 3),
         (6, 14), (8, 1), (4, 2), (2, 12), (0, 8), (15, 4), (14, 15), (1, 0)],
}


def sample_offsets(samples: int) -> np.ndarray:
    """(samples, 2) int32 fixed-point offsets from the pixel's lower-left corner, y up."""
    if samples not in STANDARD_SAMPLES_16THS:
        raise ValueError(f"anti-aliasing: {samples} samples is not one of {sorted(STANDARD_SAMPLES_16THS)}")
    pts = np.array(STANDARD_SAMPLES_16THS[samples], dtype=np.int64)
    scale = SUBPIXEL_ONE // 16
    out = np.empty_like(pts)
    out[:, 0] = pts[:, 0] * scale
    out[:, 1] = (16 - pts[:, 1]) * scale
    return np.ascontiguousarray(out, dtype=np.int32)


# ---- supersampling, post-process AA, ground truth (TAA: temporal.py) ---------

from dataclasses import replace as _replace  # noqa: E402

from . import pipeline  # noqa: E402  (pipeline imports this module first; only used at call time)

# The pass a super-sampled frame's passes (depth, normal, uv) are taken from:
# the sub-sample closest to the pixel centre.
_CENTRE = {2: 1, 3: 1, 4: 2}


def halton(index: int, base: int) -> float:
    """The index-th element (from 1) of the van der Corput sequence in ``base``."""
    f, r = 1.0, 0.0
    while index > 0:
        f /= base
        r += f * (index % base)
        index //= base
    return r


def halton_jitter(count: int, start: int = 0) -> np.ndarray:
    """(count, 2) sub-pixel offsets from Halton(2, 3), points start+1..start+count, centred.

    The accumulated frame is the mean of the sub-frames, so it is displaced by
    the mean jitter: 1/34 px in x and 1/27 px in y for points 1..16, enough to
    cost 1 dB on a texture running to the horizon. The points are shifted so
    that their mean is the pixel centre (for points 1..count one sub-frame is
    then unjittered). A TAA history continues the sequence from frame to frame
    (``start``), so that each frame adds sample positions the history lacks."""
    points = np.array([(halton(i, 2) - 0.5, halton(i, 3) - 0.5) for i in range(start + 1, start + count + 1)])
    return points - points.mean(axis=0)


def render_anti_aliased(scene, settings, *, progress=None, cancel=None, history=None):
    if settings.aa == "SSAA":
        return render_supersampled(scene, settings, progress=progress, cancel=cancel)
    if settings.aa == "TAA":
        return render_temporal(scene, settings, progress=progress, cancel=cancel, history=history)
    if settings.aa == "FXAA":
        from .post import fxaa  # noqa: PLC0415
        frame = pipeline.render_pass(scene, _replace(settings, aa="NONE"), progress=progress, cancel=cancel)
        with frame.report.stage("fxaa", "FXAA 3.11 quality, on the sRGB-encoded image"):
            frame.color = fxaa(frame.color)
        return frame
    raise ValueError(f"anti-aliasing: unknown mode {settings.aa!r}")


def _box_down(image: np.ndarray, k: int) -> np.ndarray:
    H, W = image.shape[0] // k, image.shape[1] // k
    return image.reshape(H, k, W, k, *image.shape[2:]).mean(axis=(1, 3), dtype=np.float64).astype(np.float32)


def render_supersampled(scene, settings, *, progress=None, cancel=None):
    """SSAA k x k: the frame rendered at k times the resolution, shaded at every
    sample, then a box resolve (the mean of each k x k block)."""
    k = int(round(np.sqrt(settings.aa_samples)))
    region = None
    if settings.region is not None:
        region = tuple(v * k for v in settings.region)
    big = _replace(settings, width=settings.width * k, height=settings.height * k, aa="NONE", region=region)
    frame = pipeline.render_pass(scene, big, progress=progress, cancel=cancel)
    with frame.report.stage("resolve", f"SSAA {k}x{k}: box filter over {k * k} shaded samples per pixel"):
        c = _CENTRE[k]
        pick = lambda a: None if a is None else np.ascontiguousarray(a[c::k, c::k])  # noqa: E731
        frame = pipeline.Frame(color=_box_down(frame.color, k), depth=pick(frame.depth), normal=pick(frame.normal),
                               uv=pick(frame.uv), report=frame.report,
                               coverage=None if frame.coverage is None else
                               frame.coverage.reshape(settings.height, k, settings.width, k).sum(axis=(1, 3))[..., None])
    return frame


def stratified_jitter(per_axis: int, seed: int = 0) -> np.ndarray:
    """(per_axis^2, 2) offsets in [-0.5, 0.5): one uniformly random point in each stratum."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(per_axis), np.arange(per_axis), indexing="ij")
    u = (i.ravel() + rng.random(per_axis * per_axis)) / per_axis - 0.5
    v = (j.ravel() + rng.random(per_axis * per_axis)) / per_axis - 0.5
    return np.stack([u, v], axis=1)


def render_ground_truth(scene, settings, per_axis: int = 16, seed: int = 0, cancel=None):
    """16 x 16 stratified supersampling with a box filter, by the same core: the
    mean of per_axis^2 jittered frames. Textures are sampled bilinearly at level 0
    so that the supersampling itself integrates them (no mip prefilter)."""
    single = _replace(settings, aa="NONE", texture_filter="BILINEAR")
    scene_bilinear = _replace_filters(scene)
    total = None
    for jx, jy in stratified_jitter(per_axis, seed):
        frame = pipeline.render_pass(scene_bilinear, single, cancel=cancel, jitter=(jx, jy))
        total = frame.color.astype(np.float64) if total is None else total + frame.color
    frame.color = (total / per_axis ** 2).astype(np.float32)
    frame.report.mark("ground truth", f"{per_axis}x{per_axis} stratified samples per pixel, box filter")
    return frame


def _replace_filters(scene):
    """The scene with every material's own texture filter set to follow the render setting."""
    if all(m.filter is None for m in scene.materials):
        return scene
    import copy  # noqa: PLC0415
    materials = []
    for m in scene.materials:
        m2 = copy.copy(m)
        m2.filter = None
        materials.append(m2)
    s2 = copy.copy(scene)
    s2.materials = materials
    return s2


# TAA lives in temporal.py; its names stay reachable here (tessera.aa.TemporalHistory).
from .temporal import (CURRENT_WEIGHT, HISTORY_SAMPLES, TemporalHistory, clip_to_box,  # noqa: E402,F401
                       reproject, render_temporal, taa_blend)
