"""Numerical stability on stiff and extreme inputs.

One test per case. Each docstring states the behaviour the renderer commits
to; docs/stability.md lists the same cases in a table with their results.
Run alone with ``pytest -m stability``. Cases already covered elsewhere (most
bad-number inputs in test_validation.py, the reference samplers' handling of
inf/NaN levels in test_texture.py, ...) are referenced there rather than
repeated here.

Expected values come from the formulas or from rays cast against the exact
geometry (stability_tools.py), never from the renderer itself.
"""
import os
import time
import tracemalloc

import numpy as np
import pytest

import tessera
from tessera import (Camera, Material, Mesh, PointLight, RenderSettings, Scene, SpotLight, SunLight,
                     Texture, look_at, orthographic, perspective)
from tessera.limits import COLOR_MAX, LIGHT_MIN_DISTANCE
from tessera.plan import Reason
from tessera.shapes import checker, cube, grid_plane, uv_sphere

from analytic import rays
from helpers import flat_mesh, pixel_camera, render_flat
from stability_tools import (camera_clip_range, check_passes, classify_samples, inverted_footprint,
                             ray_triangles, rotation, sample_screen_points, unit)

pytestmark = pytest.mark.stability

ALL_PASSES = ("depth", "normal", "uv", "coverage")
WHITE = [Material("white", kd=(1, 1, 1))]


def render(scene, **settings):
    settings.setdefault("width", 64)
    settings.setdefault("height", 64)
    return tessera.render(scene, RenderSettings(**settings))


def triangle_hits(tris):
    """count_hits for classify_samples: does a ray hit any of these (T, 3, 3) triangles?"""
    return lambda o, d: ray_triangles(o, d, tris)[1].any(axis=-1)


def axial_depth(camera, points):
    with np.errstate(invalid="ignore"):    # rays that miss carry t = inf
        return -(points @ camera.view[2, :3] + camera.view[2, 3])


def screen_points_inside(points_xy, tri, margin):
    """Which 2D points lie inside the 2D triangle by more than ``margin``, and which outside by more."""
    tri = np.asarray(tri, np.float64)
    if (tri[1, 0] - tri[0, 0]) * (tri[2, 1] - tri[0, 1]) - (tri[1, 1] - tri[0, 1]) * (tri[2, 0] - tri[0, 0]) < 0:
        tri = tri[[0, 2, 1]]
    dist = []
    for k in range(3):
        a, b = tri[k], tri[(k + 1) % 3]
        e = b - a
        dist.append(((points_xy[..., 1] - a[1]) * e[0] - (points_xy[..., 0] - a[0]) * e[1]) / np.hypot(*e))
    dist = np.stack(dist)
    return dist.min(axis=0) > margin, dist.min(axis=0) < -margin


# =============================================================================
# Geometry
# =============================================================================

def test_zero_area_after_snapping_draws_nothing_and_leaves_neighbours_alone():
    """Triangles with a positive area in floating point whose vertices snap (to
    1/256 px) onto one line or one point are dropped in setup, counted in the
    report ('zero-area after snapping'), and do not change a single sample of
    the triangles around them."""
    W = H = 32
    quad = [[(4.3, 4.3), (27.7, 4.3), (27.7, 27.7)], [(4.3, 4.3), (27.7, 27.7), (4.3, 27.7)]]
    slivers = [[(5.001, 5.001), (20.0, 20.0), (12.5, 12.5001)],        # collinear once snapped
               [(8.0, 8.0), (8.001, 8.0), (8.0, 8.001)],               # one point once snapped
               [(3.3, 9.1), (3.301, 20.0), (3.3, 30.0)]]               # a vertical line once snapped
    for tri in slivers:   # not degenerate before snapping
        (x0, y0), (x1, y1), (x2, y2) = np.array(tri, np.float32).astype(np.float64)
        assert (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0) != 0
    alone = render_flat([flat_mesh(quad)], W, H, aa="MSAA", aa_samples=16, passes=ALL_PASSES)
    both = render_flat([flat_mesh(slivers, name="slivers"), flat_mesh(quad)], W, H, aa="MSAA",
                       aa_samples=16, passes=ALL_PASSES)
    assert both.report.plan.facts("setup")["degenerate"] == 3
    for name in ("color", "coverage", "depth", "normal", "uv"):
        assert np.array_equal(getattr(both, name), getattr(alone, name)), name


def test_collinear_before_snapping_but_not_after_interpolates_finite_values():
    """A triangle whose exact vertices are collinear (zero area in double) but
    whose snapped vertices are not covers samples; its attributes are then
    interpolated on the snapped triangle: every pass is finite and the colour
    is the material's (was: NaN depth and uv, a black pixel)."""
    W = H = 32
    cam = pixel_camera(W, H)
    settings = RenderSettings(W, H, passes=ALL_PASSES, lighting="UNLIT")
    from tessera.pipeline import prepare
    found = 0
    for y0 in 10.49 + np.arange(20) / 1024:
        for slope in (1 / 1024, 5 / 2048):
            tri = [(2.0, y0), (14.0, y0 + 12 * slope), (26.0, y0 + 24 * slope)]
            mesh = Mesh(np.array([(x, y, 0) for x, y in tri], np.float32), [[0, 1, 2]],
                        uvs=[[(0, 0), (1, 0), (0, 1)]])
            scene = Scene([mesh], [Material("m", kd=(0.3, 0.6, 0.9))], [], cam)
            p = prepare(scene, settings)
            if not len(p.tris):
                continue
            s = p.tris.screen[0].reshape(3, 2)
            if (s[1, 0] - s[0, 0]) * (s[2, 1] - s[0, 1]) - (s[1, 1] - s[0, 1]) * (s[2, 0] - s[0, 0]) != 0:
                continue
            frame = tessera.render(scene, settings)
            covered = frame.coverage[..., 0] > 0
            if not covered.any():
                continue
            found += 1
            check_passes(frame, 1.0, 100.0, f"y0={y0}")
            assert np.allclose(frame.color[covered], [0.3, 0.6, 0.9, 1.0])
            assert np.allclose(frame.depth[covered], 10.0)
            assert ((frame.uv[covered] >= 0) & (frame.uv[covered] <= 1)).all()
    assert found >= 2      # the case exists: exactly collinear in double, a sample in the snapped triangle


def test_slivers_with_aspect_1e6_tile_the_screen_exactly_once():
    """A fan whose rim alternates gaps of 1e-4 px and of 0.5-3 px (triangles
    110 px long and 1e-4 px wide: aspect ~1e6) covers every sample inside the
    fan exactly once and nothing outside it, with and without MSAA; the
    slivers either vanish in snapping or keep a 1/256 px width, never a gap."""
    rng = np.random.default_rng(7)
    W = H = 64
    gaps = np.where(np.arange(300) % 2 == 0, 1e-4, rng.uniform(0.5, 3.0, 300))
    rim_y = -40.0 + np.concatenate([[0.0], np.cumsum(gaps)])
    rim_y = rim_y[rim_y < H + 40]
    apex = np.array([-20.0, 30.0])
    rim = np.stack([np.full_like(rim_y, 90.0), rim_y], axis=1)
    fan = np.stack([np.broadcast_to(apex, (len(rim) - 1, 2)), rim[:-1], rim[1:]], axis=1)
    sizes = np.linalg.norm(fan[:, 1] - fan[:, 0], axis=1)
    widths = np.abs(np.diff(rim_y))
    assert (sizes / widths).max() > 1e6
    hull = [apex, rim[0], rim[-1]]
    for aa, n in (("NONE", 1), ("MSAA", 16)):
        frame = render_flat([flat_mesh(fan)], W, H, aa=aa, aa_samples=n, passes=ALL_PASSES)
        sx, sy = sample_screen_points(W, H, n)
        inside, outside = screen_points_inside(np.stack([sx, sy], -1), hull, 0.02)
        assert frame.coverage.max() == 1
        assert (frame.coverage[inside] == 1).all() and (frame.coverage[outside] == 0).all()
        check_passes(frame, 1.0, 100.0)


def test_edge_on_slivers_never_extrapolate_their_attributes():
    """Triangles seen almost edge-on (their plane passes 1e-5 to 1e-2 from the eye)
    become slivers far thinner than the 1/256 px snap. A sample inside the
    snapped triangle can lie outside the exact one; its attributes are those
    of the nearest point of the exact triangle: the depth pass stays inside
    the triangle's depth range and uv inside its uv triangle (was: depths
    below zero and uv extrapolated by up to 2.5)."""
    rng = np.random.default_rng(3)
    W = H = 32
    cam = Camera(look_at((0, 0, 0), (0, 0, -1), (0, 1, 0)), perspective(1.0, 1, 0.1, 100))
    uvs = [[(0, 0), (1, 0), (0, 1)]]
    drawn = 0
    for _ in range(400):
        n = unit(rng.normal(size=3))
        pts = np.array([(rng.uniform(-2, 2), rng.uniform(-2, 2), -rng.uniform(1, 50)) for _ in range(3)])
        pts -= (pts @ n)[:, None] * n                  # a plane through the eye ...
        pts += n * rng.normal(size=(3, 1)) * 10 ** rng.uniform(-5, -2)   # ... give or take 1e-5 .. 1e-2
        pts = pts.astype(np.float32)
        frame = tessera.render(Scene([Mesh(pts, [[0, 1, 2]], uvs=uvs)], WHITE, [], cam),
                               RenderSettings(W, H, aa="MSAA", aa_samples=16, passes=("depth", "uv")))
        hit = np.isfinite(frame.depth)
        if not hit.any():
            continue
        drawn += 1
        depth = -pts[:, 2].astype(np.float64)
        d = frame.depth[hit]
        assert d.min() >= depth.min() * (1 - 1e-5) and d.max() <= depth.max() * (1 + 1e-5)
        uv = frame.uv[hit]
        assert uv.min() >= -1e-6 and uv.sum(axis=1).max() <= 1 + 1e-6
    assert drawn > 10


