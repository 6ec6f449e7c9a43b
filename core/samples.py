"""Sample positions inside a pixel: MSAA's fixed patterns, and the jitter of
TAA's sub-frames and of the supersampled ground truth. Below the pipeline:
it imports nothing of the renderer but its limits.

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


def stratified_jitter(per_axis: int, seed: int = 0) -> np.ndarray:
    """(per_axis^2, 2) offsets in [-0.5, 0.5): one uniformly random point in each stratum."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(per_axis), np.arange(per_axis), indexing="ij")
    u = (i.ravel() + rng.random(per_axis * per_axis)) / per_axis - 0.5
    v = (j.ravel() + rng.random(per_axis * per_axis)) / per_axis - 0.5
    return np.stack([u, v], axis=1)
