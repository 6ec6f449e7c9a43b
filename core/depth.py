"""The depth buffer's representation: reversed Z.

The rasterizer keeps, per sample, the largest key seen so far (nearest wins;
on equal keys the triangle submitted first keeps the sample, a tie-break that
does not depend on threads because a tile is always walked in submission
order). See kernels/raster.c.

The passes made from the depth buffer are here too (their rows: passes.py; their post
steps: frame_passes.py): Distance and Position from the depth of each pixel centre's
surface, Mist from the triangle each sample sees, its own ray meeting that triangle's plane.
"""
from __future__ import annotations

import numpy as np

from .limits import SUBPIXEL_ONE
from .passes import Mist
from .samples import sample_offsets

# Samples evaluated at once by mist_pass: bounds its float64 temporaries to some tens of MB
_MIST_BAND_SAMPLES = 1 << 20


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


def position_from_depth(depth: np.ndarray, camera) -> np.ndarray:
    """(H, W, 3) float32: each pixel centre's point of axial depth ``depth`` in world space,
    0 where depth is +inf (background, and pixels outside a render border)."""
    H, W = depth.shape
    x, y, orthographic = pixel_rays(camera.projection, W, H)
    d = depth.astype(np.float64)
    covered = np.isfinite(d)
    d = np.where(covered, d, 0.0)
    x, y = np.broadcast_to(x, (H, W)), np.broadcast_to(y, (H, W))
    # camera-space points: perspective d (x, y, -1); orthographic (x, y, -d)
    camera_space = np.stack((x * d, y * d, -d) if not orthographic else (x, y, -d), axis=-1)
    to_world = np.linalg.inv(camera.view)
    out = camera_space @ to_world[:3, :3].T + to_world[:3, 3]
    out[~covered] = 0.0
    return out.astype(np.float32)


def _camera_planes(corner_position: np.ndarray, camera, origin: np.ndarray) -> np.ndarray:
    """(T, 4) float64: each triangle's plane n . p = c in camera space, as (n, c). The corners
    are relative to ``origin`` (the camera centre: pipeline.prepare's frame)."""
    rotation = np.asarray(camera.view, np.float64)[:3, :3]
    offset = np.asarray(camera.view, np.float64)[:3, 3] + rotation @ np.asarray(origin, np.float64)
    corners = corner_position.reshape(-1, 3, 3).astype(np.float64) @ rotation.T + offset
    n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    return np.concatenate([n, np.einsum("ij,ij->i", n, corners[:, 0])[:, None]], axis=1)


def mist_pass(sample_triangle: np.ndarray, corner_position: np.ndarray, camera, origin,
              mist: Mist) -> np.ndarray:
    """(H, W) float32: Mist (module doc) from every sample's visible triangle (H, W, S), -1 for
    none, each sample's ray meeting its triangle's plane at the sample's own position."""
    H, W, S = sample_triangle.shape
    out = np.ones((H, W), np.float32)
    if not len(corner_position):
        return out
    planes = _camera_planes(corner_position, camera, origin)
    P = np.asarray(camera.projection, np.float64)
    orthographic = bool(np.allclose(P[3], (0, 0, 0, 1)))
    offsets = sample_offsets(S).astype(np.float64) / SUBPIXEL_ONE
    # camera-space x (per column and sample) and y (per row and sample) of each sample's ray
    # at z = -1 (w = 1 either way), solved from the projection as depth.pixel_rays does for the centres
    ndc_x = (np.arange(W)[:, None] + offsets[None, :, 0]) / W * 2 - 1
    ndc_y = (np.arange(H)[::-1, None] + offsets[None, :, 1]) / H * 2 - 1
    xs = (ndc_x + P[0, 2] - P[0, 3]) / P[0, 0]
    ys = (ndc_y + P[1, 2] - P[1, 3]) / P[1, 1]
    rows = max(1, _MIST_BAND_SAMPLES // (W * S))
    for r0 in range(0, H, rows):
        tri = sample_triangle[r0:r0 + rows]
        hit = tri >= 0
        n = planes[np.where(hit, tri, 0)]
        x, y = xs[None, :, :], ys[r0:r0 + rows, None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            if orthographic:   # the ray (x, y, 0) + t (0, 0, -1): Cycles' mist distance is t
                d = (n[..., 3] - n[..., 0] * x - n[..., 1] * y) / -n[..., 2]
            else:              # t (x, y, -1): t is the axial depth, t |(x, y, -1)| the distance
                d = n[..., 3] / (n[..., 0] * x + n[..., 1] * y - n[..., 2]) * np.sqrt(x * x + y * y + 1)
        clear = np.where(hit, 1.0 - mist.of_distance(d), 0.0)
        out[r0:r0 + rows] = np.clip(1.0 - clear.sum(axis=2) / S, 0.0, 1.0)
    return out