def test_triangles_with_huge_bounding_boxes():
    """Vertices 1e7 px off screen (past the guard band, so clipped in
    homogeneous space): a quad of two such triangles covers every sample
    exactly once; a 2-px-wide diagonal band 8e6 px long covers exactly the
    samples inside it, walking each row only over its span; a floor plane
    whose vertices are 1e6 units away (behind the camera too) gets the
    analytic depth at every pixel, to float32's precision (1e-6 relative)."""
    W, H = 64, 48
    big = 1e7
    quad = [[(-big, -big), (big, -big), (big, big)], [(-big, -big), (big, big), (-big, big)]]
    frame = render_flat([flat_mesh(quad)], W, H, aa="MSAA", aa_samples=16, passes=("coverage",))
    assert (frame.coverage == 1).all()

    big = 4e6    # float32 holds multiples of 0.25 there: the band's edges stay off the pixel centres
    band = [[(-big, -big + 1.25), (big, big - 0.75), (big, big + 1.25)],     # y - x from 0.25 to 2.25 on screen
            [(-big, -big + 1.25), (big, big + 1.25), (-big, -big + 3.25)]]
    frame = render_flat([flat_mesh(band)], W, H, passes=("coverage",))
    sx, sy = sample_screen_points(W, H, 1)
    pts = np.stack([sx, sy], -1)
    inside = np.zeros((H, W, 1), bool)
    outside = np.ones((H, W, 1), bool)
    for tri in band:
        i, o = screen_points_inside(pts, np.float32(tri), 0.01)   # the mesh holds float32 vertices
        inside |= i
        outside &= o
    assert frame.coverage.max() == 1 and inside.sum() > 50
    assert (frame.coverage[inside] == 1).all() and (frame.coverage[outside] == 0).all()
    # a thin band never walks its whole bounding box (the frame)
    assert frame.report.counters["samples_tested"] < 10 * inside.sum()

    cam = Camera(look_at((0, 0, 1), (0, 10, 0.5)), perspective(np.radians(60), W / H, 0.05, 1e7))
    floor = Mesh(np.array([(-1e6, -1e6, 0), (1e6, -1e6, 0), (0, 1e6, 0)], np.float32), [[0, 1, 2]])
    frame = tessera.render(Scene([floor], WHITE, [], cam), RenderSettings(W, H, passes=("depth",)))
    o, d = rays(cam, W, H, *sample_screen_points(W, H, 1))
    o, d = o[..., 0, :], d[..., 0, :]
    t = -o[..., 2] / np.where(d[..., 2] < 0, d[..., 2], np.nan)
    ground = np.isfinite(t) & (t > 0)
    expect = axial_depth(cam, o + t[..., None] * d)
    assert np.isfinite(frame.depth[ground]).all() and np.isinf(frame.depth[~ground & ~np.isnan(t)]).all()
    # Clipped pieces interpolate the original corners through float64 barycentrics: the depth
    # is right to float32's precision at any size (measured 7e-8 relative; with the float32
    # barycentrics used before, 9e-3 relative for this floor 1e6 across).
    err = np.abs(frame.depth[ground] - expect[ground]) / expect[ground]
    assert err.max() <= 1e-6, err.max()


def test_sub_pixel_triangles_are_watertight_and_hit_only_their_samples():
    """A grid of 0.1-px triangles (80,000 of them) covers every sample inside
    the grid exactly once and none outside; isolated triangles smaller than a
    pixel cover exactly the samples inside them (beyond 0.01 px of an edge),
    with finite passes."""
    W = H = 40
    x = np.linspace(10.33, 30.71, 201)
    y = np.linspace(10.27, 30.59, 201)
    X, Y = np.meshgrid(x, y)
    a, b = np.stack([X[:-1, :-1], Y[:-1, :-1]], -1), np.stack([X[:-1, 1:], Y[:-1, 1:]], -1)
    c, d = np.stack([X[1:, 1:], Y[1:, 1:]], -1), np.stack([X[1:, :-1], Y[1:, :-1]], -1)
    grid = np.concatenate([np.stack([a, b, c], -2).reshape(-1, 3, 2), np.stack([a, c, d], -2).reshape(-1, 3, 2)])
    for aa, n in (("NONE", 1), ("MSAA", 16)):
        frame = render_flat([flat_mesh(grid)], W, H, aa=aa, aa_samples=n, passes=ALL_PASSES)
        sx, sy = sample_screen_points(W, H, n)
        m = 0.01
        inside = (sx > x[0] + m) & (sx < x[-1] - m) & (sy > y[0] + m) & (sy < y[-1] - m)
        outside = (sx < x[0] - m) | (sx > x[-1] + m) | (sy < y[0] - m) | (sy > y[-1] + m)
        assert (frame.coverage[inside] == 1).all() and (frame.coverage[outside] == 0).all()
        check_passes(frame, 1.0, 100.0)

    rng = np.random.default_rng(11)
    centres = np.stack(np.meshgrid(np.arange(2, 38, 3.0), np.arange(2, 38, 3.0)), -1).reshape(-1, 2)
    tiny = centres[:, None] + rng.uniform(-0.3, 0.3, (len(centres), 3, 2)) + rng.uniform(0, 1, (len(centres), 1, 2))
    frame = render_flat([flat_mesh(tiny)], W, H, aa="MSAA", aa_samples=16, passes=ALL_PASSES)
    pts = np.stack(sample_screen_points(W, H, 16), -1)
    inside = np.zeros((H, W, 16), bool)
    outside = np.ones((H, W, 16), bool)
    for tri in tiny:
        i, o = screen_points_inside(pts, tri, 0.01)
        inside |= i
        outside &= o
    assert inside.sum() > 20
    assert frame.coverage.max() == 1
    assert (frame.coverage[inside] == 1).all() and (frame.coverage[outside] == 0).all()
    check_passes(frame, 1.0, 100.0)


def _camera_at_origin(W, H, near=0.5, far=100.0):
    return Camera(look_at((0, 0, 0), (0, 0, -1), (0, 1, 0)), perspective(np.radians(70), W / H, near, far))


def _check_against_rays(frame, cam, tris, W, H, samples=1, near=None, hits=None):
    """Coverage 1 where every perturbed ray hits the exact triangles (in front
    of the near plane), 0 where none does; depth the axial depth of the hit."""
    near = camera_clip_range(cam)[0] if near is None else near

    def triangle_hits(o, d):
        t, hit = ray_triangles(o, d, tris)
        depth = axial_depth(cam, o[..., None, :] + t[..., None] * d[..., None, :])
        return (hit & (depth > near)).any(axis=-1)

    hits = hits or triangle_hits

    inside, outside = classify_samples(cam, W, H, samples, hits)
    assert (frame.coverage[inside] == 1).all() and (frame.coverage[outside] == 0).all()
    assert frame.coverage.max() <= 1
    if frame.depth is not None and samples == 1:
        o, d = rays(cam, W, H, *sample_screen_points(W, H, 1))
        t, hit = ray_triangles(o, d, tris)
        t = np.where(hit, t, np.inf).min(axis=-1)
        expect = axial_depth(cam, o + t[..., None] * d)[..., 0]
        sure = inside[..., 0]
        np.testing.assert_allclose(frame.depth[sure], expect[sure], rtol=1e-5)
    return inside.sum()


def test_triangle_entirely_behind_the_camera_draws_nothing():
    """Every vertex with w < 0: the triangle is clipped away whole (a naive
    divide would mirror it onto the screen)."""
    W = H = 32
    cam = _camera_at_origin(W, H)
    tri = np.array([(-1, -1, 2), (1, -1, 2), (0, 1, 3)], np.float32)
    frame = tessera.render(Scene([Mesh(tri, [[0, 1, 2]])], WHITE, [], cam), RenderSettings(W, H, passes=ALL_PASSES))
    assert (frame.coverage == 0).all() and (frame.color[..., 3] == 0).all()


def test_vertices_behind_the_camera_are_clipped_not_wrapped():
    """Two vertices behind the camera (w < 0), one in front: the part in
    front of the near plane covers exactly the samples whose rays hit the
    triangle there, once each, with the ray's depth."""
    W, H = 64, 48
    cam = _camera_at_origin(W, H)
    tri = np.array([(-3, -1, 4), (3, -1.5, 4), (0.3, 0.4, -5)], np.float32)
    for aa, n in (("NONE", 1), ("MSAA", 4)):
        frame = tessera.render(Scene([Mesh(tri, [[0, 1, 2]])], WHITE, [], cam),
                               RenderSettings(W, H, aa=aa, aa_samples=n, passes=ALL_PASSES))
        assert _check_against_rays(frame, cam, tri[None].astype(np.float64), W, H, n) > 200
        check_passes(frame, 0.5, 100.0)


def test_vertex_exactly_on_the_near_plane():
    """A vertex at w = near (z = -near in camera space): kept (or clipped by
    nothing), its depth is near, every pass finite, coverage as the rays say."""
    W = H = 48
    near = 0.5
    cam = _camera_at_origin(W, H, near=near)
    tri = np.array([(0.05, 0.02, -near), (-2, -1.5, -3), (2, -1, -4)], np.float32)
    frame = tessera.render(Scene([Mesh(tri, [[0, 1, 2]])], WHITE, [], cam), RenderSettings(W, H, passes=ALL_PASSES))
    assert _check_against_rays(frame, cam, tri[None].astype(np.float64), W, H, near=near * (1 - 1e-9)) > 200
    check_passes(frame, near, 100.0)
    assert frame.depth[np.isfinite(frame.depth)].min() < 0.6


def test_triangle_crossing_the_near_plane():
    """A triangle that crosses the near plane in front of the camera: only the
    part beyond the near plane is drawn, depth >= near everywhere."""
    W = H = 48
    near = 1.0
    cam = _camera_at_origin(W, H, near=near)
    tri = np.array([(-0.5, -0.4, -0.3), (0.6, -0.3, -0.2), (0.1, 0.5, -6)], np.float32)
    frame = tessera.render(Scene([Mesh(tri, [[0, 1, 2]])], WHITE, [], cam), RenderSettings(W, H, passes=ALL_PASSES))
    assert frame.report.plan.reason("clip") is Reason.TRIANGLES_CROSS
    assert _check_against_rays(frame, cam, tri[None].astype(np.float64), W, H) > 100
    check_passes(frame, near, 100.0)


