"""The depth buffer's representation: reversed Z.

The rasterizer keeps, per sample, the largest key seen so far (nearest wins;
on equal keys the triangle submitted first keeps the sample, a tie-break that
does not depend on threads because a tile is always walked in submission
order). See kernels/raster.c.
"""
from __future__ import annotations

import numpy as np


def reversed_depth(clip: np.ndarray) -> np.ndarray:
    """Depth key 1 - z_ndc = (w - z) / w: 0 at the far plane, 2 at the near plane.

    (w - z) is formed before dividing, in float64 on clip coordinates, not on
    z_ndc values that crowd towards 1 in the distance: the float32 key then
    keeps about 7 significant digits at every distance (floating point is
    densest near 0, where the far field now lies), which is what keeps clip
    ranges like 1e-4 .. 1e5 in order. It is affine in screen space (as z_ndc
    is), so the rasterizer interpolates it linearly.
    """
    return (clip[..., 3] - clip[..., 2]) / clip[..., 3]


def axial_depth(positions_world: np.ndarray, view: np.ndarray) -> np.ndarray:
    """Camera-space depth along the view axis (Cycles' Depth pass): -z_camera."""
    return -(positions_world @ view[2, :3] + view[2, 3])
