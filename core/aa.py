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


# ---- supersampling, temporal accumulation, post-process AA, ground truth -----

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


def halton_jitter(count: int) -> np.ndarray:
    """(count, 2) sub-pixel offsets in [-0.5, 0.5) from Halton(2, 3)."""
    return np.array([(halton(i, 2) - 0.5, halton(i, 3) - 0.5) for i in range(1, count + 1)])


def render_anti_aliased(scene, settings, *, progress=None, cancel=None):
    if settings.aa == "SSAA":
        return render_supersampled(scene, settings, progress=progress, cancel=cancel)
    if settings.aa == "TAA":
        return render_temporal(scene, settings, progress=progress, cancel=cancel)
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


# YCoCg: luma and two chroma axes, where a box around the neighbourhood hugs
# the colours much more tightly than in RGB (Karis, "High quality temporal supersampling").
_TO_YCOCG = np.array([[0.25, 0.5, 0.25], [0.5, 0.0, -0.5], [-0.25, 0.5, -0.25]])
_FROM_YCOCG = np.linalg.inv(_TO_YCOCG)


def _neighbourhood_box(ycocg: np.ndarray):
    """Per-pixel min and max over the 3x3 neighbourhood (edges repeated)."""
    padded = np.pad(ycocg, ((1, 1), (1, 1), (0, 0)), mode="edge")
    H, W = ycocg.shape[:2]
    shifts = [padded[dy:dy + H, dx:dx + W] for dy in range(3) for dx in range(3)]
    return np.minimum.reduce(shifts), np.maximum.reduce(shifts)


def clip_to_box(history: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Move each history colour towards the box centre until it is inside the box."""
    centre = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo) + 1e-7
    offset = history - centre
    scale = np.max(np.abs(offset) / half, axis=-1, keepdims=True)
    return np.where(scale > 1, centre + offset / np.maximum(scale, 1), history)


def taa_blend(history_rgba: np.ndarray, current_rgba: np.ndarray, weight: float,
              motion_pixels=1.0) -> np.ndarray:
    """One TAA step: clip the history to the current 3x3 neighbourhood in YCoCg, then blend.

    The clip exists to reject history that no longer belongs to the pixel, which
    only happens where something moved: its strength is the motion in pixels
    (clamped to [0, 1], per pixel or scalar). On a still pixel the history is
    exact and is kept whole: clipping it against one aliased sub-frame would
    erase sub-pixel detail, such as a wire thinner than a pixel, that the
    accumulation had resolved."""
    cur = current_rgba.astype(np.float64)
    hist = history_rgba.astype(np.float64)
    cur_y = np.concatenate([cur[..., :3] @ _TO_YCOCG.T, cur[..., 3:]], axis=-1)
    hist_y = np.concatenate([hist[..., :3] @ _TO_YCOCG.T, hist[..., 3:]], axis=-1)
    strength = np.clip(np.asarray(motion_pixels, np.float64), 0, 1)
    if np.ndim(strength):
        strength = strength[..., None]
    if np.any(strength > 0):
        lo, hi = _neighbourhood_box(cur_y)
        hist_y = strength * clip_to_box(hist_y, lo, hi) + (1 - strength) * hist_y
    blended = (1 - weight) * hist_y + weight * cur_y
    rgb = blended[..., :3] @ _FROM_YCOCG.T
    return np.concatenate([np.maximum(rgb, 0), np.clip(blended[..., 3:], 0, None)], axis=-1).astype(np.float32)


CURRENT_WEIGHT = 0.1


def render_temporal(scene, settings, *, progress=None, cancel=None):
    """TAA for a still frame: aa_samples sub-frames with Halton(2, 3) jitter of the
    projection, each blended into the history after a 3x3 neighbourhood clip in
    YCoCg. The current frame's weight is 1/n, so the N sub-frames of a still
    frame count equally: an exponential blend (weight CURRENT_WEIGHT) would let
    the last few dominate, which is right when history goes stale under motion
    (TemporalAA) but throws samples away here."""
    count = settings.aa_samples
    single = _replace(settings, aa="NONE")
    jitters = halton_jitter(count)
    frame, history = None, None
    with pipeline.RenderReport().stage("taa") as taa_stage:
        for n, (jx, jy) in enumerate(jitters, start=1):
            sub_progress = None if progress is None else (lambda f, n=n: progress((n - 1 + f) / count))
            frame_n = pipeline.render_pass(scene, single, progress=sub_progress, cancel=cancel, jitter=(jx, jy))
            if frame is None:
                frame, history = frame_n, frame_n.color   # the first sub-frame's report stands for all
            else:
                # a still frame: nothing moves, so the history is never stale
                history = taa_blend(history, frame_n.color, 1.0 / n, motion_pixels=0.0)
    taa_stage.detail = (f"{count} Halton(2,3)-jittered sub-frames accumulated with weight 1/n "
                        "(still frame: no motion, so the neighbourhood clip has nothing to reject); "
                        "time is all sub-frames")
    frame.report.stages.append(taa_stage)
    frame.color = history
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
