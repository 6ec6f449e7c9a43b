"""Rasterization: coverage, the top-left rule, watertightness, culling, the viewport."""
import numpy as np
import pytest

import tessera
from tessera.camera import viewport_matrix
from tessera.shapes import uv_sphere

from helpers import flat_mesh, render_flat


def test_viewport_matrix_is_the_notes_matrix():
    m = viewport_matrix(640, 480)
    expected = np.array([[320, 0, 0, 320], [0, 240, 0, 240], [0, 0, 1, 0], [0, 0, 0, 1]], float)
    assert np.array_equal(m, expected)
    # NDC corners land on the screen's corners, the centre on the centre
    assert np.allclose(m @ [-1, -1, 0, 1], [0, 0, 0, 1]) and np.allclose(m @ [1, 1, 0, 1], [640, 480, 0, 1])


def test_single_triangle_coverage_within_one_perimeter_of_its_area(rng):
    W, H = 96, 80
    for _ in range(40):
        tri = rng.uniform([4, 4], [W - 4, H - 4], size=(3, 2))
        e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
        area = abs(e1[0] * e2[1] - e1[1] * e2[0]) / 2
        perimeter = sum(np.linalg.norm(tri[i] - tri[(i + 1) % 3]) for i in range(3))
        covered = render_flat([flat_mesh([tri])], W, H).color[..., 3].sum()
        assert abs(covered - area) <= perimeter, (tri, covered, area, perimeter)


def test_pixel_centre_sampling_of_an_axis_aligned_rectangle():
    # Every edge runs through a row or column of pixel centres: the top-left
    # rule gives the left and top edges' centres to the box and the right and
    # bottom edges' to its neighbours, so it covers exactly 10 x 6 centres.
    x0, y0, x1, y1 = 2.5, 3.5, 12.5, 9.5
    quad = [[(x0, y0), (x1, y0), (x1, y1)], [(x0, y0), (x1, y1), (x0, y1)]]
    frame = render_flat([flat_mesh(quad)], 16, 16, passes=("coverage",))
    cov = frame.coverage[::-1, :, 0]          # y up
    assert cov.max() == 1 and cov.sum() == 60
    ys, xs = np.nonzero(cov)
    # left edge (x = 2.5) and top edge (y = 9.5) are owned, right and bottom are not
    assert xs.min() == 2 and xs.max() == 11 and ys.min() == 4 and ys.max() == 9


def _fan(rng, n, centre, radius_lo, radius_hi):
    angles = np.sort(rng.uniform(0, 2 * np.pi, n))
    radii = rng.uniform(radius_lo, radius_hi, n)
    rim = centre + np.stack([np.cos(angles), np.sin(angles)], 1) * radii[:, None]
    return np.stack([np.broadcast_to(centre, (n, 2)), rim, np.roll(rim, -1, axis=0)], axis=1)


@pytest.mark.parametrize("aa,samples", [("NONE", 1), ("MSAA", 4), ("MSAA", 16)])
def test_fan_of_1000_triangles_covers_every_sample_exactly_once(rng, aa, samples):
    W, H = 80, 64
    centre = rng.uniform([20, 20], [60, 44])
    # rim far outside the frame (inside the guard band): every sample on screen is inside the fan
    fan = _fan(rng, 1000, centre, 4 * W, 8 * W)
    frame = render_flat([flat_mesh(fan)], W, H, aa=aa, aa_samples=samples, passes=("coverage",))
    assert frame.coverage.shape == (H, W, samples)
    assert frame.coverage.min() == 1 and frame.coverage.max() == 1


def test_fan_on_screen_has_no_double_hits_and_the_right_area(rng):
    W, H = 96, 96
    fan = _fan(rng, 1200, rng.uniform([40, 40], [56, 56]), 20, 40)
    frame = render_flat([flat_mesh(fan)], W, H, passes=("coverage",))
    assert frame.coverage.max() == 1
    rim = fan[:, 1]
    area = 0.5 * abs(np.sum(rim[:, 0] * np.roll(rim[:, 1], -1) - np.roll(rim[:, 0], -1) * rim[:, 1]))
    perimeter = np.linalg.norm(rim - np.roll(rim, -1, axis=0), axis=1).sum()
    assert abs(frame.coverage.sum() - area) <= perimeter


