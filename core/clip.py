"""Clipping in homogeneous clip space, before the perspective divide.

Triangles are clipped against the near and far planes (so no vertex with
w <= 0 is ever divided by) and against a guard band in x and y, far outside
the viewport, which only exists to keep screen coordinates inside the fixed-
point range of the rasterizer. Inside the guard band, off-screen parts are
left to the bounding box; that keeps most triangles unclipped.

Each output triangle remembers which original triangle it came from and the
barycentric coordinates of its vertices in that triangle, so attributes are
always interpolated from the original corners (see interpolate.py).
"""
from __future__ import annotations

import numpy as np

from .limits import GUARD_BAND


def clip_planes(width: int, height: int) -> np.ndarray:
    """Plane vectors p with 'inside' meaning p . (x, y, z, w) >= 0."""
    # |x_ndc| <= gx puts the screen x in [-GUARD_BAND, width + GUARD_BAND]
    gx = 1.0 + 2.0 * GUARD_BAND / width
    gy = 1.0 + 2.0 * GUARD_BAND / height
    return np.array([
        (0.0, 0.0, 1.0, 1.0),    # near:  z >= -w
        (0.0, 0.0, -1.0, 1.0),   # far:   z <=  w
        (-1.0, 0.0, 0.0, gx),    # guard band right
        (1.0, 0.0, 0.0, gx),     # guard band left
        (0.0, -1.0, 0.0, gy),    # guard band top
        (0.0, 1.0, 0.0, gy),     # guard band bottom
    ])


def _lerp(a, b, t):
    return a + (b - a) * t[:, None]


def clip_against_plane(clip, bary, orig, plane):
    """Sutherland-Hodgman against one plane, vectorized over triangles.

    clip (T, 3, 4) float64, bary (T, 3, 3), orig (T,). A triangle with one
    vertex inside becomes one triangle, with two inside becomes two; the
    vertex order is rotated, never reflected, so the winding is kept.
    """
    d = clip @ plane
    inside = d >= 0
    count = inside.sum(axis=1)
    if (count == 3).all():
        return clip, bary, orig
    keep = count == 3
    out_clip, out_bary, out_orig = [clip[keep]], [bary[keep]], [orig[keep]]

    idx = np.arange(3)
    one = np.nonzero(count == 1)[0]
    if len(one):
        first = np.argmax(inside[one], axis=1)  # the inside vertex leads
        order = (first[:, None] + idx) % 3
        c = np.take_along_axis(clip[one], order[:, :, None], axis=1)
        b = np.take_along_axis(bary[one], order[:, :, None], axis=1)
        dd = np.take_along_axis(d[one], order, axis=1)
        t1 = dd[:, 0] / (dd[:, 0] - dd[:, 1])
        t2 = dd[:, 0] / (dd[:, 0] - dd[:, 2])
        out_clip.append(np.stack([c[:, 0], _lerp(c[:, 0], c[:, 1], t1), _lerp(c[:, 0], c[:, 2], t2)], axis=1))
        out_bary.append(np.stack([b[:, 0], _lerp(b[:, 0], b[:, 1], t1), _lerp(b[:, 0], b[:, 2], t2)], axis=1))
        out_orig.append(orig[one])

    two = np.nonzero(count == 2)[0]
    if len(two):
        first = np.argmin(inside[two], axis=1)  # the outside vertex leads
        order = (first[:, None] + idx) % 3
        c = np.take_along_axis(clip[two], order[:, :, None], axis=1)
        b = np.take_along_axis(bary[two], order[:, :, None], axis=1)
        dd = np.take_along_axis(d[two], order, axis=1)
        t1 = dd[:, 1] / (dd[:, 1] - dd[:, 0])   # on edge 1 -> 0, from the inside vertex 1
        t2 = dd[:, 2] / (dd[:, 2] - dd[:, 0])   # on edge 2 -> 0
        c_a, b_a = _lerp(c[:, 1], c[:, 0], t1), _lerp(b[:, 1], b[:, 0], t1)
        c_b, b_b = _lerp(c[:, 2], c[:, 0], t2), _lerp(b[:, 2], b[:, 0], t2)
        # polygon a, v1, v2, b (the order of the original winding)
        out_clip.append(np.stack([c_a, c[:, 1], c[:, 2]], axis=1))
        out_bary.append(np.stack([b_a, b[:, 1], b[:, 2]], axis=1))
        out_clip.append(np.stack([c_a, c[:, 2], c_b], axis=1))
        out_bary.append(np.stack([b_a, b[:, 2], b_b], axis=1))
        out_orig.extend([orig[two], orig[two]])

    return np.concatenate(out_clip), np.concatenate(out_bary), np.concatenate(out_orig)


def clip_triangles(clip, width, height):
    """Clip (T, 3, 4) triangles: returns (clip', bary', orig', cuts), cuts counting
    each time a triangle (or a piece of one) was cut by a plane.

    Only the triangles that cross a plane are clipped; when none do (the common
    case for a scene in front of the camera) bary' and orig' are None, meaning
    identity barycentrics and the original order. Pieces keep the order of
    their original triangles, so 'first submitted wins' still holds in the
    depth test."""
    planes = clip_planes(width, height)
    # The planes are axis-aligned in clip space: elementwise tests on x, y, z, w
    # are much cheaper than a general (3T x 4) by (4 x 6) product.
    x, y, z, w = clip[..., 0], clip[..., 1], clip[..., 2], clip[..., 3]
    gx, gy = planes[2, 3], planes[4, 3]
    outside = np.stack([(z + w < 0).any(axis=1), (w - z < 0).any(axis=1),
                        (gx * w - x < 0).any(axis=1), (x + gx * w < 0).any(axis=1),
                        (gy * w - y < 0).any(axis=1), (y + gy * w < 0).any(axis=1)], axis=1)
    crossing = outside.any(axis=1)
    count = int(crossing.sum())
    if count == 0:
        return clip, None, None, 0
    picked = np.nonzero(crossing)[0]
    sub = clip[picked]
    bary = np.broadcast_to(np.eye(3), (count, 3, 3)).copy()
    orig = picked.astype(np.int32)
    cuts = 0
    for k, plane in enumerate(planes):
        if outside[picked, k].any():
            cuts += int(((sub @ plane) < 0).any(axis=1).sum())
            sub, bary, orig = clip_against_plane(sub, bary, orig, plane)
    kept = np.nonzero(~crossing)[0]
    all_clip = np.concatenate([clip[kept], sub])
    all_bary = np.concatenate([np.broadcast_to(np.eye(3), (len(kept), 3, 3)), bary])
    all_orig = np.concatenate([kept.astype(np.int32), orig])
    order = np.argsort(all_orig, kind="stable")
    return all_clip[order], all_bary[order], all_orig[order], cuts
