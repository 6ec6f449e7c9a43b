"""kernels/clip.c against the NumPy clipping (clip.py + raster.setup_triangles,
tessera.reference.setup_screen_triangles): the same screen-triangle records,
bit for bit and in the same order, on random and extreme triangles."""
import numpy as np
import pytest

from tessera import _kernels, reference
from tessera.clip import clip_planes, clip_triangles
from tessera.raster import setup_screen_triangles

W, H = 160, 120
FIELDS = ("xy", "screen", "bbox", "depth", "inv_w", "piece", "piece_bary", "orig")


def assert_same_setup(clip_vertices, corner_vertex, culling=False, region=None, threads=2):
    fast, cuts, clipped = setup_screen_triangles(clip_vertices, corner_vertex, W, H, culling, region, threads)
    ref, ref_cuts, ref_clipped = reference.setup_screen_triangles(clip_vertices, corner_vertex, W, H, culling, region)
    for name in FIELDS:
        a, b = getattr(fast, name), getattr(ref, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert a.tobytes() == b.tobytes(), name      # bit for bit, NaN and the sign of zero included
    assert (fast.culled, fast.degenerate, fast.offscreen) == (ref.culled, ref.degenerate, ref.offscreen)
    assert (cuts, clipped) == (ref_cuts, ref_clipped)
    return fast, clipped


def random_clip(rng, kind, n):
    """n x 4 homogeneous vertices of one kind of hard input."""
    v = rng.normal(size=(n, 4))
    if kind == "ordinary":
        v *= [3, 3, 3, 1.5]
    elif kind == "huge":           # far past the guard band, up to 1e15 x w
        v[:, :2] *= 10.0 ** rng.uniform(0, 15, (n, 1))
        v[:, 3] = np.abs(v[:, 3])
    elif kind == "w near 0":       # both signs, down to 1e-300, z near +-w
        v[:, 3] = 10.0 ** rng.uniform(-300, -1, n) * rng.choice([-1, 1], n)
        v[:, 2] = v[:, 3] * rng.uniform(-1.2, 1.2, n)
    elif kind == "several planes":  # across the near plane and both guard bands at once
        v *= [400, 400, 2, 1]
    elif kind == "degenerate":     # two corners equal, or all three on a line
        v[:, 3] = rng.uniform(-0.5, 3, n)
        c = v.reshape(-1, 3, 4)
        half = len(c) // 2
        c[:half, 1] = c[:half, 0]
        c[half:, 2] = 0.5 * (c[half:, 0] + c[half:, 1])
    return v


KINDS = ["ordinary", "huge", "w near 0", "several planes", "degenerate"]


@pytest.mark.parametrize("kind", KINDS)
def test_c_clipper_equals_numpy_clipper(rng, kind):
    t = 6000                                                   # over 4096 flagged: two chunks on two threads
    clip = random_clip(rng, kind, 3 * t)
    tris = np.arange(3 * t, dtype=np.int32).reshape(t, 3)
    for culling in (False, True):
        for region in (None, (10, 20, 100, 90)):
            for threads in (1, 2):
                with np.errstate(all="ignore"):    # the NumPy side casts NaN screen coordinates (w = 0)
                    assert_same_setup(clip, tris, culling, region, threads)


def test_c_clipper_equals_numpy_clipper_on_shared_vertices(rng):
    """Indexed triangles mixing clipped and unclipped ones, in a random order:
    the pieces land between the unclipped rows in submission order."""
    v = np.concatenate([rng.uniform(-1.6, 1.6, (800, 2)), rng.uniform(-1.2, 1.2, (800, 1)),
                        rng.uniform(0.5, 3.0, (800, 1))], axis=1)
    v[:, :3] *= v[:, 3:]
    v[:60, 3] = -0.3
    v[60:120, :2] *= 1e4
    tris = rng.integers(0, 800, (12000, 3)).astype(np.int32)
    fast, clipped = assert_same_setup(v, tris, culling=True)
    assert clipped > 4096 and len(fast.piece_bary) > 0
    assert (np.diff(fast.orig) >= 0).all()


def test_a_triangle_can_leave_more_pieces_than_a_fan_of_its_polygon():
    """Clipping piece by piece (as clip.py does) also splits the pieces' inner
    edges, so one triangle can leave more than the 7 pieces of a fan over the
    9-gon; the C clipper keeps every one, in the same order."""
    rng = np.random.default_rng(5)
    v = rng.normal(size=(200000, 3, 4)) * rng.choice([1, 30, 1000], size=(200000, 1, 4))
    v[..., 3] = np.abs(v[..., 3]) * rng.choice([1, -1], p=[0.8, 0.2], size=(200000, 3))
    _, _, orig, _ = clip_triangles(v, W, H)
    many = np.flatnonzero(np.bincount(orig, minlength=len(v)) > 7)
    assert len(many)
    corners = v[many].reshape(-1, 4)
    tris = np.arange(len(corners), dtype=np.int32).reshape(-1, 3)
    assert_same_setup(corners, tris, threads=1)


def test_more_pieces_than_triangles_grow_the_records():
    """Every triangle crosses the near plane with two corners in front: two
    pieces each, more rows than triangles."""
    tri = np.array([[-0.5, -0.5, 0.0, 1.0], [0.5, -0.5, 0.0, 1.0], [0.0, 0.5, -3.0, 1.0]])
    clip = np.tile(tri, (5000, 1)) * np.repeat(np.linspace(0.5, 2, 5000), 3)[:, None]
    tris = np.arange(len(clip), dtype=np.int32).reshape(-1, 3)
    fast, _ = assert_same_setup(clip, tris)
    assert len(fast) == 2 * len(tris)


def _count_then_fill(clip, tris, tamper=lambda needs_clip: None):
    gx, gy = clip_planes(W, H)[[2, 4], 3]
    t = len(tris)
    rows = [np.zeros((3 * t, k), dt) for k, dt in ((6, np.int32), (6, np.float64), (4, np.int32), (3, np.float32),
                                                   (3, np.float32), (1, np.int32), (1, np.int32))]
    needs_clip = np.zeros(t, np.uint8)
    kept, _, _, _, flagged, planes = _kernels.setup_triangles(clip, tris, W, H, 0, 0, W, H, False, gx, gy, *rows,
                                                              needs_clip, np.zeros(len(clip) * 64, np.uint8), 1)
    shared = (clip, tris, needs_clip, W, H, 0, 0, W, H, False, gx, gy, planes)
    pieces = _kernels.count_clipped_pieces(*shared, 1)[0]
    tamper(needs_clip)
    return _kernels.fill_clipped_pieces(*shared, kept, *rows, np.zeros((pieces + 64, 9)), 1)


def test_fill_refuses_counts_the_count_pass_did_not_write():
    tri = np.array([[-0.5, -0.5, 0.0, 1.0], [0.5, -0.5, 0.0, 1.0], [0.0, 0.5, -3.0, 1.0]])
    clip = np.concatenate([tri, tri * [1, 1, 0, 1]])
    tris = np.arange(6, dtype=np.int32).reshape(2, 3)
    assert _count_then_fill(clip, tris) == 3                     # one whole triangle, two pieces
    with pytest.raises(ValueError, match="piece count above 64"):
        _count_then_fill(clip, tris, lambda nc: nc.__setitem__(0, 200))
    with pytest.raises(ValueError, match="differ from the count"):
        _count_then_fill(clip, tris, lambda nc: nc.__setitem__(0, 2))


def test_count_refuses_a_plane_mask_out_of_range():
    clip = np.zeros((3, 4))
    with pytest.raises(ValueError, match="plane mask 64 out of range"):
        _kernels.count_clipped_pieces(clip, np.zeros((1, 3), np.int32), np.ones(1, np.uint8), W, H, 0, 0, W, H,
                                      False, 2.0, 2.0, 64, 1)


@pytest.mark.parametrize("threads", [3, 64])
def test_parallel_loops_run_every_chunk_once_with_more_threads_than_cores(rng, threads):
    """parallel_for's chunks are claimed by whichever thread comes first (the
    calling one included), so with 64 threads on 2 cores most start after the
    work is done: the records and the bins are those of one thread."""
    from tessera.raster import bin_triangles
    v = random_clip(rng, "ordinary", 3 * 9000)
    v[:, 3] = np.abs(v[:, 3]) + 0.5
    tris = np.arange(len(v), dtype=np.int32).reshape(-1, 3)
    one = setup_screen_triangles(v, tris, W, H, False, None, 1)[0]
    many = setup_screen_triangles(v, tris, W, H, False, None, threads)[0]
    for name in FIELDS:
        assert getattr(many, name).tobytes() == getattr(one, name).tobytes(), name
    for a, b in zip(bin_triangles(one, W, H, 1), bin_triangles(many, W, H, threads)):
        assert np.array_equal(a, b)