@pytest.mark.parametrize("aa,samples", [("NONE", 1), ("MSAA", 4)])
def test_closed_sphere_covers_each_sample_zero_or_two_times(aa, samples):
    W, H = 96, 96
    p, t, _ = uv_sphere(48, 24)
    cam = tessera.Camera(tessera.look_at((0.3, -3.2, 0.7), (0, 0, 0)), tessera.perspective(np.radians(45), 1, 0.1, 10))
    scene = tessera.Scene([tessera.Mesh(p, t, name="sphere")], [], [], cam)
    frame = tessera.render(scene, tessera.RenderSettings(W, H, lighting="UNLIT", aa=aa, aa_samples=samples,
                                                        passes=("coverage",)))
    counts = np.unique(frame.coverage)
    # a ray through a closed convex mesh crosses it twice: any 1 is a hole, any 3 a double hit
    assert set(counts.tolist()) == {0, 2}
    assert (frame.coverage == 2).sum() > 0.2 * W * H * samples


def _ray_triangle(o, d, tri):
    """Moller-Trumbore: ray parameter of the hit, and how far inside (min barycentric)."""
    e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
    p = np.cross(d, e2)
    det = e1 @ p
    s = o - tri[0]
    u = (s @ p) / det
    q = np.cross(s, e1)
    v = (d @ q) / det
    t = (e2 @ q) / det
    return t, min(u, v, 1 - u - v)


def test_interpenetrating_triangles_keep_the_nearer_one_per_pixel():
    W, H = 64, 64
    cam = tessera.Camera(tessera.look_at((0, 0, 5), (0, 0, 0), (0, 1, 0)), tessera.perspective(np.radians(40), 1, 0.5, 20))
    # two large triangles tilted opposite ways in x, crossing along x = 0.1
    a = np.array([[-2, -2, 0.3 * -2 - 0.03], [2, -2, 0.3 * 2 - 0.03], [0, 2.5, -0.03]])
    b = np.array([[-2, -2.2, -0.3 * -2 + 0.03], [2, -2.2, -0.3 * 2 + 0.03], [0, 2.3, 0.03]])
    mesh = tessera.Mesh(np.concatenate([a, b]), [[0, 1, 2], [3, 4, 5]], material_indices=[0, 1])
    mats = [tessera.Material("red", kd=(1, 0, 0)), tessera.Material("green", kd=(0, 1, 0))]
    frame = tessera.render(tessera.Scene([mesh], mats, [], cam), tessera.RenderSettings(W, H, lighting="UNLIT"))
    inv = np.linalg.inv(cam.projection @ cam.view)
    seen = {"red": 0, "green": 0}
    for r in range(H):
        for c in range(W):
            ndc = np.array([(c + 0.5) / W * 2 - 1, (H - 1 - r + 0.5) / H * 2 - 1, -1, 1])
            near, far = inv @ ndc, inv @ (ndc + [0, 0, 2, 0])
            o = near[:3] / near[3]
            d = far[:3] / far[3] - o
            t_a, in_a = _ray_triangle(o, d, a)
            t_b, in_b = _ray_triangle(o, d, b)
            if min(abs(in_a), abs(in_b)) < 1e-3 or abs(t_a - t_b) < 1e-4:
                continue  # on an edge or on the crossing line: either answer is right
            hits = [(t, name) for t, inside, name in ((t_a, in_a, "red"), (t_b, in_b, "green")) if inside > 0]
            pixel = frame.color[r, c]
            if not hits:
                assert pixel[3] == 0
                continue
            expected = min(hits)[1]
            assert (pixel[0] == 1) == (expected == "red") and (pixel[1] == 1) == (expected == "green"), (r, c)
            seen[expected] += 1
    assert seen["red"] > 300 and seen["green"] > 300, seen


def test_backface_culling_honours_the_winding():
    ccw = [[(4, 4), (28, 4), (4, 28)]]
    cw = [[(4, 4), (4, 28), (28, 4)]]
    for tris, visible in ((ccw, True), (cw, False)):
        culled = render_flat([flat_mesh(tris)], 32, 32, backface_culling=True).color[..., 3].sum()
        kept = render_flat([flat_mesh(tris)], 32, 32).color[..., 3].sum()
        assert kept > 200
        assert (culled == kept) if visible else (culled == 0)
    # a mirroring object matrix flips the winding back, so the mirrored front face stays front
    m = np.diag([-1.0, 1.0, 1.0, 1.0])
    m[0, 3] = 32
    mirrored = tessera.Mesh(flat_mesh(ccw).positions, [[0, 1, 2]], matrix=m)
    frame = render_flat([mirrored], 32, 32, backface_culling=True)
    assert frame.color[..., 3].sum() > 200