def test_camera_inside_a_closed_box():
    """The camera inside a closed box (a light inside too): every sample is
    covered exactly once, every pixel is opaque and lit (two-sided lighting
    turns the inward-seen faces towards the light), no pass has a NaN."""
    W, H = 48, 40
    p, t = cube(2.0)
    cam = Camera(look_at((0.1, -0.2, 0.05), (0.7, 0.4, -0.3)), perspective(np.radians(100), W / H, 0.01, 10))
    scene = Scene([Mesh(p, t, name="box")], [Material("wall", kd=(0.8, 0.7, 0.6), ks=(0.2, 0.2, 0.2))],
                  [PointLight((-0.2, 0.3, 0.4), 2.0)], cam, ambient=0.01)
    for aa, n in (("NONE", 1), ("MSAA", 4)):
        frame = tessera.render(scene, RenderSettings(W, H, aa=aa, aa_samples=n, passes=ALL_PASSES))
        assert (frame.coverage == 1).all()
        assert (frame.color[..., 3] == 1).all()
        assert (frame.color[..., 0] > 0.8 * 0.01 * 1.01).all()
        check_passes(frame, 0.01, 10)


def _offset_scene(offset, scale=1.0):
    """A textured floor, a smooth sphere and a cube, a point and a spot light:
    everything scaled by ``scale`` and moved by ``offset`` (in the mesh matrices,
    float64, not in the float32 positions)."""
    offset = np.asarray(offset, np.float64)
    m = lambda x, y, z: np.array([[scale, 0, 0, offset[0] + x * scale], [0, scale, 0, offset[1] + y * scale],  # noqa: E731
                                  [0, 0, scale, offset[2] + z * scale], [0, 0, 0, 1]])
    fp, ft, fuv = grid_plane(8.0, 4, uv_repeat=4.0)
    sp, st, _ = uv_sphere(32, 16)
    cp, ct = cube(1.0)
    tex = Texture.from_array(checker(64, 8), colorspace="linear")
    meshes = [Mesh(fp, ft, uvs=fuv, matrix=m(0, 0, 0)),
              Mesh(sp, st, matrix=m(-0.8, 0.2, 1.0), material_indices=np.ones(len(st))),
              Mesh(cp, ct, matrix=m(1.2, 0.5, 0.5), material_indices=np.full(len(ct), 2))]
    mats = [Material("floor", kd=tex), Material("ball", kd=(0.8, 0.2, 0.1), ks=(0.5, 0.5, 0.5), shininess=40),
            Material("box", kd=(0.2, 0.4, 0.8))]
    s2 = scale * scale
    lights = [PointLight(offset + np.array([2.0, -3, 4]) * scale, 30 * s2),
              SpotLight(offset + np.array([-1.0, 2, 3]) * scale, (0.2, -0.5, -1), 20 * s2, np.radians(60))]
    eye, target = offset + np.array([0.5, -5, 2.5]) * scale, offset + np.array([0, 0, 0.6]) * scale
    near, far = 0.1 * scale, 100 * scale
    cam = Camera(look_at(eye, target), perspective(np.radians(50), 4 / 3, near, far))
    return Scene(meshes, mats, lights, cam, ambient=0.05)


def _compare_frames(a, b, depth_scale=1.0):
    """(fraction of pixels whose coverage differs, largest colour difference elsewhere,
    largest relative depth difference)."""
    same = (a.coverage == b.coverage).all(axis=-1)
    colour = np.abs(a.color - b.color)[same].max()
    both = np.isfinite(a.depth) & np.isfinite(b.depth) & same
    assert (np.isfinite(a.depth) == np.isfinite(b.depth))[same].all()
    depth_err = np.abs(a.depth[both] * depth_scale - b.depth[both]) / b.depth[both]
    return 1 - same.mean(), colour, depth_err.max()


def test_a_world_at_1e7_renders_as_at_the_origin():
    """Camera, meshes and lights 1e7 units from the origin (the offset in the
    mesh matrices, float64): positions reach the kernel relative to the
    camera, so the image is the image at the origin: coverage the same
    (at most 0.1% of pixels may differ, a sample within rounding of an edge;
    measured: none), colour within 1e-5 (measured 1.2e-7), depth within 1e-6
    relative (measured 1.0e-7)."""
    W, H = 96, 72
    settings = dict(width=W, height=H, aa="MSAA", aa_samples=4, passes=ALL_PASSES)
    here = render(_offset_scene((0, 0, 0)), **settings)
    far = render(_offset_scene((1e7, -1e7, 1e7)), **settings)
    check_passes(far, 0.1, 100)
    differ, colour, depth_err = _compare_frames(far, here)
    assert differ < 1e-3 and colour < 1e-5 and depth_err < 1e-6, (differ, colour, depth_err)


def test_meshes_of_1e_minus_7_units_render_as_at_unit_scale():
    """Everything scaled by 1e-7 (positions, camera, clip range 1e-8 .. 1e-5;
    lit by a sun): the same image as at unit scale, coverage the same (0.1% of
    pixels allowed, measured: none), colour within 1e-5 (measured 8e-7),
    depth scaled by 1e-7 within 1e-6 relative (measured 1.2e-7). (Point lights
    closer than LIGHT_MIN_DISTANCE = 1e-4 units are bounded by it, absolutely,
    not relative to the scene; at this scale every point light would be, so
    the scene is lit by a sun instead.)"""
    W, H = 96, 72
    settings = dict(width=W, height=H, aa="MSAA", aa_samples=4, passes=ALL_PASSES)
    scenes = []
    for s in (1.0, 1e-7):
        scene = _offset_scene((0, 0, 0), scale=s)
        scene.lights = [SunLight((-0.3, 0.5, -1.0), 2.0)]
        scenes.append(render(scene, **settings))
    unit_frame, tiny = scenes
    check_passes(tiny, 1e-8, 1e-5)
    differ, colour, depth_err = _compare_frames(tiny, unit_frame, depth_scale=1e7)
    assert differ < 1e-3 and colour < 1e-5 and depth_err < 1e-6, (differ, colour, depth_err)


@pytest.mark.parametrize("distance", [1e-3, 1e-1, 10.0, 1e3, 5e4, 9e4])
def test_clip_range_1e_minus_4_to_1e5_keeps_surfaces_in_order(distance):
    """Near 1e-4, far 1e5: two squares 1e-6 of their distance apart (16
    float32 steps; 3e-7 still works), anywhere from 1e-3 to 9e4, keep their
    order (reversed-Z float keys), whichever is submitted first, and the depth
    pass reads each one's distance to 3e-7."""
    W = H = 32
    cam = Camera(look_at((0, 0, 0), (0, 0, -1), (0, 1, 0)), perspective(np.radians(30), 1, 1e-4, 1e5))

    def square(z, half, material):
        p = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
        return Mesh(p, [[0, 1, 2], [0, 2, 3]], material_indices=[material, material])

    back, front = square(-distance * (1 + 1e-6), distance * 0.2, 0), square(-distance, distance * 0.1, 1)
    mats = [Material("red", kd=(1, 0, 0)), Material("green", kd=(0, 1, 0))]
    for order in ([back, front], [front, back]):
        frame = tessera.render(Scene(order, mats, [], cam), RenderSettings(W, H, lighting="UNLIT", passes=("depth",)))
        assert (frame.color[12:20, 12:20, 1] == 1).all() and (frame.color[12:20, 12:20, 0] == 0).all()
        assert frame.color[16, 5, 0] == 1
        np.testing.assert_allclose(frame.depth[16, 16], distance, rtol=3e-7)
        np.testing.assert_allclose(frame.depth[16, 5], distance * (1 + 1e-6), rtol=3e-7)


def _coplanar_settings(threads, aa="MSAA"):
    return RenderSettings(48, 48, aa=aa, aa_samples=4, lighting="UNLIT", threads=threads, passes=("depth",))


def test_coplanar_faces_parallel_to_the_screen_first_submitted_wins():
    """Overlapping coplanar faces whose depth is constant (parallel to the
    image plane, perspective or orthographic) tie exactly: the first submitted
    keeps every sample, whichever mesh order, run after run, for 1, 2 or 3
    threads."""
    mats = [Material("red", kd=(1, 0, 0)), Material("green", kd=(0, 1, 0))]
    a = Mesh(np.array([(-1, -1, 0), (1, -0.8, 0), (0.2, 1, 0)], np.float32), [[0, 1, 2]], material_indices=[0])
    b = Mesh(np.array([(-0.9, 0.9, 0), (-0.7, -1, 0), (1, 0.3, 0)], np.float32), [[0, 1, 2]], material_indices=[1])
    cams = [Camera(look_at((0, 0, 3), (0, 0, 0), (0, 1, 0)), perspective(0.9, 1, 0.1, 10)),
            Camera(look_at((0, 0, 3), (0, 0, 0), (0, 1, 0)), orthographic(1.2, 1.2, 0.1, 10))]
    for cam in cams:
        for first, second, colour in ((a, b, 0), (b, a, 1)):
            frames = [tessera.render(Scene([first, second], mats, [], cam), _coplanar_settings(th))
                      for th in (1, 2, 3, 2)]
            for f in frames[1:]:
                assert np.array_equal(f.color, frames[0].color)
            c = frames[0].color
            full = c[..., 3] == 1
            owner = c[..., colour] == 1
            other = c[..., 1 - colour] > 0
            # where the first covers every sample, only the first shows
            first_only = tessera.render(Scene([first], mats, [], cam), _coplanar_settings(1)).color[..., 3] == 1
            assert (first_only & full).sum() > 300
            assert (owner[first_only & full]).all() and not (other[first_only & full]).any()


def test_duplicated_tilted_faces_first_submitted_wins():
    """The same tilted triangle submitted twice (duplicated geometry, another
    material): its depth keys are computed from the same numbers, so they tie
    and the first submitted keeps every sample."""
    mats = [Material("red", kd=(1, 0, 0)), Material("green", kd=(0, 1, 0))]
    tri = np.array([(-1.3, -1, -0.7), (1.2, -0.9, 0.4), (0.1, 1.1, -0.2)], np.float32)
    cam = Camera(look_at((0.4, -0.3, 3), (0, 0, 0)), perspective(0.9, 1, 0.1, 10))
    for first in (0, 1):
        meshes = [Mesh(tri, [[0, 1, 2]], material_indices=[first]), Mesh(tri, [[0, 1, 2]], material_indices=[1 - first])]
        for threads in (1, 2):
            c = tessera.render(Scene(meshes, mats, [], cam), _coplanar_settings(threads)).color
            covered = c[..., 3] > 0
            assert covered.sum() > 300
            assert (c[covered, first] > 0).all() and (c[covered, 1 - first] == 0).all()


