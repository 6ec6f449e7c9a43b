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