def test_rotating_vertex_order_changes_nothing(rng):
    tri = rng.uniform(2, 30, size=(3, 2))
    frames = [render_flat([flat_mesh([np.roll(tri, k, axis=0)])], 32, 32, passes=("coverage",)) for k in range(3)]
    for f in frames[1:]:
        assert np.array_equal(f.coverage, frames[0].coverage)
        assert np.array_equal(f.color, frames[0].color)


def test_one_and_two_threads_are_bit_identical():
    from tessera.demo import demo_scene, demo_settings
    scene = demo_scene(160, 96)
    a = tessera.render(scene, demo_settings(160, 96, threads=1, passes=("depth", "normal", "uv")))
    b = tessera.render(scene, demo_settings(160, 96, threads=2, passes=("depth", "normal", "uv")))
    for name in ("color", "depth", "normal", "uv"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_zero_area_triangles_are_dropped_and_reported():
    tris = [[(3, 3), (10, 10), (20, 20)], [(5, 5), (5.001, 5.001), (5, 5)]]
    frame = render_flat([flat_mesh(tris)], 32, 32)
    assert frame.color[..., 3].sum() == 0
    assert frame.report.plan.facts("setup")["degenerate"] == 2


def test_c_triangle_setup_equals_the_numpy_setup(rng):
    from tessera.raster import setup_screen_triangles, setup_triangles
    W, H = 160, 120
    verts = np.concatenate([rng.uniform(-1.3, 1.3, (600, 2)), rng.uniform(-0.9, 0.9, (600, 1)),
                            rng.uniform(0.5, 3.0, (600, 1))], axis=1)
    verts[:, :3] *= verts[:, 3:]                      # homogeneous clip coordinates, w > 0
    verts[:40, 3] = -0.2                              # some behind the camera: those need clipping
    tris = rng.integers(0, 600, (9000, 3)).astype(np.int32)   # over 4096: two threads split it
    for culling in (False, True):
        for region in (None, (10, 20, 100, 90)):
            fast, cuts, clipped = setup_screen_triangles(verts, tris, W, H, culling, region, threads=2)
            one, _, _ = setup_screen_triangles(verts, tris, W, H, culling, region, threads=1)
            for name in ("xy", "screen", "bbox", "depth", "inv_w", "piece", "piece_bary", "orig"):
                assert np.array_equal(getattr(fast, name), getattr(one, name)), name
            assert clipped > 0 and cuts >= clipped
            ref = setup_triangles(verts[tris], None, None, W, H, culling, region)
            # the NumPy path on everything, then the same clipped pieces: compare the unclipped rows
            unclipped = ~np.isin(fast.orig, np.nonzero((verts[tris][..., 3] < 0).any(axis=1))[0])
            mask = np.isin(ref.orig, fast.orig[unclipped])
            for name in ("xy", "screen", "bbox", "depth", "inv_w", "piece", "orig"):
                assert np.array_equal(getattr(fast, name)[unclipped], getattr(ref, name)[mask]), name
            assert (np.diff(fast.orig) >= 0).all()     # submission order is kept


@pytest.mark.parametrize("bad", [-1, 3, 2**31 - 1])
def test_kernels_refuse_vertex_indices_out_of_range(bad):
    """The kernels check the indices they are given (one vectorized pass), whatever the caller."""
    from tessera import _kernels
    from tessera.raster import setup_screen_triangles
    clip = np.array([[0, 0, 0, 1], [0.5, 0, 0, 1], [0, 0.5, 0, 1]], np.float64)
    tris = np.zeros((5000, 3), np.int32)
    tris[:, 1], tris[:, 2] = 1, 2
    tris[4321, 1] = bad
    with pytest.raises(ValueError, match="vertex index out of range"):
        setup_screen_triangles(clip, tris, 16, 16)
    world = clip[:, :3].copy()
    out = [np.empty((5000, 3, 3), np.float32), np.empty((5000, 3), np.float32), np.empty((5000, 3, 3), np.float32)]
    with pytest.raises(ValueError, match="indices"):
        _kernels.assemble_mesh(world, tris, out[0], out[1], out[2], True, np.zeros(1, np.float32),
                               (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), (0, 1, 2), np.empty(5000, np.float32),
                               (0.0, 0.0, 5.0), (0.0, 0.0, -1.0), False, 2)
