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


def pixel_rays(projection: np.ndarray, width: int, height: int) -> tuple:
    """Per pixel centre (top row first), the camera-space point of axial depth 1
    on its ray: (x, y) and whether the camera is orthographic. Perspective:
    the ray's direction scaled to z = -1, so depth d lies at d * (x, y, -1).
    Orthographic: the lateral offset (x, y), the same at every depth."""
    P = np.asarray(projection, np.float64)
    cols = (np.arange(width) + 0.5) / width * 2 - 1
    rows = 1 - (np.arange(height) + 0.5) / height * 2
    orthographic = bool(np.allclose(P[3], (0, 0, 0, 1)))
    # Solve P (x, y, z, 1) for x, y at z = -1 (perspective: w = 1) or any z
    # (orthographic: P[0, 2] and P[1, 2] are 0 and P[3] is (0, 0, 0, 1)).
    z = -1.0
    w = 1.0 if orthographic else -z
    x = (cols * w - P[0, 2] * z - P[0, 3]) / P[0, 0]
    y = (rows * w - P[1, 2] * z - P[1, 3]) / P[1, 1]
    return x[None, :], y[:, None], orthographic


def distance_from_depth(depth: np.ndarray, camera, region=None) -> np.ndarray:
    """Euclidean distance from the camera centre to the point of axial depth
    ``depth`` on each pixel centre's ray; +inf where depth is (background).
    Perspective: ``depth * |(x, y, -1)|``; orthographic: ``|(x, y, -depth)|``
    (the camera centre is the view's origin, the rays are parallel).
    ``region`` (x0, y0, x1, y1, y up): pixels outside it stay +inf."""
    H, W = depth.shape
    x, y, orthographic = pixel_rays(camera.projection, W, H)
    d = depth.astype(np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        if orthographic:
            out = np.sqrt(x * x + y * y + d * d)
        else:
            out = d * np.sqrt(x * x + y * y + 1.0)
    out = np.where(np.isfinite(d), out, np.inf).astype(np.float32)
    if region is not None:
        x0, y0, x1, y1 = region
        keep = np.zeros((H, W), bool)
        keep[H - y1:H - y0, x0:x1] = True
        out[~keep] = np.inf
    return out
