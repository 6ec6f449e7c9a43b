"""Shared tools of the stability suite (test_stability.py) and the fuzzing (test_fuzz.py).

Expected coverage comes from rays, not from the renderer: every sample's ray
is intersected with the exact (float64) geometry. A sample whose ray, moved by
a small fraction of a pixel in x and in y, keeps the same answer is "surely"
inside or outside; only those are compared, so no expected value depends on
how an edge exactly through a sample is resolved.
"""
import numpy as np

import tessera
from tessera.aa import sample_offsets
from tessera.limits import SUBPIXEL_ONE

from analytic import rays


def sample_screen_points(width, height, samples):
    """Screen coordinates (sx, sy), y up, of every sample in frame order: (H, W, S) each."""
    r, c = np.mgrid[0:height, 0:width]
    off = sample_offsets(samples).astype(np.float64) / SUBPIXEL_ONE
    sx = c[..., None] + off[:, 0]
    sy = (height - 1 - r)[..., None] + off[:, 1]
    return sx, sy


def ray_triangles(origin, direction, tris):
    """Moller-Trumbore of rays (..., 3) against triangles (T, 3, 3), float64.

    Returns (t, hit), each (..., T): the ray parameter and whether the ray
    crosses the triangle's interior in front of its origin."""
    tris = np.asarray(tris, np.float64)
    o = np.asarray(origin, np.float64)[..., None, :]
    d = np.asarray(direction, np.float64)[..., None, :]
    e1, e2 = tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    p = np.cross(d, e2)
    det = (e1 * p).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = o - tris[:, 0]
        u = (s * p).sum(-1) * inv
        q = np.cross(s, e1)
        v = (d * q).sum(-1) * inv
        t = (e2 * q).sum(-1) * inv
    hit = (det != 0) & (u > 0) & (v > 0) & (u + v < 1) & (t > 0)
    return t, hit


def classify_samples(camera, width, height, samples, count_hits, eps=0.02):
    """(surely_inside, surely_outside), (H, W, S) booleans.

    ``count_hits(origin, direction)`` returns, per ray, whether it hits the
    shape; a sample is sure when its own ray and four rays moved by ``eps``
    pixels agree."""
    sx, sy = sample_screen_points(width, height, samples)
    votes = []
    for dx, dy in ((0, 0), (eps, 0), (-eps, 0), (0, eps), (0, -eps)):
        o, d = rays(camera, width, height, sx + dx, sy + dy)
        votes.append(count_hits(o, d))
    votes = np.stack(votes)
    return votes.all(axis=0), ~votes.any(axis=0)


def unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def rotation(rng):
    """A uniformly random 3x3 rotation (QR of a Gaussian matrix, signs fixed)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def convex_hull(points):
    """Triangles (M, 3) of the convex hull of points (N, 3) in general position,
    counter-clockwise seen from outside (incremental construction, float64)."""
    pts = np.asarray(points, np.float64)
    scale = np.abs(pts - pts.mean(axis=0)).max()
    eps = 1e-12 * scale ** 3 + 1e-300

    def signed_volume(a, b, c, p):
        return np.dot(np.cross(pts[b] - pts[a], pts[c] - pts[a]), pts[p] - pts[a])

    # a first tetrahedron of well-spread points
    i0 = 0
    i1 = int(np.argmax(np.linalg.norm(pts - pts[i0], axis=1)))
    line = pts[i1] - pts[i0]
    i2 = int(np.argmax(np.linalg.norm(np.cross(pts - pts[i0], line), axis=1)))
    normal = np.cross(pts[i1] - pts[i0], pts[i2] - pts[i0])
    i3 = int(np.argmax(np.abs((pts - pts[i0]) @ normal)))
    if signed_volume(i0, i1, i2, i3) > 0:       # i3 above the face (i0, i1, i2): flip it
        i1, i2 = i2, i1
    faces = [(i0, i1, i2), (i0, i3, i1), (i1, i3, i2), (i2, i3, i0)]
    for p in range(len(pts)):
        if p in (i0, i1, i2, i3):
            continue
        visible = [f for f in faces if signed_volume(*f, p) > eps]
        if not visible:
            continue
        edges = {(f[k], f[(k + 1) % 3]) for f in visible for k in range(3)}
        horizon = [(a, b) for a, b in edges if (b, a) not in edges]
        faces = [f for f in faces if f not in visible] + [(a, b, p) for a, b in horizon]
    return np.array(faces, np.int32)


def hull_planes(positions, triangles):
    """Outward unit normals (M, 3) and offsets (M,) of the faces: n . x <= c inside."""
    p = np.asarray(positions, np.float64)[triangles]
    n = unit(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]))
    return n, (n * p[:, 0]).sum(-1)


def ray_convex(origin, direction, normals, offsets):
    """Entry and exit ray parameters of rays (..., 3) through the convex solid
    n . x <= c; entry > exit means a miss."""
    o = np.asarray(origin, np.float64)[..., None, :]
    d = np.asarray(direction, np.float64)[..., None, :]
    nd = (normals * d).sum(-1)
    dist = offsets - (normals * o).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = dist / nd
    entering = nd < 0
    leaving = nd > 0
    t_in = np.where(entering, t, -np.inf).max(-1)
    t_out = np.where(leaving, t, np.inf).min(-1)
    # rays parallel to a face plane and outside it miss
    parallel_out = ((nd == 0) & (dist < 0)).any(-1)
    return np.where(parallel_out, np.inf, t_in), np.where(parallel_out, -np.inf, t_out)


def inverted_footprint(scene, settings):
    """Samples (H, W, S) covered by a triangle that snapping turned over.

    Setup snaps vertices to 1/256 pixel; a triangle thinner than that step (an
    edge-on sliver at a silhouette, a sub-pixel triangle) can come out of it
    with the opposite winding of its exact vertices. The snapped mesh then
    folds over itself there, and a closed mesh covers those samples twice more
    (4 times seen from outside, 3 from inside). Such a triangle's exact (unsnapped)
    signed area, in the kernel's counter-clockwise vertex order, is <= 0."""
    from tessera.pipeline import prepare
    from tessera.reference import rasterize
    from tessera.raster import ScreenTriangles

    p = prepare(scene, settings)
    t = p.tris
    s = t.screen.reshape(-1, 3, 2)
    area2 = ((s[:, 1, 0] - s[:, 0, 0]) * (s[:, 2, 1] - s[:, 0, 1])
             - (s[:, 1, 1] - s[:, 0, 1]) * (s[:, 2, 0] - s[:, 0, 0]))
    pick = np.nonzero(area2 <= 0)[0]
    W, H = settings.width, settings.height
    if not len(pick):
        return np.zeros((H, W, settings.samples), bool), 0
    sub = t.subset(pick)
    _, ids = rasterize(sub, W, H, sample_offsets(settings.samples).astype(np.int64))
    return (ids >= 0)[::-1], len(pick)     # the reference works y up; frames are top row first


# Clipped pieces of a triangle interpolate its original corners through float64
# barycentrics (ScreenTriangles.piece_bary): attributes are exact to a few units
# of 2^-52 of the corners' distance from the camera, 3 corners at most adding up.
# (With float32 barycentrics this was 2^-24: 6 cm on a floor 1000 km long.)
BARY_EPS = 3 * 2.0 ** -50


def check_passes(frame, near, far, what="", extent=0.0):
    """No NaN in any pass, colour finite and non-negative, depth in [near, far]
    (to float32 barycentrics of corners up to ``extent`` from the camera) or +inf."""
    assert np.isfinite(frame.color).all(), f"{what}: non-finite colour"
    assert (frame.color >= 0).all(), f"{what}: negative colour"
    for name in ("depth", "normal", "uv"):
        value = getattr(frame, name)
        if value is not None:
            assert not np.isnan(value).any(), f"{what}: NaN in the {name} pass"
    if frame.depth is not None:
        d = frame.depth[np.isfinite(frame.depth)]
        assert (frame.depth[~np.isfinite(frame.depth)] == np.inf).all(), f"{what}: -inf depth"
        if d.size:
            # float32 storage of a vertex exactly on a plane: a few ulps
            slack = (1e-5 * max(abs(near), abs(far)) if near <= 0 else 1e-5 * near) + BARY_EPS * extent
            assert d.min() >= near - slack and d.max() <= far * (1 + 1e-5) + BARY_EPS * extent, \
                f"{what}: depth {d.min()} .. {d.max()} outside [{near}, {far}]"
    if frame.normal is not None:
        length = np.linalg.norm(frame.normal, axis=-1)
        assert ((np.abs(length - 1) < 1e-5) | (length == 0)).all(), f"{what}: non-unit normal in the pass"


def camera_clip_range(camera):
    """(near, far) of a Camera's projection (perspective or orthographic)."""
    p = camera.projection
    a, b = p[2, 2], p[2, 3]
    if camera.orthographic:               # z_ndc = a z + b, -1 at z = -near, +1 at z = -far
        return (1 + b) / a, (b - 1) / a
    return b / (a - 1), b / (a + 1)       # z_ndc = (a z + b) / -z