def test_tilted_coplanar_faces_are_deterministic():
    """Overlapping coplanar faces on a tilted plane, with different vertices
    (one quad split along either diagonal): their keys differ in the last bit
    where they differ at all, so which one shows can vary per sample (z-fighting,
    as in every depth-buffered renderer); it is the same on every run and for
    any thread count."""
    mats = [Material("red", kd=(1, 0, 0)), Material("green", kd=(0, 1, 0))]
    q = np.array([(-1, -1, -0.5), (1, -1, 0.3), (1, 1, 0.8), (-1, 1, 0.0)], np.float64)
    q[3, 2] = q[0, 2] + q[2, 2] - q[1, 2]          # planar
    a = Mesh(q.astype(np.float32), [[0, 1, 2], [0, 2, 3]], material_indices=[0, 0])
    b = Mesh(q.astype(np.float32), [[0, 1, 3], [1, 2, 3]], material_indices=[1, 1])
    cam = Camera(look_at((0.4, -2.3, 2.5), (0, 0, 0)), perspective(0.9, 1, 0.1, 10))
    scene = Scene([a, b], mats, [], cam)
    frames = [tessera.render(scene, _coplanar_settings(th)) for th in (1, 2, 1, 2, 3)]
    for f in frames[1:]:
        assert np.array_equal(f.color, frames[0].color) and np.array_equal(f.depth, frames[0].depth)


@pytest.mark.parametrize("shading", ["FLAT", "GOURAUD", "PHONG"])
def test_rotating_a_triangles_vertex_order_changes_nothing(shading):
    """Rotating the corners of every triangle (positions, normals, uvs and
    colours with them) changes no bit of any pass, with MSAA, textures and a
    light: coverage is exact integer arithmetic with a rotation-invariant fill
    rule, and the shading sums run in double before float32 output (flat
    shading's face centroid is summed in float64 for this: a float32 mean
    differed in its last bit)."""
    rng = np.random.default_rng(21)
    n = 400
    pos = rng.uniform(-1.5, 1.5, (n * 3, 3)).astype(np.float32)
    tris = np.arange(n * 3, dtype=np.int32).reshape(n, 3)
    normals = unit(rng.normal(size=(n, 3, 3))).astype(np.float32)
    uvs = rng.uniform(-2, 3, (n, 3, 2)).astype(np.float32)
    colors = rng.uniform(0, 1, (n, 3, 3)).astype(np.float32)
    tex = Texture.from_array(checker(32, 4), colorspace="linear")
    mats = [Material("m", kd=tex, ks=(0.4, 0.4, 0.4), shininess=20)]
    cam = Camera(look_at((0.5, -4, 1.5), (0, 0, 0)), perspective(0.9, 1, 0.1, 20))
    lights = [PointLight((1, -2, 2), 8.0)]
    frames = []
    for k in range(3):
        order = np.roll(np.arange(3), -k)
        mesh = Mesh(pos, tris[:, order], normals=normals[:, order], uvs=uvs[:, order], colors=colors[:, order])
        frames.append(tessera.render(Scene([mesh], mats, lights, cam, ambient=0.05),
                                     RenderSettings(64, 64, shading=shading, aa="MSAA", aa_samples=4,
                                                    passes=ALL_PASSES)))
    for f in frames[1:]:
        for name in ("color",) + ALL_PASSES:
            assert np.array_equal(getattr(f, name), getattr(frames[0], name)), name


# =============================================================================
# Bad numbers (constructors' checks: test_validation.py)
# =============================================================================

def _tri_scene(mesh, **kw):
    cam = Camera(look_at((0, 0, 5), (0, 0, 0), (0, 1, 0)), perspective(1.0, 1, 0.1, 100))
    return Scene([mesh], kw.pop("materials", WHITE), kw.pop("lights", []), cam, **kw)


TRI = np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0]], np.float32)


@pytest.mark.filterwarnings("ignore:overflow encountered in det")   # the Mesh constructor's singularity check
@pytest.mark.parametrize("positions, scale", [(TRI * np.float32(1e10), 1e30),     # 1e40: beyond float32
                                              (TRI * np.float32(1e30), 1e300),    # 1e330: beyond float64
                                              (TRI * np.float32(3e38), -1e300)])
def test_finite_positions_whose_transform_overflows_are_rejected(positions, scale):
    """Finite positions times a finite matrix can leave float32 (what the
    kernels read) or even float64: the render stops with a ValueError naming
    the mesh and the vertex, before anything is drawn (was: NaN depth, or an
    empty image without a word)."""
    mesh = Mesh(positions, [[0, 1, 2]], name="huge", matrix=np.diag([scale, scale, scale, 1.0]))
    with pytest.raises(ValueError, match=r"mesh 'huge': vertex 0 .*float32"):
        render(_tri_scene(mesh), width=16, height=16)


def test_geometry_beyond_float32_from_the_camera_is_rejected():
    """Camera-relative positions are float32: a mesh 1e39 units from the camera
    (each finite in float64) is refused with a ValueError naming the mesh."""
    cam = Camera(np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -1e39], [0, 0, 0, 1]]),
                 perspective(1.0, 1, 0.1, 100))
    with pytest.raises(ValueError, match=r"mesh 'far'.*float32"):
        tessera.render(Scene([Mesh(TRI, [[0, 1, 2]], name="far")], WHITE, [], cam), RenderSettings(8, 8))


def test_projection_that_overflows_clip_coordinates_is_rejected():
    """A projection with entries near 1e300 can overflow the clip coordinates
    of finite positions: a ValueError, not a silent empty frame."""
    p = perspective(1.0, 1, 0.1, 100)
    p[0, 0] = 1e300
    cam = Camera(look_at((0, 0, 5), (0, 0, 0), (0, 1, 0)), p)
    mesh = Mesh(TRI * np.float32(1e10), [[0, 1, 2]], name="wide")
    with pytest.raises(ValueError, match=r"mesh 'wide'.*clip"):
        tessera.render(Scene([mesh], WHITE, [], cam), RenderSettings(8, 8))


def test_light_intensity_times_colour_beyond_float32_is_clamped():
    """Intensity 3e38 times colour 3e38 is finite in the inputs but not in
    float32: the product is clamped to float32's maximum (3.4e38) per channel
    when packed, so a lit surface gets a huge finite value (saturating the
    colour clamp near the light) and an unlit one keeps its ambient term
    (was: inf * 0 = NaN, shown as black)."""
    for shading in ("PHONG", "GOURAUD", "FLAT"):
        lit = _tri_scene(Mesh(TRI, [[0, 1, 2]]), lights=[PointLight((0, 0, 0.1), 3e38, color=(3e38, 1, 1))],
                         ambient=0.1)
        c = render(lit, width=16, height=16, shading=shading).color
        covered = c[..., 3] == 1
        assert np.isfinite(c).all() and (c[covered, :3] > 1e37).all()
        assert (c[covered, 0] >= c[covered, 1]).all()
        if shading != "GOURAUD":     # lit at the face's centroid or the pixel: 0.1 .. 1 from the light
            assert c[covered, 0].max() == COLOR_MAX
        behind = _tri_scene(Mesh(TRI, [[0, 1, 2]]), lights=[PointLight((0, 0, -2), 3e38, color=(3e38, 1, 1))],
                            ambient=0.1)
        c = render(behind, width=16, height=16, shading=shading, two_sided=False).color
        np.testing.assert_allclose(c[covered, :3], np.full((covered.sum(), 3), 0.1), rtol=1e-6)


def test_zero_length_normals_fall_back_to_the_face_normal():
    """A zero normal is replaced by the face normal (counted in the report's
    warnings); the pixels equal those of a mesh given its face normal."""
    cam = Camera(look_at((0, 0, 5), (0, 0, 0), (0, 1, 0)), perspective(1.0, 1, 0.1, 100))
    lights = [PointLight((0.5, 0.3, 2), 5.0)]
    zero = np.zeros((1, 3, 3), np.float32)
    face = np.broadcast_to(np.float32([0, 0, 1]), (1, 3, 3))
    a = tessera.render(Scene([Mesh(TRI, [[0, 1, 2]], normals=zero)], WHITE, lights, cam), RenderSettings(32, 32))
    b = tessera.render(Scene([Mesh(TRI, [[0, 1, 2]], normals=face)], WHITE, lights, cam), RenderSettings(32, 32))
    assert "3 zero-length normals replaced by face normals" in str(a.report)
    assert np.array_equal(a.color, b.color)


