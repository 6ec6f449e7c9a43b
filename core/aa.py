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
    """(count, 2) sub-pixel offsets from Halton(2, 3), points 1..count, centred.

    The accumulated frame is the mean of the sub-frames, so it is displaced by
    the mean jitter: 1/34 px in x and 1/27 px in y for points 1..16, enough to
    cost 1 dB on a texture running to the horizon. The points are shifted so
    that their mean is the pixel centre (one sub-frame is then unjittered)."""
    points = np.array([(halton(i, 2) - 0.5, halton(i, 3) - 0.5) for i in range(1, count + 1)])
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
    weight = np.asarray(weight, np.float64)
    if np.ndim(weight):
        weight = weight[..., None]
    blended = (1 - weight) * hist_y + weight * cur_y
    rgb = blended[..., :3] @ _FROM_YCOCG.T
    return np.concatenate([np.maximum(rgb, 0), np.clip(blended[..., 3:], 0, None)], axis=-1).astype(np.float32)


CURRENT_WEIGHT = 0.1


class TemporalHistory:
    """What TAA carries from one frame of an animation to the next: the
    resolved colour and the (unjittered) camera it was seen from. Pass the same
    object to consecutive renders; call reset() on a cut."""

    def __init__(self):
        self.reset()

    def reset(self):
        self.color = None
        self.view_projection = None
        self.size = None

    def valid_for(self, settings) -> bool:
        return self.color is not None and self.size == (settings.width, settings.height)


# An exponential blend with weight 0.1 averages over about ten frames: the
# reprojected history counts as that many samples when a frame starts.
HISTORY_SAMPLES = round(1 / CURRENT_WEIGHT) - 1


def reproject(history: TemporalHistory, camera, depth: np.ndarray):
    """Where each pixel of the current frame was in the history's frame.

    Each pixel centre is lifted to world space with its depth (axial camera
    depth) through the inverse of the current view-projection, projected with
    the previous one, and the history is sampled there bilinearly. Returns the
    reprojected colour, the motion in pixels, and which pixels have history
    (on screen before, and not background)."""
    H, W = depth.shape
    P = camera.projection
    z_eye = -depth.astype(np.float64)
    z_clip, w_clip = P[2, 2] * z_eye + P[2, 3], P[3, 2] * z_eye + P[3, 3]
    rows, cols = np.mgrid[0:H, 0:W]
    x_ndc = (cols + 0.5) / W * 2 - 1
    y_ndc = (H - 1 - rows + 0.5) / H * 2 - 1
    with np.errstate(invalid="ignore", divide="ignore"):
        ndc = np.stack([x_ndc, y_ndc, z_clip / w_clip, np.ones_like(x_ndc)], axis=-1)
        world = ndc @ np.linalg.inv(P @ camera.view).T
        world = world[..., :3] / world[..., 3:]
        prev = np.concatenate([world, np.ones((H, W, 1))], axis=-1) @ history.view_projection.T
        px = (prev[..., 0] / prev[..., 3] + 1) * W / 2            # screen x, y up
        py = (prev[..., 1] / prev[..., 3] + 1) * H / 2
    valid = np.isfinite(depth) & (prev[..., 3] > 0) & (px >= 0) & (px <= W) & (py >= 0) & (py <= H)
    motion = np.hypot(px - (cols + 0.5), py - (H - 1 - rows + 0.5))
    # bilinear fetch from the history (stored top row first)
    fx = np.where(valid, px - 0.5, 0)
    fy = np.where(valid, (H - py) - 0.5, 0)
    x0, y0 = np.floor(fx), np.floor(fy)
    ax, ay = (fx - x0)[..., None], (fy - y0)[..., None]
    x0 = np.clip(x0.astype(int), 0, W - 1)
    y0 = np.clip(y0.astype(int), 0, H - 1)
    x1, y1 = np.clip(x0 + 1, 0, W - 1), np.clip(y0 + 1, 0, H - 1)
    c = history.color.astype(np.float64)
    sampled = ((1 - ax) * (1 - ay) * c[y0, x0] + ax * (1 - ay) * c[y0, x1]
               + (1 - ax) * ay * c[y1, x0] + ax * ay * c[y1, x1])
    return sampled, np.where(valid, motion, 0.0), valid


def render_temporal(scene, settings, *, progress=None, cancel=None, history: TemporalHistory = None):
    """TAA: aa_samples sub-frames with Halton(2, 3) jitter of the projection.

    For a still frame the sub-frames count equally (weight 1/n): nothing
    moves, so the history is never stale and the neighbourhood clip has
    nothing to reject. Across an animation (a TemporalHistory passed from
    frame to frame) the previous frame is reprojected for camera motion first,
    counts as HISTORY_SAMPLES samples, is clipped to each sub-frame's 3x3
    neighbourhood in YCoCg as far as it moved, and the blend weight never falls
    below CURRENT_WEIGHT (the usual exponential blend)."""
    count = settings.aa_samples
    passes = tuple(settings.passes)
    # N jittered sub-frames sample each pixel N times: each sub-frame's texture
    # footprint is 1/sqrt(N) of the pixel's, so its mip level drops by 0.5 log2 N
    # (otherwise the mip prefilter and the jitter box blur twice).
    lod_bias = settings.lod_bias - 0.5 * np.log2(count)
    single = _replace(settings, aa="NONE", passes=passes if "depth" in passes else passes + ("depth",),
                      lod_bias=lod_bias)
    frame, accumulated, seen, motion = None, None, 0, 0.0
    with pipeline.RenderReport().stage("taa") as taa_stage:
        for n, (jx, jy) in enumerate(halton_jitter(count), start=1):
            sub_progress = None if progress is None else (lambda f, n=n: progress((n - 1 + f) / count))
            frame_n = pipeline.render_pass(scene, single, progress=sub_progress, cancel=cancel, jitter=(jx, jy))
            if frame is None:
                frame = frame_n   # the first sub-frame's report and passes stand for all
                if history is not None and history.valid_for(settings):
                    accumulated, motion, valid = reproject(history, scene.camera, frame_n.depth)
                    seen = np.where(valid, HISTORY_SAMPLES, 0)[..., None]
                    motion = np.where(valid, motion, 0.0)
                    weight = 1.0 / (seen + 1)
                    accumulated = taa_blend(accumulated, frame_n.color, weight[..., 0], motion)
                    seen = seen + 1
                    continue
                accumulated, seen = frame_n.color, 1
                continue
            weight = np.maximum(1.0 / (np.asarray(seen) + 1), CURRENT_WEIGHT if history is not None else 0.0)
            if np.ndim(weight):
                weight = weight[..., 0]
            accumulated = taa_blend(accumulated, frame_n.color, weight, motion)
            seen = seen + 1
    taa_stage.detail = (f"{count} Halton(2,3)-jittered sub-frames"
                        + (", reprojected history, 3x3 YCoCg neighbourhood clip where pixels moved"
                           if history is not None and history.valid_for(settings) else ", weight 1/n (still frame)")
                        + "; time is all sub-frames")
    frame.report.stages.append(taa_stage)
    frame.color = np.asarray(accumulated, np.float32)
    if "depth" not in passes:
        frame.depth = None
    if history is not None:
        history.color = frame.color.copy()
        history.view_projection = scene.camera.projection @ scene.camera.view
        history.size = (settings.width, settings.height)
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
