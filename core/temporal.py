"""TAA: jittered sub-frames accumulated into a frame, and (on request) a history
carried from one frame of an animation to the next.

Within a frame the sub-frames count equally. Across frames, the caller passes
the same TemporalHistory to consecutive renders; the previous frame is then
reprojected per pixel with the motion of the mesh instance the pixel shows
(each instance's matrix of the previous frame against this one's, found by
Mesh.key) and of the camera, checked for disocclusion and moving edges, and
colour-box clipped to the frame's 3x3 neighbourhood where it moved.
"""
from __future__ import annotations

from dataclasses import dataclass
from dataclasses import replace as _replace

import numpy as np

from . import pipeline
from .samples import halton_jitter
from .limits import MESH_NONE
from .passes import SPECS
from .plan import Reason, Stage

# YCoCg: luma and two chroma axes, where a box around the neighbourhood hugs
# the colours much more tightly than in RGB (Karis, "High quality temporal supersampling").
_TO_YCOCG = np.array([[0.25, 0.5, 0.25], [0.5, 0.0, -0.5], [-0.25, 0.5, -0.25]])
_FROM_YCOCG = np.linalg.inv(_TO_YCOCG)


def _neighbourhood_box(ycocg: np.ndarray):
    """Per-pixel min and max over the 3x3 neighbourhood (edges repeated),
    separably: over the row's three, then the column's three."""
    H, W = ycocg.shape[:2]

    def over3(op, a, axis):
        padded = np.pad(a, [(1, 1) if i == axis else (0, 0) for i in range(a.ndim)], mode="edge")
        n = a.shape[axis]
        part = lambda k: padded[k:k + n] if axis == 0 else padded[:, k:k + n]  # noqa: E731
        return op(op(part(0), part(1)), part(2))

    return (over3(np.minimum, over3(np.minimum, ycocg, 1), 0),
            over3(np.maximum, over3(np.maximum, ycocg, 1), 0))