@pytest.mark.parametrize("length", [1e-38, 1e-30, 1e-3, 1e3, 1e20, 1e30, 3e38])
def test_non_unit_normals_of_any_finite_length_give_the_unit_normal_image(length):
    """Normals are directions: a normal of any finite non-zero length, 1e-38 to
    3e38 (float32's range), shades exactly like the unit normal (was: lengths
    beyond 1.8e19 overflowed the squared length and fell back to the face
    normal, and below 1e-19 were taken for zero)."""
    cam = Camera(look_at((0, 0, 5), (0, 0, 0), (0, 1, 0)), perspective(1.0, 1, 0.1, 100))
    lights = [PointLight((0.5, 0.3, 2), 5.0)]
    n = unit(np.array([[0.0, 0.6, 0.8], [0.3, -0.2, 0.9], [-0.5, 0.1, 0.8]]))[None]
    ref = tessera.render(Scene([Mesh(TRI, [[0, 1, 2]], normals=n.astype(np.float32))], WHITE, lights, cam),
                         RenderSettings(32, 32, passes=("normal",)))
    scaled = (n * length).astype(np.float32)
    assert np.isfinite(scaled).all() and (np.abs(scaled).max(axis=-1) > 0).all()
    got = tessera.render(Scene([Mesh(TRI, [[0, 1, 2]], normals=scaled)], WHITE, lights, cam),
                         RenderSettings(32, 32, passes=("normal",)))
    assert not got.report.warnings
    np.testing.assert_allclose(got.normal, ref.normal, atol=2e-7)
    np.testing.assert_allclose(got.color, ref.color, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("scale", [1e-30, 1e-20, 1e20, 1e30])
def test_normals_survive_extreme_mesh_scales(scale):
    """Given normals follow the inverse transpose of the mesh matrix; with a
    matrix scaling by 1e-30 .. 1e30 that inverse holds 1e30 .. 1e-30, whose
    float32 product with a normal overflowed or underflowed: the normals (and
    the image) are those of the unscaled mesh."""
    cam = Camera(look_at((0, 0, 5), (0, 0, 0), (0, 1, 0)), perspective(1.0, 1, 0.1, 100))
    lights = [PointLight((0.5, 0.3, 2), 5.0)]
    n = unit(np.array([[0.0, 0.6, 0.8], [0.3, -0.2, 0.9], [-0.5, 0.1, 0.8]]))[None].astype(np.float32)
    ref = tessera.render(Scene([Mesh(TRI, [[0, 1, 2]], normals=n)], WHITE, lights, cam),
                         RenderSettings(32, 32, passes=("normal",)))
    mesh = Mesh((TRI / scale).astype(np.float32), [[0, 1, 2]], normals=n, matrix=np.diag([scale] * 3 + [1.0]))
    got = tessera.render(Scene([mesh], WHITE, lights, cam), RenderSettings(32, 32, passes=("normal",)))
    assert not got.report.warnings
    np.testing.assert_allclose(got.normal, ref.normal, atol=1e-6)
    np.testing.assert_allclose(got.color, ref.color, rtol=1e-5, atol=1e-6)


# =============================================================================
# Lighting
# =============================================================================

def _close_up(height_above=1e-3, W=21):
    """Orthographic camera 1e-3 above the plane z = 0 with 1e-5-unit pixels; pixel (10, 10)'s centre at the origin."""
    pitch = 1e-5
    cam = Camera(look_at((0, 0, height_above), (0, 0, 0), (0, 1, 0)),
                 orthographic(W * pitch / 2, W * pitch / 2, 1e-4, 1e-2))
    r, c = np.mgrid[0:W, 0:W]
    x = (c + 0.5 - W / 2) * pitch
    y = (W - 1 - r + 0.5 - W / 2) * pitch
    return cam, x, y


@pytest.mark.parametrize("height", [0.0, 1e-9])
def test_light_touching_the_surface_is_bounded_by_light_min_distance(height):
    """A point light on the surface or 1e-9 above it: I/r^2 uses
    r^2 >= LIGHT_MIN_DISTANCE^2 = 1e-8, so every pixel is
    k_d I max(0, n.l) / max(r^2, 1e-8) (+ ambient): finite, bounded by
    k_d I / LIGHT_MIN_DISTANCE^2, the cosine term as the geometry gives it
    (1e-9 above a pixel 1e-5 away: n.l = 1e-4; on the surface: 0)."""
    W = 21
    cam, x, y = _close_up(W=W)
    kd, I, ambient = 0.5, 2.0, 0.1
    # +-1e-3: about 100 px off each side, inside the guard band: not clipped (a clipped triangle's
    # attributes carry float32 barycentrics, ~1e-7 of its size: 1e-7 here, far above 1e-9)
    plane = Mesh(np.array([(-1e-3, -1e-3, 0), (1e-3, -1e-3, 0), (1e-3, 1e-3, 0), (-1e-3, 1e-3, 0)], np.float32),
                 [[0, 1, 2], [0, 2, 3]], normals=np.broadcast_to(np.float32([0, 0, 1]), (2, 3, 3)))
    light = (0.0, 0.0, height)
    scene = Scene([plane], [Material("m", kd=(kd,) * 3)], [PointLight(light, I)], cam, ambient=ambient)
    c = tessera.render(scene, RenderSettings(W, W)).color[..., 0].astype(np.float64)
    # what the kernel sees: float32 positions relative to the camera
    eye = cam.position
    lz = np.float64(np.float32(height - eye[2]))
    pz = np.float64(np.float32(0.0 - eye[2]))
    d = np.stack([-x, -y, np.full_like(x, lz - pz)], -1)
    r2 = (d * d).sum(-1)
    cos = np.where(r2 > 0, d[..., 2] / np.sqrt(np.where(r2 > 0, r2, 1)), 1.0)
    r2_min = np.float64(np.float32(LIGHT_MIN_DISTANCE)) ** 2
    expected = kd * ambient + kd * I * np.maximum(cos, 0) / np.maximum(r2, r2_min)
    centre = (W // 2, W // 2)
    off_centre = np.ones((W, W), bool)
    off_centre[centre] = False
    np.testing.assert_allclose(c[off_centre], expected[off_centre], rtol=1e-5)
    assert c.max() <= kd * ambient + kd * I / r2_min * (1 + 1e-6)
    if height > 0:   # straight below the light: n.l = 1, r^2 = 1e-18 clamped to 1e-8
        np.testing.assert_allclose(c[centre], kd * ambient + kd * I / r2_min, rtol=1e-5)
    else:            # on the surface, the centre sample is within 1e-16 of the light: either convention, bounded
        assert np.isfinite(c[centre])


def test_light_inside_closed_geometry():
    """A point light inside a closed sphere seen from outside: the outside
    faces point away from it (n.l < 0), so without specular they show the
    ambient term only, exactly; with specular, every value is finite and
    non-negative (the notes' specular has no n.l factor, so n.h > 0 at
    grazing angles may still add a little: documented)."""
    p, t, _ = uv_sphere(32, 16)
    cam = Camera(look_at((0, -4, 1), (0, 0, 0)), perspective(0.8, 1, 0.1, 20))
    light = [PointLight((0.1, 0.05, -0.1), 50.0)]
    for ks in (0.0, 0.5):
        scene = Scene([Mesh(p, t)], [Material("m", kd=(0.6, 0.5, 0.4), ks=(ks,) * 3, shininess=10)], light, cam,
                      ambient=0.1)
        c = render(scene, width=48, height=48).color
        covered = c[..., 3] == 1
        assert np.isfinite(c).all() and (c >= 0).all()
        if ks == 0:
            np.testing.assert_allclose(c[covered, :3], np.broadcast_to([0.06, 0.05, 0.04], (covered.sum(), 3)),
                                       rtol=1e-6)


def _specular_plane(shininess, W=48):
    cam = Camera(look_at((0, 0, 4), (0, 0, 0), (0, 1, 0)), orthographic(1.5, 1.5, 0.1, 10))
    plane = Mesh(np.array([(-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0)], np.float32), [[0, 1, 2], [0, 2, 3]],
                 normals=np.broadcast_to(np.float32([0, 0, 1]), (2, 3, 3)))
    light = np.array([0.3, -0.2, 1.0])
    scene = Scene([plane], [Material("m", kd=(0.2,) * 3, ks=(0.7,) * 3, shininess=shininess)],
                  [PointLight(light, 3.0)], cam, ambient=0.0)
    c = tessera.render(scene, RenderSettings(W, W)).color[..., 0].astype(np.float64)
    r, col = np.mgrid[0:W, 0:W]
    P = np.stack([(col + 0.5) / W * 3 - 1.5, (W - 1 - r + 0.5) / W * 3 - 1.5, np.zeros((W, W))], -1)
    d = light - P
    r2 = (d * d).sum(-1)
    l = d / np.sqrt(r2)[..., None]
    h = unit(l + [0, 0, 1])
    spec = np.maximum(h[..., 2], 0) ** shininess
    expected = (0.2 * l[..., 2] + 0.7 * spec) * 3.0 / r2
    return c, expected


@pytest.mark.parametrize("shininess", [0.0, 1e6])
def test_shininess_0_and_1e6(shininess):
    """p = 0: max(0, n.h)^0 = 1, specular is k_s I / r^2 at every point (also
    test_shade.py); p = 1e6: a highlight only where n.h rounds to 1, zero
    elsewhere, never NaN. Both equal the formula to 1e-5."""
    c, expected = _specular_plane(shininess)
    assert np.isfinite(c).all()
    np.testing.assert_allclose(c, expected, rtol=1e-5, atol=1e-7)


def _hot_frames():
    p, t, _ = uv_sphere(24, 12)
    cam = Camera(look_at((0, -4, 1), (0, 0, 0)), perspective(0.8, 1, 0.1, 20))
    lights = [PointLight((0.3, -1.1, 0.3), 1e38), PointLight((-2, -3, 1), 1e38, color=(1, 0.5, 0.2)),
              SunLight((0, 1, -1), 1e38)]
    scene = Scene([Mesh(p, t)], [Material("m", kd=(0.8, 0.8, 0.8), ks=(0.5, 0.5, 0.5), shininess=20)],
                  lights, cam, ambient=0.1)
    return {shading: render(scene, width=32, height=32, shading=shading, aa="MSAA", aa_samples=4)
            for shading in ("FLAT", "GOURAUD", "PHONG")}


def test_huge_intensities_never_make_inf():
    """Lights of intensity 1e38, one 0.18 from the surface, and a sun of
    irradiance 1e38: every colour is finite and non-negative, saturated
    channels sit exactly at the colour clamp (3e38), for flat, Gouraud and
    Phong shading with MSAA; the frame writes to EXR and PNG (next test)."""
    for shading, frame in _hot_frames().items():
        c = frame.color
        assert np.isfinite(c).all() and (c >= 0).all() and c[..., :3].max() == COLOR_MAX, shading
        assert (c[..., 3] <= 1).all()


def test_huge_intensity_frames_write_to_files(tmp_path):
    """A frame of 3e38 colours writes to 32-bit EXR as it is, and to PNG
    clamped to white."""
    frame = _hot_frames()["PHONG"]
    tessera.post.write_image(tmp_path / "hot.exr", frame)
    tessera.post.write_image(tmp_path / "hot.png", frame)
    assert np.isfinite(tessera.post.read_image(tmp_path / "hot.exr")).all()
    assert tessera.post.read_image(tmp_path / "hot.png")[..., :3].max() == 1.0


def test_every_light_term_is_non_negative():
    """The diffuse and specular sums of the light loop are >= 0 and finite for
    any point, normal and light: lights behind the surface, on it, inside it,
    suns and spots, shininess 0 .. 1e6."""
    from tessera import _kernels
    from tessera import limits as L
    from tessera.shade import light_points, pack_lights
    rng = np.random.default_rng(8)
    lights = [PointLight(rng.normal(size=3), 1e3), SpotLight(rng.normal(size=3), rng.normal(size=3), 50.0),
              SunLight(rng.normal(size=3), 2.0), PointLight((0, 0, 0), 1e38)]
    ip = np.zeros(L.INT_PARAMS, np.int32)
    fp = np.zeros(L.FLOAT_PARAMS, np.float32)
    ip[L.P_N_LIGHTS] = len(lights)
    fp[L.F_EYE:L.F_EYE + 3] = (0, -5, 0)
    fp[L.F_FORWARD:L.F_FORWARD + 3] = (0, 1, 0)
    n = 20000
    pts = rng.normal(size=(n, 3))
    pts[:100] = 0                                    # at the light
    normals = unit(rng.normal(size=(n, 3)))
    normals[100:200] = 0                             # degenerate normals too
    shininess = rng.choice([0.0, 1.0, 30.0, 1e6, -1.0], n)
    out = light_points(_kernels, ip, fp, pack_lights(lights, np.zeros(3)), pts, normals, shininess)
    assert np.isfinite(out).all() and (out >= 0).all()


# =============================================================================
# Textures
# =============================================================================

def _textured_quad(texture, uv_corners, wrap="REPEAT", filter="NEAREST", W=64, H=64, **settings):
    """A quad filling a pixel-aligned orthographic view; uv_corners at (0,0), (W,0), (W,H), (0,H)."""
    pos = np.array([(0, 0, 0), (W, 0, 0), (W, H, 0), (0, H, 0)], np.float32)
    tris = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    uv = np.asarray(uv_corners, np.float64)[tris].astype(np.float32)
    mesh = Mesh(pos, tris, uvs=uv)
    scene = Scene([mesh], [Material("t", kd=texture, wrap=wrap, filter=filter)], [], pixel_camera(W, H))
    return tessera.render(scene, RenderSettings(W, H, lighting="UNLIT", **settings))


def _pixel_uv(W, H, uv_corners):
    """Analytic uv at every pixel centre of _textured_quad (affine in screen space)."""
    u0, u1 = uv_corners[0], uv_corners[1]
    u3 = uv_corners[3]
    r, c = np.mgrid[0:H, 0:W]
    fx, fy = (c + 0.5) / W, (H - 1 - r + 0.5) / H
    return (np.asarray(u0)[None, None] + fx[..., None] * (np.asarray(u1) - u0) + fy[..., None] * (np.asarray(u3) - u0))


@pytest.mark.parametrize("filter", ["NEAREST", "BILINEAR", "TRILINEAR", "ANISOTROPIC"])
def test_a_1x1_texture_is_its_texel_everywhere(filter):
    """A 1x1 texture (one level): every filter and the wrap modes that repeat
    or extend return its texel exactly, for uvs from -3.7 to 5.2; CLIP
    returns it inside [0, 1) and 0 outside (nearest)."""
    texel = np.array([[[0.2, 0.4, 0.6]]], np.float32)
    tex = Texture.from_array(texel, colorspace="linear")
    assert tex.level_count == 1
    uv = [(-3.7, -2.1), (5.2, -2.1), (5.2, 4.9), (-3.7, 4.9)]
    for wrap in ("REPEAT", "EXTEND", "MIRROR"):
        c = _textured_quad(tex, uv, wrap, filter).color
        assert (c[..., :3] == texel[0, 0]).all(), wrap
    if filter == "NEAREST":
        c = _textured_quad(tex, uv, "CLIP", filter).color
        puv = _pixel_uv(64, 64, uv)
        inside = ((puv >= 0) & (puv < 1)).all(-1)
        assert (c[inside, :3] == texel[0, 0]).all() and (c[~inside, :3] == 0).all()


def _index_texture(height, width):
    """Texel (i, j) holds (i / width, j / height, 0.5): every texel is told apart."""
    level = np.empty((height, width, 4), np.float32)
    level[..., 0] = np.arange(width, dtype=np.float32)[None, :] / np.float32(width)
    level[..., 1] = np.arange(height, dtype=np.float32)[:, None] / np.float32(height)
    level[..., 2] = 0.5
    level[..., 3] = 1.0
    return Texture(level)


@pytest.mark.parametrize("height, width", [(1, 16384), (16384, 1)])
def test_16384_texels_long_textures_address_every_texel(height, width):
    """16384 x 1 and 1 x 16384 textures (15 levels): nearest reads the texel
    under each pixel exactly, trilinear the level D = log2(16384 / 64) = 8
    (each texel the mean of 256). The square case is the next test."""
    tex = _index_texture(height, width)
    assert tex.level_count == 15
    W = H = 64
    uv = [(0, 0), (1, 0), (1, 1), (0, 1)]
    c = _textured_quad(tex, uv, "REPEAT", "NEAREST").color
    r, col = np.mgrid[0:H, 0:W]
    k = 16384 // 64
    along = col if width > 1 else H - 1 - r
    expected = (along * k + k // 2) / 16384
    np.testing.assert_array_equal(c[..., 0 if width > 1 else 1], expected.astype(np.float32))
    c = _textured_quad(tex, uv, "REPEAT", "TRILINEAR").color
    np.testing.assert_allclose(c[..., 0 if width > 1 else 1], (along * k + (k - 1) / 2) / 16384, atol=1e-6)


@pytest.mark.slow
def test_a_16384_square_texture_addresses_every_texel():
    """16384 x 16384 (4 GiB of float32 RGBA, 5.3 GiB with its 15 levels, built
    in one buffer that the kernel reads as it is): nearest reads the texel
    under each pixel exactly, trilinear level 8 (each texel the mean of
    256 x 256), in one render. The image comes in as uint16 (1.5 GiB), converted
    straight into level 0. About 30 s here, most of it the first touch of 7 GiB."""
    h = w = 16384
    img = np.empty((h, w, 3), np.uint16)
    img[..., 0] = (np.arange(w, dtype=np.uint16) * 4)[None, :]        # column i: 4 i / 65535
    img[..., 1] = (np.arange(h, dtype=np.uint16) * 4)[::-1, None]     # top row first: bottom row is v = 0
    img[..., 2] = 32768
    tex = Texture.from_array(img, colorspace="linear")
    del img
    assert tex.level_count == 15 and tex.levels[-1].shape == (1, 1, 4)
    W = H = 64
    # left half nearest, right half trilinear: one texture, one render
    pos = np.array([(0, 0, 0), (32, 0, 0), (32, 64, 0), (0, 64, 0), (64, 0, 0), (64, 64, 0)], np.float32)
    tris = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]], np.int32)
    uv = (pos[:, :2] / 64)[tris]
    mesh = Mesh(pos, tris, uvs=uv, material_indices=[0, 0, 1, 1])
    mats = [Material("n", kd=tex, filter="NEAREST"), Material("t", kd=tex, filter="TRILINEAR")]
    c = tessera.render(Scene([mesh], mats, [], pixel_camera(W, H)), RenderSettings(W, H, lighting="UNLIT")).color
    r, col = np.mgrid[0:H, 0:W]
    k, row = 256, H - 1 - r
    code = lambda i: (4 * i / 65535).astype(np.float32)  # noqa: E731  (the uint16 table, exact)
    left, right = col < 32, col >= 32
    np.testing.assert_array_equal(c[..., 0][left], code(col * k + k // 2)[left])
    np.testing.assert_array_equal(c[..., 1][left], code(row * k + k // 2)[left])
    np.testing.assert_allclose(c[..., 0][right], (4 * (col * k + (k - 1) / 2) / 65535)[right], atol=1e-6)
    np.testing.assert_allclose(c[..., 1][right], (4 * (row * k + (k - 1) / 2) / 65535)[right], atol=1e-6)
    np.testing.assert_allclose(c[..., 2], 32768 / 65535, atol=1e-6)


def test_non_power_of_two_texture():
    """A 37 x 23 texture (floor halving: 18 x 11, 9 x 5, 4 x 2, 2 x 1, 1 x 1):
    nearest reads exact texels at 2 px per texel, and its last level is the
    mean of level 0 (the box filter preserves the mean at every size)."""
    rng = np.random.default_rng(4)
    level0 = rng.uniform(0, 1, (23, 37, 3)).astype(np.float32)
    tex = Texture.from_array(level0, colorspace="linear", origin="bottom")
    assert [lv.shape[:2] for lv in tex.levels] == [(23, 37), (11, 18), (5, 9), (2, 4), (1, 2), (1, 1)]
    np.testing.assert_allclose(tex.levels[-1][0, 0, :3], level0.reshape(-1, 3).mean(axis=0), rtol=1e-6)
    c = _textured_quad(tex, [(0, 0), (1, 0), (1, 1), (0, 1)], W=74, H=46).color
    r, col = np.mgrid[0:46, 0:74]
    np.testing.assert_array_equal(c[..., :3], level0[(45 - r) // 2, col // 2])


@pytest.mark.parametrize("filter", ["NEAREST", "BILINEAR", "TRILINEAR", "ANISOTROPIC"])
@pytest.mark.parametrize("wrap", ["REPEAT", "MIRROR"])
def test_uvs_at_1e6_sample_the_texel_of_their_fractional_part(filter, wrap):
    """uvs 1e6 (and -1e6) + [0, 1] (exact in float32) sample the same texels
    as [0, 1]: the wrap takes the period out in double before scaling, so
    precision is that of the fraction. (A float32 uv near 1e6 itself only
    holds multiples of 1/16.)"""
    tex = Texture.from_array(checker(8, 8), colorspace="linear")
    base = [(0, 0), (1, 0), (1, 1), (0, 1)]
    ref = _textured_quad(tex, base, wrap, filter).color
    for shift in (1e6, -1e6, 2e6):
        far = _textured_quad(tex, [(u + shift, v - shift) for u, v in base], wrap, filter).color
        np.testing.assert_allclose(far, ref, atol=1e-6)


def test_uvs_outside_0_1_follow_the_wrap_mode():
    """uvs from -2.5 to 3.5: REPEAT and MIRROR read the texel of the wrapped
    coordinate, EXTEND the edge texel, CLIP nothing (0) outside [0, 1]."""
    level0 = np.random.default_rng(9).uniform(0.1, 1, (8, 8, 3)).astype(np.float32)
    tex = Texture.from_array(level0, colorspace="linear", origin="bottom")
    uv = [(-2.5, -2.5), (3.5, -2.5), (3.5, 3.5), (-2.5, 3.5)]
    puv = _pixel_uv(64, 64, uv)
    for wrap in ("REPEAT", "MIRROR", "EXTEND", "CLIP"):
        c = _textured_quad(tex, uv, wrap, "NEAREST").color
        expected = tessera.texture.sample_nearest(tex.levels[0], puv[..., 0], puv[..., 1], wrap)
        np.testing.assert_array_equal(c[..., :3], expected[..., :3].astype(np.float32), err_msg=wrap)


@pytest.mark.parametrize("filter", ["TRILINEAR", "ANISOTROPIC"])
def test_extreme_minification_clamps_to_the_last_level(filter):
    """1e5 repeats of a 37 x 23 texture over 64 px (D ~ 16, past the last
    level 5): every pixel is the 1 x 1 level, i.e. the texture's mean; uvs
    of 1e30 (D ~ 100) the same, never NaN."""
    level0 = np.random.default_rng(4).uniform(0, 1, (23, 37, 3)).astype(np.float32)
    tex = Texture.from_array(level0, colorspace="linear")
    last = tex.levels[-1][0, 0, :3]
    for repeat in (1e5, 1e30):
        c = _textured_quad(tex, [(0, 0), (repeat, 0), (repeat, repeat), (0, repeat)], "REPEAT", filter).color
        np.testing.assert_allclose(c[..., :3], np.broadcast_to(last, c[..., :3].shape), rtol=1e-6)


@pytest.mark.parametrize("filter", ["TRILINEAR", "ANISOTROPIC"])
def test_extreme_magnification_is_level_0_bilinear(filter):
    """A 2 x 2 texture over 64 x 64 pixels (D = -5): trilinear and
    anisotropic clamp to level 0 and give exactly the bilinear image."""
    tex = Texture.from_array(np.array([[[1, 0, 0], [0, 1, 0]], [[0, 0, 1], [1, 1, 1]]], np.float32),
                             colorspace="linear")
    uv = [(0, 0), (1, 0), (1, 1), (0, 1)]
    assert np.array_equal(_textured_quad(tex, uv, "REPEAT", filter).color,
                          _textured_quad(tex, uv, "REPEAT", "BILINEAR").color)


@pytest.mark.parametrize("filter", ["NEAREST", "BILINEAR", "TRILINEAR", "ANISOTROPIC"])
def test_zero_area_uv_triangles_sample_level_0(filter):
    """All corners at one uv (derivatives 0, D = -inf): level 0, the texel at
    that uv exactly; uvs on a line (zero area, derivative along one axis): a
    finite level, finite colours. (Infinite or NaN derivatives select the last
    level in the samplers: test_texture.py's test_mip_level_degenerate and
    test_trilinear_fractional_and_clamped_lod.)"""
    level0 = np.random.default_rng(6).uniform(0.1, 1, (8, 8, 3)).astype(np.float32)
    tex = Texture.from_array(level0, colorspace="linear", origin="bottom")
    point = (2.5 / 8, 5.5 / 8)                     # the centre of texel (2, 5)
    c = _textured_quad(tex, [point] * 4, "REPEAT", filter).color
    assert (c[..., :3] == level0[5, 2]).all()
    c = _textured_quad(tex, [(0, 0.3), (1, 0.3), (1, 0.3), (0, 0.3)], "REPEAT", filter).color
    assert np.isfinite(c).all() and (c[..., 3] == 1).all()


# =============================================================================
# Frames
# =============================================================================

AA_MODES = [dict(aa="NONE"), dict(aa="MSAA", aa_samples=4), dict(aa="MSAA", aa_samples=16),
            dict(aa="SSAA", aa_samples=4), dict(aa="FXAA"), dict(aa="TAA", aa_samples=4)]


@pytest.mark.parametrize("aa", AA_MODES, ids=lambda a: f"{a['aa']}{a.get('aa_samples', '')}")
def test_an_empty_scene_is_the_background_in_every_mode(aa):
    """No meshes: the background everywhere, depth +inf, normal and uv 0,
    coverage 0, in every anti-aliasing mode."""
    cam = Camera(np.eye(4), perspective(1.0, 1, 0.1, 10))
    bg = (0.1, 0.2, 0.3, 1.0)
    frame = tessera.render(Scene([], [], [PointLight((0, 0, 1), 1.0)], cam),
                           RenderSettings(16, 12, background=bg, passes=ALL_PASSES, **aa))
    np.testing.assert_allclose(frame.color, np.broadcast_to(np.float32(bg), (12, 16, 4)), atol=1e-6)
    assert np.isinf(frame.depth).all() and (frame.normal == 0).all() and (frame.uv == 0).all()
    assert (frame.coverage == 0).all()


@pytest.mark.parametrize("aa", AA_MODES, ids=lambda a: f"{a['aa']}{a.get('aa_samples', '')}")
def test_a_mesh_of_zero_triangles(aa):
    """Meshes with no vertices and no triangles (with a texture, normals, uvs
    and lights in the scene): the background, no error."""
    tex = Texture.from_array(checker(8, 2), colorspace="linear")
    empty = Mesh(np.zeros((0, 3)), np.zeros((0, 3), int), normals=np.zeros((0, 3, 3)), uvs=np.zeros((0, 3, 2)))
    cam = Camera(look_at((0, -3, 0), (0, 0, 0)), perspective(1.0, 1, 0.1, 10))
    frame = tessera.render(Scene([empty, empty], [Material("t", kd=tex)], [PointLight((0, 0, 1), 1.0)], cam),
                           RenderSettings(16, 12, passes=ALL_PASSES, **aa))
    assert (frame.color == 0).all() and (frame.coverage == 0).all()


@pytest.mark.parametrize("aa", AA_MODES + [dict(aa="SSAA", aa_samples=16), dict(aa="TAA", aa_samples=8)],
                         ids=lambda a: f"{a['aa']}{a.get('aa_samples', '')}")
def test_a_1x1_image(aa):
    """A 1 x 1 frame in every mode: the triangle through its centre fills it
    (its edges elsewhere), every value finite."""
    cam = Camera(look_at((0, 0, 3), (0, 0, 0), (0, 1, 0)), perspective(1.0, 1, 0.1, 10))
    # the view is +-1.64 wide at the triangle: every sub-pixel jitter but one lands inside it
    tri = Mesh(np.array([(-5, -5, 0), (5, -4, 0), (-4, 5, 0)], np.float32), [[0, 1, 2]])
    frame = tessera.render(Scene([tri], [Material("m", kd=(0.5, 0.6, 0.7))], [PointLight((0, 0, 2), 4.0)], cam),
                           RenderSettings(1, 1, passes=ALL_PASSES, **aa))
    check_passes(frame, 0.1, 10)
    assert frame.color.shape == (1, 1, 4) and 0 < frame.color[0, 0, 3] <= 1


@pytest.mark.parametrize("W, H", [(16384, 64), (65536, 1), (1, 65536)])
def test_very_wide_and_very_tall_frames(W, H):
    """16384 x 64, 65536 x 1 and 1 x 65536 (the largest sides allowed): a
    triangle spanning the frame covers what its rays say, with MSAA."""
    cam = Camera(look_at((0, 0, 3), (0, 0, 0), (0, 1, 0)), perspective(1.0, W / H, 0.1, 10))
    tri = np.array([(-10, -0.3, 0), (10, -0.1, 0), (0.2, 5, 0)], np.float32)
    frame = tessera.render(Scene([Mesh(tri, [[0, 1, 2]])], WHITE, [], cam),
                           RenderSettings(W, H, aa="MSAA", aa_samples=4, passes=("coverage",), lighting="UNLIT"))
    # every vertex is in front of the camera: the exact projection is a triangle on the screen
    m = cam.projection @ cam.view
    clip = tri.astype(np.float64) @ m[:, :3].T + m[:, 3]
    screen = np.stack([(clip[:, 0] / clip[:, 3] + 1) * W / 2, (clip[:, 1] / clip[:, 3] + 1) * H / 2], -1)
    inside, outside = screen_points_inside(np.stack(sample_screen_points(W, H, 4), -1), screen, 0.01)
    assert inside.sum() > 0
    assert (frame.coverage[inside] == 1).all() and (frame.coverage[outside] == 0).all()


def test_a_16384_square_frame_is_estimated_before_anything_is_allocated():
    """16384 x 16384: the memory is estimated before any buffer exists. With
    every pass (~11 GiB) it is refused under an 8 GiB budget with a
    ValueError that gives both figures, within milliseconds and without
    allocating; colour only (~4.0 GiB) is within it. (A real 16384 x 16384
    render takes ~14 s and 5 GiB here: not part of the suite; 16384 x 64
    above exercises the width.)"""
    scene = _tri_scene(Mesh(TRI, [[0, 1, 2]]))
    every = RenderSettings(16384, 16384, passes=ALL_PASSES, memory_budget=8 * 2**30)
    colour_only = RenderSettings(16384, 16384, memory_budget=8 * 2**30)
    assert 10 * 2**30 < tessera.estimate_memory(scene, every) < 12 * 2**30
    assert 3.9 * 2**30 < tessera.estimate_memory(scene, colour_only) < 4.2 * 2**30 < colour_only.memory_budget
    tracemalloc.start()
    start = time.perf_counter()
    try:
        with pytest.raises(ValueError, match=r"needs about 11\.\d\d GiB, over the memory budget of 8\.00 GiB"):
            tessera.render(scene, every)
        elapsed = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert elapsed < 0.5 and peak < 2**20


def test_the_memory_estimate_bounds_the_render_and_the_budget_is_a_hard_line():
    """The estimate is an upper bound of what a render allocates (NumPy
    buffers, traced), here for a clipped, textured, MSAA frame with every
    pass; it counts each distinct texture's packed pyramid exactly (a 1 x N
    one is 2x its level 0: was estimated at 4/3, shared textures twice); a
    budget one byte under the estimate refuses, at the estimate renders. (A
    too-small budget in general: test_validation.py.)"""
    from tessera.demo import demo_scene, demo_settings
    scene = demo_scene(160, 90)
    settings = demo_settings(160, 90, aa="MSAA", aa_samples=4, passes=ALL_PASSES)
    need = tessera.estimate_memory(scene, settings)
    tracemalloc.start()
    try:
        tessera.render(scene, settings)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= need, (peak, need)
    # a 1 x 16384 texture's pyramid is twice its level 0 (not 4/3): counted as packed
    from tessera.texture import pack_textures
    long = _index_texture(1, 16384)
    textured = Scene(scene.meshes, [Material("t", kd=long), Material("u", kd=long)] + scene.materials[2:],
                     scene.lights, scene.camera)
    plain = Scene(scene.meshes, [Material("t"), Material("u")] + scene.materials[2:], scene.lights, scene.camera)
    extra = tessera.estimate_memory(textured, settings) - tessera.estimate_memory(plain, settings)
    assert extra == pack_textures([long])[0].nbytes
    from dataclasses import replace
    with pytest.raises(ValueError, match="memory budget"):
        tessera.render(scene, replace(settings, memory_budget=need - 1))
    tessera.render(scene, replace(settings, memory_budget=need))


def test_one_two_and_three_threads_are_bit_identical():
    """The demo scene (textures, three lights, clipping) with 4x MSAA and
    every pass: 1, 2 and 3 threads (more than the cores) give the same bits
    in every pass. (Without AA: test_raster.py.)"""
    from tessera.demo import demo_scene, demo_settings
    scene = demo_scene(200, 120)
    frames = [tessera.render(scene, demo_settings(200, 120, aa="MSAA", aa_samples=4, threads=t, passes=ALL_PASSES))
              for t in (1, 2, 3)]
    for f in frames[1:]:
        for name in ("color",) + ALL_PASSES:
            assert np.array_equal(getattr(f, name), getattr(frames[0], name)), name


@pytest.mark.parametrize("aa", [dict(aa="NONE"), dict(aa="MSAA", aa_samples=4), dict(aa="TAA", aa_samples=3)],
                         ids=lambda a: a["aa"])
def test_a_cancelled_render_returns_nothing_and_writes_nothing(tmp_path, aa):
    """Cancelling at any poll (between stages, between tile batches, between
    TAA sub-frames) raises RenderCancelled: no frame comes back, the target
    file is untouched and nothing else appears next to it, and a TAA history
    keeps its previous frame. (A write that fails half way:
    test_post.py's test_failure_while_writing_removes_the_temporary.)"""
    from tessera.demo import demo_scene, demo_settings
    scene = demo_scene(192, 128)
    target = tmp_path / "out.png"
    target.write_bytes(b"previous frame")
    history = tessera.aa.TemporalHistory()
    settings = demo_settings(192, 128, threads=1, **aa)
    tessera.render(scene, settings, history=history)
    before = None if history.color is None else history.color.copy()
    polls = 0
    for stop_at in range(1, 200):
        calls = []

        def cancel():
            calls.append(1)
            return len(calls) >= stop_at

        def render_to_file():
            frame = tessera.render(scene, settings, cancel=cancel, history=history)
            tessera.post.write_image(target, frame)

        try:
            render_to_file()
        except tessera.RenderCancelled:
            polls += 1
            assert target.read_bytes() == b"previous frame"
            assert os.listdir(tmp_path) == ["out.png"]
            if before is not None:
                assert np.array_equal(history.color, before)
            continue
        break       # past the last poll: the render completed and wrote the file
    assert polls >= 3
    assert target.read_bytes()[:4] == b"\x89PNG"


# =============================================================================
# Watertightness at scale
# =============================================================================

def test_a_million_triangle_sphere_is_watertight():
    """uv_sphere(1000, 500) (998,000 triangles, most under 0.1 px^2) at
    640 x 480 with 4x MSAA: every sample is covered an even number of times
    (no hole, no single hit); every sample whose rays pass inside the
    inscribed polyhedron is covered (>= 2), none outside the sphere; counts
    above 2 occur only where snapping turned a sub-pixel triangle over (the
    mesh folds there: 4 = 2 + 2), on a handful of samples."""
    W, H, S = 640, 480, 4
    p, t, _ = uv_sphere(1000, 500)
    assert len(t) == 998000
    cam = Camera(look_at((0.3, -3.2, 0.7), (0, 0, 0)), perspective(np.radians(45), W / H, 0.1, 10))
    scene = Scene([Mesh(p, t, name="sphere")], [], [], cam)
    settings = RenderSettings(W, H, lighting="UNLIT", aa="MSAA", aa_samples=S, passes=("coverage",))
    cov = tessera.render(scene, settings).coverage
    assert (cov % 2 == 0).all()
    o, d = rays(cam, W, H, *sample_screen_points(W, H, S))
    # distance of each sample's ray from the centre (the rays start in front of the sphere)
    miss = np.linalg.norm(np.cross(-o, d), axis=-1)
    r_in = np.cos(np.pi / 1000) * np.cos(np.pi / 1000)      # the polyhedron contains this sphere
    assert (cov[miss < r_in * (1 - 1e-4)] >= 2).all()
    assert (cov[miss > 1 + 1e-4] == 0).all()
    extra = cov > 2
    folded, n_inverted = inverted_footprint(scene, settings)
    assert (folded[extra]).all()
    assert extra.sum() <= 10, extra.sum()


@pytest.mark.parametrize("camera", ["orthographic", "perspective"])
def test_a_fan_through_the_guard_band_covers_every_sample_once(camera):
    """A 600-triangle fan around a point on screen whose rim lies 1e5 to 1e7
    px away, far outside the guard band (16384 px): clipped against it in
    homogeneous space, it still covers every sample exactly once (16x MSAA).
    In perspective the fan lies on a tilted plane ahead (horizon off screen)
    and its rim also crosses the near plane."""
    rng = np.random.default_rng(13)
    W, H = 80, 64
    n = 600
    angles = np.sort(rng.uniform(0, 2 * np.pi, n))
    radii = 10 ** rng.uniform(5, 7, n)
    centre = rng.uniform([20, 20], [60, 44])
    rim = centre + np.stack([np.cos(angles), np.sin(angles)], 1) * radii[:, None]
    fan = np.stack([np.broadcast_to(centre, (n, 2)), rim, np.roll(rim, -1, axis=0)], axis=1)
    if camera == "orthographic":
        frame = render_flat([flat_mesh(fan)], W, H, aa="MSAA", aa_samples=16, passes=("coverage",))
    else:
        # the same fan (1e-2 units per px) on a plane 3 units ahead, tilted 20 degrees: its
        # horizon is off screen, rim points run far to the sides and behind the camera
        cam = Camera(look_at((0, 0, 0), (0, 0, -1), (0, 1, 0)), perspective(np.radians(50), W / H, 0.1, 1e9))
        tilt = np.radians(20)
        e1, e2 = np.array([1.0, 0, 0]), np.array([0, np.cos(tilt), -np.sin(tilt)])
        apex = np.array([0, 0, -3.0])
        offsets = (rim - centre) * 1e-2
        pts = np.concatenate([apex[None], apex + offsets[:, :1] * e1 + offsets[:, 1:] * e2])
        tris = np.stack([np.zeros(n, int), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n], 1)
        scene = Scene([Mesh(pts.astype(np.float32), tris)], WHITE, [], cam)
        frame = tessera.render(scene, RenderSettings(W, H, aa="MSAA", aa_samples=16, passes=("coverage",),
                                                     lighting="UNLIT"))
    assert frame.report.plan.reason("clip") is Reason.TRIANGLES_CROSS
    assert (frame.coverage == 1).all()


def test_a_fan_across_the_near_plane_covers_what_it_should_once():
    """A disc fanned around a point in front of the camera, on a floor below
    it, whose rim runs behind the camera (w < 0) and far to the sides: every
    sample whose rays hit the disc beyond the near plane is covered exactly
    once, every other sample not at all, with 4x MSAA."""
    rng = np.random.default_rng(17)
    W, H, S = 64, 48, 4
    cam = Camera(look_at((0, 0, 1), (0, 5, 0.2)), perspective(np.radians(80), W / H, 0.05, 1e4))
    n = 400
    angles = np.sort(rng.uniform(0, 2 * np.pi, n))
    apex = np.array([0.3, 3.0, 0.0])
    rim = apex + np.stack([np.cos(angles), np.sin(angles), np.zeros(n)], 1) * 40.0
    pts = np.concatenate([apex[None], rim]).astype(np.float32)
    tris = np.stack([np.zeros(n, int), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n], 1)
    frame = tessera.render(Scene([Mesh(pts, tris)], WHITE, [], cam),
                           RenderSettings(W, H, aa="MSAA", aa_samples=S, passes=("coverage", "depth"),
                                          lighting="UNLIT"))
    assert frame.report.plan.reason("clip") is Reason.TRIANGLES_CROSS
    behind = axial_depth(cam, pts.astype(np.float64)) < 0
    assert behind.sum() > 100
    rim64 = pts[1:, :2].astype(np.float64)
    edge = np.roll(rim64, -1, axis=0) - rim64

    def disc_hits(o, d):      # the floor z = 0 inside the (convex) rim, beyond the near plane
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -o[..., 2] / d[..., 2]
        p = o + t[..., None] * d
        inside = ((p[..., None, 1] - rim64[:, 1]) * edge[:, 0] - (p[..., None, 0] - rim64[:, 0]) * edge[:, 1] > 0).all(-1)
        return (t > 0) & inside & (axial_depth(cam, p) > 0.05)

    covered = _check_against_rays(frame, cam, None, W, H, S, hits=disc_hits)
    assert covered > 0.3 * W * H * S
    check_passes(frame, 0.05, 1e4)