def clip_to_box(history: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Colour-box clipping: move each history colour along the line to the box
    centre until it is inside the box (all channels at once, so its hue is kept,
    where clamping each channel to [lo, hi] would shift it)."""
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


# The usual TAA blend gives each new frame (of one sample) weight 0.1: the
# history counts as 9 samples. Here it does so against the frame's n sub-frames.
CURRENT_WEIGHT = 0.1
HISTORY_SAMPLES = round(1 / CURRENT_WEIGHT) - 1


def mesh_keys(scene) -> list:
    """Each mesh's identity across frames (Mesh.key, else its name); None where
    two meshes share one, since their motion could not be told apart."""
    keys = [m.name if m.key is None else m.key for m in scene.meshes]
    counts: dict = {}
    for k in keys:
        counts[k] = counts.get(k, 0) + 1
    return [k if counts[k] == 1 else None for k in keys]


# pixel_other where every sub-frame of a pixel showed the same mesh (MESH_NONE is a mesh here: none)
SINGLE = MESH_NONE - 1


def other_meshes(first: np.ndarray, other: np.ndarray, mesh_index: np.ndarray) -> np.ndarray:
    """Fold one more sub-frame's mesh_index into ``other``: per pixel, a mesh
    the sub-frames showed besides ``first`` (the first one's), or SINGLE."""
    return np.where(mesh_index != first, mesh_index, other)


class TemporalHistory:
    """What TAA carries from one frame of an animation to the next: the
    resolved colour, the (unjittered) camera it was seen from, each mesh
    instance's matrix by its key, and which instances every pixel showed. Pass
    the same object to consecutive renders; call reset() on a cut."""

    def __init__(self):
        self.reset()

    def reset(self):
        self.color = None              # (H, W, 4) float32
        self.view_projection = None    # 4x4
        self.size = None               # (width, height)
        self.keys = []                 # that frame's mesh_keys, by mesh index
        self.matrices = {}             # mesh key -> its 4x4 matrix in that frame
        self.pixel_mesh = None         # (H, W) int32: the mesh each pixel's first sub-frame showed, or MESH_NONE
        self.pixel_other = None        # (H, W) int32: another mesh its sub-frames showed, or SINGLE
        self.samples = 0               # Halton points used so far: the next frame continues after them

    def valid_for(self, settings) -> bool:
        return self.color is not None and self.size == (settings.width, settings.height)

    def record(self, scene, color: np.ndarray, mesh_index: np.ndarray, other: np.ndarray, width: int,
               height: int, samples: int) -> None:
        """Remember a finished frame of ``samples`` sub-frames."""
        self.keys = mesh_keys(scene)
        self.color = np.array(color, np.float32)
        self.view_projection = scene.camera.projection @ scene.camera.view
        self.size = (width, height)
        self.matrices = {k: m.matrix.copy() for k, m in zip(self.keys, scene.meshes) if k is not None}
        self.pixel_mesh = np.array(mesh_index, np.int32)
        self.pixel_other = np.array(other, np.int32)
        self.samples += samples


@dataclass
class Reprojection:
    color: np.ndarray    # (H, W, 4) float64: the history sampled where each pixel was
    offset: np.ndarray   # (H, W, 2) float64: screen motion from this frame back to the history's, pixels, x right, y up
    valid: np.ndarray    # (H, W) bool: pixels with history

    @property
    def motion(self) -> np.ndarray:
        """Length of the motion in pixels (0 where there is no history)."""
        return np.where(self.valid, np.hypot(self.offset[..., 0], self.offset[..., 1]), 0.0)


class _Motions:
    """How each mesh moved from the history's frame to this one, M_prev · M_cur⁻¹,
    as group numbers: meshes in one group moved together (the still ones and
    the background make group 0), so an edge between them stayed where it was.
    A mesh one of the frames lacks is a group of its own. Arrays are indexed by
    mesh index, the last entry (index MESH_NONE) standing for the background."""

    def __init__(self, history: TemporalHistory, scene):
        keys = mesh_keys(scene)
        n = len(scene.meshes)
        index = {k: i for i, k in enumerate(keys) if k is not None}
        history_index = {k: j for j, k in enumerate(history.keys) if k is not None}
        self.to_prev_clip = np.zeros((n + 1, 4, 4))   # world now -> the history's clip space
        self.history_index = np.full(n + 1, MESH_NONE, np.int64)
        self.current = np.zeros(n + 1, np.int64)
        groups = {self._rounded(np.eye(4)): 0}
        fresh = iter(range(-1, -(n + len(history.keys) + 2), -1))
        for i, (mesh, key) in enumerate(zip(scene.meshes, keys)):
            if key is None or key not in history.matrices:
                self.current[i] = next(fresh)
                continue
            motion = history.matrices[key] @ np.linalg.inv(mesh.matrix)
            self.to_prev_clip[i] = history.view_projection @ motion
            self.history_index[i] = history_index[key]
            self.current[i] = groups.setdefault(self._rounded(motion), len(groups))
        self.previous = np.zeros(len(history.keys) + 1, np.int64)
        for j, key in enumerate(history.keys):
            self.previous[j] = self.current[index[key]] if key in index else next(fresh)

    @staticmethod
    def _rounded(motion: np.ndarray) -> tuple:
        return tuple(np.round(motion, 9).ravel() + 0.0)


def reproject(history: TemporalHistory, scene, depth: np.ndarray, mesh_index: np.ndarray,
              jitter=(0.0, 0.0), other=None) -> Reprojection:
    """Where each pixel of the current frame was in the history's frame.

    ``depth`` and ``mesh_index`` are passes of a sub-frame rendered with
    ``jitter``: each pixel centre is lifted to world space with its depth (axial
    camera depth) through that sub-frame's view-projection, carried by the
    motion of the mesh it shows (M_prev · M_cur⁻¹), and projected with the
    previous view-projection. The motion vector is that point's screen position
    then minus now (unjittered, c - jitter); the history is sampled bilinearly
    at the pixel centre plus the motion.

    A pixel has history if its mesh is known to the history, lands on screen
    in front of the previous camera, the history's pixel there showed that
    mesh (else it was hidden then, or is something else now), and neither that
    pixel nor this one (``other``: other_meshes over this frame's sub-frames)
    also showed a mesh that moved differently: the edge between them moved,
    and the colour the history mixed there belongs to neither pixel now."""
    H, W = depth.shape
    jx, jy = (float(v) for v in jitter)
    camera = pipeline.jittered(scene.camera, jx, jy, W, H) if (jx, jy) != (0.0, 0.0) else scene.camera
    P = camera.projection
    z_eye = -depth.astype(np.float64)
    z_clip, w_clip = P[2, 2] * z_eye + P[2, 3], P[3, 2] * z_eye + P[3, 3]
    rows, cols = np.mgrid[0:H, 0:W]
    x_pix, y_pix = cols + 0.5, (H - 1 - rows) + 0.5          # pixel centres, y up
    covered = (mesh_index != MESH_NONE) & np.isfinite(depth)
    motions = _Motions(history, scene)
    mesh = np.where(covered, mesh_index, MESH_NONE)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        ndc = np.stack([x_pix / W * 2 - 1, y_pix / H * 2 - 1, z_clip / w_clip, np.ones((H, W))], axis=-1)
        world = ndc @ np.linalg.inv(P @ camera.view).T
        world = world / world[..., 3:]
        to_prev = motions.to_prev_clip
        prev = [sum(to_prev[:, r, j][mesh] * world[..., j] for j in range(4)) for r in (0, 1, 3)]
        px = (prev[0] / prev[2] + 1) * W / 2
        py = (prev[1] / prev[2] + 1) * H / 2
        offset = np.stack([px - (x_pix - jx), py - (y_pix - jy)], axis=-1)
        sx, sy = x_pix + offset[..., 0], y_pix + offset[..., 1]   # where to sample the history
        valid = (covered & (motions.history_index[mesh] != MESH_NONE) & (prev[2] > 0)
                 & (sx >= 0) & (sx <= W) & (sy >= 0) & (sy <= H))
    hx = np.clip(np.where(valid, sx, 0).astype(int), 0, W - 1)
    hy = np.clip(H - 1 - np.where(valid, sy, 0).astype(int), 0, H - 1)
    own = motions.current[mesh]
    valid &= history.pixel_mesh[hy, hx] == motions.history_index[mesh]
    was_other = history.pixel_other[hy, hx]
    valid &= (was_other == SINGLE) | (motions.previous[np.maximum(was_other, MESH_NONE)] == own)
    if other is not None:
        valid &= (other == SINGLE) | (motions.current[np.maximum(other, MESH_NONE)] == own)
    offset = np.where(valid[..., None], offset, 0.0)
    return Reprojection(_bilinear(history.color, np.where(valid, sx, 0.5), np.where(valid, sy, 0.5)), offset, valid)


def _bilinear(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``image`` (top row first) sampled at screen positions x, y (y up), edges repeated."""
    H, W = image.shape[:2]
    fx, fy = x - 0.5, (H - y) - 0.5
    x0, y0 = np.floor(fx), np.floor(fy)
    ax, ay = (fx - x0)[..., None], (fy - y0)[..., None]
    x0 = np.clip(x0.astype(np.intp), 0, W - 1)
    y0 = np.clip(y0.astype(np.intp), 0, H - 1)
    x1, y1 = np.minimum(x0 + 1, W - 1), np.minimum(y0 + 1, H - 1)
    flat = image.reshape(H * W, -1)
    tap = lambda yy, xx: np.take(flat, yy * W + xx, axis=0)  # noqa: E731  (one gather of whole texels)
    return ((1 - ax) * (1 - ay) * tap(y0, x0) + ax * (1 - ay) * tap(y0, x1)
            + (1 - ax) * ay * tap(y1, x0) + ax * ay * tap(y1, x1))


def history_samples(r: Reprojection) -> np.ndarray:
    """How many samples the reprojected history counts as, per pixel:
    HISTORY_SAMPLES where it did not move, HISTORY_SAMPLES / (1 + 2 m) after m
    pixels, none where it is invalid. A history resampled between pixels
    blurs: on a lit cube moving 0.3, 1.3 and 6.9 px a frame (TAA 8, mean
    squared error over 8 frames against 12x12 supersampling) this rule gained
    0.25, 0.3 and 2.45 dB over full weight, and is within 0.3 dB of giving
    moving pixels no history at all, while still steadying slow motion."""
    return np.where(r.valid, HISTORY_SAMPLES / (1 + 2 * r.motion), 0.0)


def subframe_settings(settings, count: int, passes=None):
    """The settings of one of ``count`` jittered sub-frames: no AA of its own,
    and its mip level lowered by 0.5 log2 N, since N jittered sub-frames sample
    each pixel N times (each sub-frame's texture footprint is 1/sqrt(N) of the
    pixel's; without the bias the mip prefilter and the jitter box blur twice)."""
    return _replace(settings, aa="NONE", passes=tuple(settings.passes if passes is None else passes),
                    lod_bias=settings.lod_bias - 0.5 * np.log2(count))


def render_temporal(scene, settings, *, progress=None, cancel=None, history: TemporalHistory = None):
    """TAA: aa_samples sub-frames with Halton(2, 3) jitter of the projection,
    averaged (weight 1/n): without a history, or with one that does not fit
    (first frame, other size), that is the frame, the same as rendered alone.

    With a valid history (a TemporalHistory passed from frame to frame) the
    jitter continues the Halton sequence where the last frame left it, and the
    previous frame, reprojected per pixel (reproject: camera and per-instance
    motion, disocclusion and moving-edge checks), is blended in where it is
    valid, counting as history_samples samples against the frame's n, after
    clipping it to the frame's 3x3 neighbourhood box in YCoCg as far as it
    moved (taa_blend)."""
    count = settings.aa_samples
    passes = tuple(settings.passes)
    wanted = passes + tuple(p for p in ("depth", "mesh_index") if p not in passes and history is not None)
    single = subframe_settings(settings, count, wanted)
    reprojected = history is not None and history.valid_for(settings)
    start = history.samples if reprojected else 0
    frame, total, other, first_jitter = None, None, None, None
    with pipeline.RenderReport().timed("taa", Stage.RESOLVE, Reason.REQUESTED, sub_frames=count,
                                       reprojected=None) as taa_stage:
        for n, (jx, jy) in enumerate(halton_jitter(count, start), start=1):
            sub_progress = None if progress is None else (lambda f, n=n: progress((n - 1 + f) / count))
            frame_n = pipeline.render_pass(scene, single, progress=sub_progress, cancel=cancel, jitter=(jx, jy))
            if frame is None:
                frame, first_jitter = frame_n, (jx, jy)   # its report and passes stand for all
                total = frame_n.color.astype(np.float64)
                # resolved by coverage: each sub-frame is one sample of the pixel
                means = {name: values.astype(np.float64) for name, values in frame_n.passes.items()
                         if SPECS[name].supersampled == "mean"}
                if history is not None:
                    other = np.full(frame_n.mesh_index.shape, SINGLE, np.int32)
                continue
            total += frame_n.color
            for name, total_n in means.items():
                total_n += frame_n.passes[name]
            if history is not None:
                other = other_meshes(frame.mesh_index, other, frame_n.mesh_index)
        color = (total / count).astype(np.float32)
        if reprojected:
            r = reproject(history, scene, frame.depth, frame.mesh_index, first_jitter, other)
            seen = history_samples(r)
            blended = taa_blend(r.color, color, count / (seen + count), r.motion)
            color = np.where(r.valid[..., None], blended, color)
            taa_stage.facts["reprojected"] = float(r.valid.mean())
    frame.report.stages.append(taa_stage)
    frame.color = color
    for name, total_n in means.items():
        frame.passes[name] = (total_n / count).astype(np.float32)
    if history is not None:
        if not reprojected:
            history.reset()
        history.record(scene, color, frame.mesh_index, other, settings.width, settings.height, count)
    if "depth" not in passes:
        frame.depth = None
    if "mesh_index" not in passes:
        frame.mesh_index = None
    return frame
