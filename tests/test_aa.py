"""Anti-aliasing: sample positions, SSAA, FXAA, TAA, ground truth, anisotropic filtering."""
import numpy as np
import pytest

import tessera
from tessera import pipeline
from tessera.aa import (clip_to_box, halton, halton_jitter, render_ground_truth, sample_offsets,
                        stratified_jitter)
from tessera.limits import SUBPIXEL_ONE
from tessera.post import fxaa
from tessera.shapes import checker, grid_plane

from helpers import flat_mesh, pixel_camera


def psnr(a, b):
    a, b = np.clip(a[..., :3], 0, 1), np.clip(b[..., :3], 0, 1)
    return 10 * np.log10(1 / np.mean((a - b) ** 2))


def wires_scene(W, H):
    """Thin slanted dark wires over a bright wall: geometry aliasing only."""
    tris = []
    for i in range(9):
        x = 6 + i * 7.3
        dx = 0.25 + 0.12 * i     # from a quarter pixel to about 1.2 pixels wide
        tris += [[(x, 1), (x + dx, 1), (x + 9 + dx, H - 1)], [(x, 1), (x + 9 + dx, H - 1), (x + 9, H - 1)]]
    wires = flat_mesh(tris, "wires", z=0.5)
    wires.material_indices[:] = 1
    wall = flat_mesh([[(0, 0), (W, 0), (W, H)], [(0, 0), (W, H), (0, H)]], "wall")
    mats = [tessera.Material("wall", kd=(0.9, 0.9, 0.85)), tessera.Material("wire", kd=(0.05, 0.05, 0.08))]
    return tessera.Scene([wall, wires], mats, [], pixel_camera(W, H))


def test_msaa_4x_uses_the_standard_positions():
    # D3D/Vulkan 4x in 1/16 pixel from the centre, y down: (-2,-6), (6,-2), (-6,2), (2,6)
    offsets = sample_offsets(4) / SUBPIXEL_ONE
    d3d = np.stack([offsets[:, 0] - 0.5, 0.5 - offsets[:, 1]], axis=1) * 16
    assert np.array_equal(d3d, [[-2, -6], [6, -2], [-6, 2], [2, 6]])
    for n in (2, 8, 16):
        pts = sample_offsets(n)
        assert len(np.unique(pts, axis=0)) == n and (pts >= 0).all() and (pts <= 256).all()


def test_halton_and_stratified_sequences():
    assert [halton(i, 2) for i in (1, 2, 3, 4)] == [0.5, 0.25, 0.75, 0.125]
    assert np.allclose([halton(i, 3) for i in (1, 2, 3)], [1 / 3, 2 / 3, 1 / 9])
    j = halton_jitter(16)
    assert j.shape == (16, 2) and (np.abs(j) <= 0.5).all()
    # base 2: the first 16 x-offsets are the 16 strata of the pixel, once each
    assert sorted(np.floor((j[:, 0] + 0.5) * 16).astype(int)) == list(range(16))
    s = stratified_jitter(16)
    cells = np.floor((s + 0.5) * 16).astype(int)
    assert len({tuple(c) for c in cells}) == 256


def test_ssaa_is_the_box_mean_of_a_regular_grid_of_jittered_frames():
    W, H = 40, 30
    scene = wires_scene(W, H)
    settings = tessera.RenderSettings(W, H, lighting="UNLIT")
    for k in (2, 3, 4):
        ss = tessera.render(scene, tessera.RenderSettings(W, H, lighting="UNLIT", aa="SSAA", aa_samples=k * k))
        acc = np.zeros((H, W, 4))
        for i in range(k):
            for j in range(k):
                jit = ((i + 0.5) / k - 0.5, (j + 0.5) / k - 0.5)
                acc += pipeline.render_pass(scene, settings, jitter=jit).color
        assert np.abs(ss.color - acc / k ** 2).max() < 1e-5
        assert ss.report.ran("resolve")


def test_msaa_and_ssaa_reduce_error_against_ground_truth():
    W, H = 80, 48
    scene = wires_scene(W, H)
    base = dict(width=W, height=H, lighting="UNLIT")
    gt = render_ground_truth(scene, tessera.RenderSettings(**base)).color
    err = {name: psnr(tessera.render(scene, tessera.RenderSettings(**base, aa=aa, aa_samples=n)).color, gt)
           for name, aa, n in (("none", "NONE", 4), ("msaa4", "MSAA", 4), ("msaa16", "MSAA", 16),
                               ("ssaa16", "SSAA", 16), ("taa16", "TAA", 16))}
    assert err["msaa4"] > err["none"] + 5
    assert err["msaa16"] > err["msaa4"] + 2
    assert err["ssaa16"] > err["msaa4"]
    # 16 Halton sub-frames accumulate like 16 samples; how close they come to a
    # 4x4 grid depends on the pattern's fit to the edges (the AA study measures it)
    assert err["taa16"] > err["msaa4"] + 5 and err["taa16"] > err["ssaa16"] - 3, err


def test_fxaa_smooths_edges_and_leaves_flat_regions_alone():
    W, H = 48, 40
    scene = wires_scene(W, H)
    aliased = tessera.render(scene, tessera.RenderSettings(W, H, lighting="UNLIT"))
    smoothed = fxaa(aliased.color)
    changed = np.any(smoothed != aliased.color, axis=-1)
    assert changed.sum() > 50
    # pixels FXAA touches sit next to an edge: in a constant 3x3 neighbourhood it changes nothing
    c = aliased.color[..., 1]
    flat = np.zeros_like(changed)
    flat[1:-1, 1:-1] = np.all([np.roll(np.roll(c, dy, 0), dx, 1)[1:-1, 1:-1] == c[1:-1, 1:-1]
                               for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0)
    assert not (changed & flat).any()
    # the blend produces intermediate values along the edges, within the range of the originals
    assert ((smoothed[changed, 1] > 0.06) & (smoothed[changed, 1] < 0.89)).mean() > 0.5
    assert smoothed.min() >= 0 and np.isfinite(smoothed).all()
    # a contrast below the minimum threshold (0.0833 in sRGB luma) is left alone
    low = np.full((16, 16, 4), 0.2, np.float32)
    low[:, 8:, :3] = 0.215
    assert np.array_equal(fxaa(low), low)
    via_settings = tessera.render(scene, tessera.RenderSettings(W, H, lighting="UNLIT", aa="FXAA"))
    assert np.array_equal(via_settings.color, smoothed) and via_settings.report.ran("fxaa")


def test_taa_clip_applies_with_motion_only():
    from tessera.aa import taa_blend
    history = np.zeros((5, 5, 4), np.float32)
    history[2, 2] = (1, 1, 1, 1)          # a bright history pixel the current frame no longer has
    current = np.full((5, 5, 4), 0.2, np.float32)
    still = taa_blend(history, current, 0.5, motion_pixels=0.0)
    moving = taa_blend(history, current, 0.5, motion_pixels=1.0)
    assert np.allclose(still[2, 2], 0.5 * 1 + 0.5 * 0.2)          # kept, then blended
    assert np.allclose(moving[2, 2], 0.2, atol=1e-6)             # clipped to the neighbourhood first


def test_neighbourhood_clip_moves_outliers_onto_the_box():
    lo = np.zeros((1, 1, 4))
    hi = np.ones((1, 1, 4))
    inside = np.full((1, 1, 4), 0.3)
    assert np.array_equal(clip_to_box(inside, lo, hi), inside)
    outside = np.array([[[3.0, 0.5, 0.5, 0.5]]])
    clipped = clip_to_box(outside, lo, hi)
    assert np.allclose(clipped, [[[1.0, 0.5, 0.5, 0.5]]], atol=1e-6)


def _horizon_scene(W, H, texture_filter):
    p, t, uv = grid_plane(400.0, 8, uv_repeat=200.0)
    tex = tessera.Texture.from_array(checker(256, 8), colorspace="linear")
    cam = tessera.Camera(tessera.look_at((0, -10, 1.5), (0, 40, 0)), tessera.perspective(0.8, W / H, 0.1, 1000))
    mat = tessera.Material("checker", kd=tex, filter=None)
    return tessera.Scene([tessera.Mesh(p, t, uvs=uv)], [mat], [], cam), tessera.RenderSettings(
        W, H, lighting="UNLIT", texture_filter=texture_filter)


def test_on_a_horizon_plane_trilinear_beats_bilinear_and_anisotropic_beats_trilinear():
    W, H = 96, 64
    scene, settings = _horizon_scene(W, H, "BILINEAR")
    gt = render_ground_truth(scene, settings).color
    err = {f: psnr(tessera.render(scene, _horizon_scene(W, H, f)[1]).color, gt)
           for f in ("NEAREST", "BILINEAR", "TRILINEAR", "ANISOTROPIC")}
    assert err["TRILINEAR"] > err["BILINEAR"] and err["TRILINEAR"] > err["NEAREST"], err
    assert err["ANISOTROPIC"] > err["TRILINEAR"] + 0.5, err


def test_taa_jitter_is_centred_so_the_accumulated_frame_is_not_shifted():
    for n in (1, 2, 4, 8, 16, 32):
        assert np.abs(halton_jitter(n).mean(axis=0)).max() < 1e-12, n
    # one sub-frame is then the unjittered frame
    scene, settings = _horizon_scene(48, 32, "TRILINEAR")
    taa1 = tessera.render(scene, tessera.RenderSettings(48, 32, lighting="UNLIT", aa="TAA", aa_samples=1,
                                                        texture_filter="TRILINEAR")).color
    assert np.array_equal(taa1, tessera.render(scene, settings).color)


@pytest.mark.parametrize("samples", [2, 4, 8, 16])
def test_msaa_shades_a_fully_covered_pixel_at_its_centre(samples):
    """Inside a triangle MSAA must equal no AA: one shade at the pixel centre,
    not at the sample pattern's centroid (16x's is 1/32 px off the centre)."""
    W, H = 64, 48
    scene, _ = _horizon_scene(W, H, "TRILINEAR")
    p = np.array([(-1000.0, -20.0, 0.0), (1000.0, -20.0, 0.0), (0.0, 1000.0, 0.0)])
    scene.meshes[0] = tessera.Mesh(p, np.array([[0, 1, 2]]), uvs=(p[:, :2] / 4)[None])   # one triangle
    kw = dict(lighting="UNLIT", texture_filter="TRILINEAR")
    plain = tessera.render(scene, tessera.RenderSettings(W, H, **kw)).color
    msaa = tessera.render(scene, tessera.RenderSettings(W, H, aa="MSAA", aa_samples=samples,
                                                        passes=("coverage",), **kw))
    full = (msaa.coverage == 1).all(axis=-1)
    assert full.mean() > 0.5
    assert np.abs(msaa.color[full] - plain[full]).max() < 1e-6


def _recorded(scene, settings):
    """A TemporalHistory holding ``scene`` rendered with ``settings`` (which must ask for mesh_index)."""
    from tessera.temporal import SINGLE, TemporalHistory
    frame = tessera.render(scene, settings)
    history = TemporalHistory()
    history.record(scene, frame.color, frame.mesh_index, np.full_like(frame.mesh_index, SINGLE), settings.width,
                   settings.height, 1)
    return history


def test_taa_history_is_reprojected_for_camera_motion():
    from tessera.aa import reproject
    from tessera.demo import demo_scene, demo_settings
    W, H = 96, 64
    scene = demo_scene(W, H)
    settings = demo_settings(W, H, passes=("depth", "mesh_index"))
    history = _recorded(scene, settings)
    # move the camera sideways: the reprojected previous frame must match the new frame
    moved = tessera.look_at((0.25, -6.0, 2.6), (0.45, 0.0, 0.7))
    scene.camera = tessera.Camera(moved, scene.camera.projection)
    second = tessera.render(scene, settings)
    r = reproject(history, scene, second.depth, second.mesh_index)
    assert r.valid.mean() > 0.5 and r.motion[r.valid].max() > 1.0
    # away from edges (where a pixel's neighbours differ) the reprojection is exact up to filtering
    smooth = r.valid & (r.motion > 0)
    err = np.abs(r.color[..., :3] - second.color[..., :3]).max(axis=-1)
    assert np.median(err[smooth]) < 0.02


FOCAL = 40.0   # pixels


def _card_scene(W, H, card_offset=(0.0, 0.0, 0.0), card_key=None, wall_key=None):
    """A wall 20 units in front of a camera at the origin (looking down -z) and
    a 2 x 2 card at z = -5, moved by ``card_offset``; UNLIT, flat colours."""
    camera = tessera.Camera(np.eye(4), tessera.perspective(2 * np.arctan(H / 2 / FOCAL), W / H, 0.1, 100))

    def quad(z, half, name, offset, key, material):
        p = np.array([(-half, -half, 0), (half, -half, 0), (half, half, 0), (-half, half, 0)], float)
        m = np.eye(4)
        m[:3, 3] = (offset[0], offset[1], z + offset[2])
        return tessera.Mesh(p, [[0, 1, 2], [0, 2, 3]], name=name, matrix=m, key=key, material_indices=[material] * 2)

    mats = [tessera.Material("wall", kd=(0.2, 0.3, 0.4)), tessera.Material("card", kd=(0.9, 0.6, 0.1))]
    return tessera.Scene([quad(-20, 100, "wall", (0, 0, 0), wall_key, 0),
                          quad(-5, 1.0, "card", card_offset, card_key, 1)], mats, [], camera)


@pytest.mark.parametrize("jitter", [(0.0, 0.0), (0.3, -0.2)])
def test_taa_reprojection_follows_a_moving_object_exactly(jitter):
    """The card moves by (0.3, -0.2, 0.5) between frames (towards the camera), the
    wall stays: per pixel, the motion back to the previous frame is the card's
    analytic perspective motion on the card, zero on the wall, and the wall the
    card uncovered has no history."""
    from tessera.aa import reproject
    W, H = 64, 48
    settings = tessera.RenderSettings(W, H, lighting="UNLIT", passes=("depth", "mesh_index"))
    before = _card_scene(W, H)
    history = _recorded(before, settings)
    after = _card_scene(W, H, card_offset=(0.3, -0.2, 0.5))
    frame = pipeline.render_pass(after, settings, jitter=jitter)
    r = reproject(history, after, frame.depth, frame.mesh_index, jitter)
    # the point each pixel samples, on the unjittered screen, relative to the image centre (y up)
    rows, cols = np.mgrid[0:H, 0:W]
    u = cols + 0.5 - W / 2 - jitter[0]
    v = (H - 1 - rows) + 0.5 - H / 2 - jitter[1]
    card = frame.mesh_index == 1
    assert card.sum() > 200
    # on the card (now at depth 4.5) the point is X = u 4.5 / f; it was at X - 0.3, depth 5
    expected_u = (u * 4.5 / FOCAL - 0.3) * FOCAL / 5.0 - u
    expected_v = (v * 4.5 / FOCAL + 0.2) * FOCAL / 5.0 - v
    assert r.valid[card].all()
    assert np.abs(r.offset[..., 0] - expected_u)[card].max() < 1e-6
    assert np.abs(r.offset[..., 1] - expected_v)[card].max() < 1e-6
    assert np.abs(r.offset[card]).max() > 1.0          # it did move, by more than a pixel
    wall = frame.mesh_index == 0
    assert np.abs(r.offset[wall]).max() < 1e-9
    # the wall the card covered before and no longer covers has no history; the rest has
    was_card = history.pixel_mesh == 1
    uncovered = wall & was_card
    assert uncovered.sum() > 10 and not r.valid[uncovered].any()
    assert r.valid[wall & ~was_card].all()
    # where it is valid, the history sampled there is the colour of the same surface
    assert np.allclose(r.color[wall & r.valid][:, :3], (0.2, 0.3, 0.4), atol=1e-6)


def test_taa_reprojection_gives_new_or_ambiguous_instances_no_history():
    from tessera.aa import reproject
    W, H = 64, 48
    settings = tessera.RenderSettings(W, H, lighting="UNLIT", passes=("depth", "mesh_index"))
    history = _recorded(_card_scene(W, H, card_key="card A"), settings)
    for scene in (_card_scene(W, H, card_key="card B"),                       # another instance
                  _card_scene(W, H, card_key="same", wall_key="same")):       # keys that tell nothing apart
        frame = tessera.render(scene, settings)
        r = reproject(history, scene, frame.depth, frame.mesh_index)
        assert not r.valid[frame.mesh_index == 1].any()
    with pytest.raises(ValueError, match="key .* must be hashable"):
        tessera.Mesh(np.zeros((3, 3)), [[0, 1, 2]], key=["unhashable"])


def test_mesh_index_pass_names_the_mesh_of_each_pixel_unblended():
    W, H = 64, 48
    scene = _card_scene(W, H)
    left = scene.meshes[0] = _card_scene(W, H, card_offset=(-2.2, 0.0, 0.0)).meshes[1]   # no wall: two cards
    left.material_indices = np.zeros(2, np.int32)                                       # in the wall's colour
    for settings in (tessera.RenderSettings(W, H, lighting="UNLIT", passes=("depth", "mesh_index")),
                     tessera.RenderSettings(W, H, lighting="UNLIT", aa="MSAA", aa_samples=8,
                                            passes=("depth", "mesh_index"), region=(8, 4, 60, 40))):
        frame = tessera.render(scene, settings)
        index = frame.mesh_index
        assert index.dtype == np.int32 and set(np.unique(index)) == {-1, 0, 1}
        # the same sample as depth: background exactly where depth is
        assert np.array_equal(index == -1, np.isinf(frame.depth))
        # pixels a card covers whole are its own; partly covered ones one card's, never a blend
        red = frame.color[..., 0]
        assert (index[np.abs(red - 0.9) < 1e-6] == 1).all() and (index[np.abs(red - 0.2) < 1e-6] == 0).all()
        assert (np.abs(red - 0.9) < 1e-6).sum() > 100 and (np.abs(red - 0.2) < 1e-6).sum() > 100
    # internal: not a file pass, but asked for by name
    assert "mesh_index" not in tessera.scene.PASSES and "mesh_index" in tessera.scene.INTERNAL_PASSES


def test_taa_without_a_fitting_history_is_the_frame_alone():
    """A first frame, a history of another size, or none: the same image."""
    from tessera.aa import TemporalHistory
    scene = _card_scene(64, 48, card_offset=(0.2, 0.1, 0.0))
    settings = tessera.RenderSettings(64, 48, aa="TAA", aa_samples=4)
    alone = tessera.render(scene, settings).color
    assert np.array_equal(tessera.render(scene, settings, history=TemporalHistory()).color, alone)
    other = TemporalHistory()
    tessera.render(scene, tessera.RenderSettings(32, 24, aa="TAA", aa_samples=4), history=other)
    assert np.array_equal(tessera.render(scene, settings, history=other).color, alone)


def test_taa_history_follows_a_moving_object_without_a_ghost():
    """A card sliding 1.6 px a frame across a wall, 12 frames with a carried
    history: the wall it left behind is the wall's colour again (no trail, as
    where the history mixed the card's edge into the wall), the card is the
    card's, and the frame is close to 16x16 supersampling."""
    from tessera.aa import TemporalHistory, render_ground_truth
    W, H = 64, 48
    settings = tessera.RenderSettings(W, H, lighting="UNLIT", aa="TAA", aa_samples=4)
    history = TemporalHistory()
    for f in range(12):
        scene = _card_scene(W, H, card_offset=(-1.0 + 0.2 * f, 0.0, 0.0))
        frame = tessera.render(scene, settings, history=history)
    assert frame.report.plan.facts("taa")["reprojected"] > 0.5
    truth = render_ground_truth(scene, tessera.RenderSettings(W, H, lighting="UNLIT")).color
    # pixels whose 5x5 neighbourhood is all wall (or all card) in the truth
    for colour in ((0.2, 0.3, 0.4), (0.9, 0.6, 0.1)):
        pure = (np.abs(truth[..., :3] - colour) < 1e-6).all(axis=-1)
        inner = np.ones_like(pure)
        for dy in range(-2, 3):
            for dx in range(-2, 3):
                inner &= np.roll(pure, (dy, dx), axis=(0, 1))
        assert inner.sum() > 100
        assert np.abs(frame.color[inner][:, :3] - colour).max() < 1e-5, colour
    assert psnr(frame.color, truth) > 40.0


def test_taa_history_refines_a_still_frame_by_frame():
    """Still wires thinner than a pixel: each frame adds new Halton points, so
    the carried frame is closer to 16x16 supersampling than a frame alone."""
    from tessera.aa import TemporalHistory, render_ground_truth
    W, H = 72, 40
    scene = wires_scene(W, H)
    settings = tessera.RenderSettings(W, H, lighting="UNLIT", aa="TAA", aa_samples=4)
    truth = render_ground_truth(scene, tessera.RenderSettings(W, H, lighting="UNLIT")).color
    history = TemporalHistory()
    for _ in range(6):
        carried = tessera.render(scene, settings, history=history).color
    alone = tessera.render(scene, settings).color
    assert psnr(carried, truth) > psnr(alone, truth) + 2.0, (psnr(carried, truth), psnr(alone, truth))


def test_taa_across_frames_uses_history_and_stays_finite():
    from tessera.aa import TemporalHistory
    from tessera.demo import demo_scene, demo_settings
    W, H = 64, 48
    scene = demo_scene(W, H)
    history = TemporalHistory()
    frames = []
    for t in range(3):
        scene.camera = tessera.Camera(tessera.look_at((0.05 * t, -6.0, 2.6), (0.2 + 0.05 * t, 0.0, 0.7)),
                                      scene.camera.projection)
        frames.append(tessera.render(scene, demo_settings(W, H, aa="TAA", aa_samples=2), history=history))
    assert history.valid_for(demo_settings(W, H)) and all(np.isfinite(f.color).all() for f in frames)
    assert frames[-1].report.plan.facts("taa")["reprojected"] > 0
    assert frames[0].report.plan.facts("taa")["reprojected"] is None        # the frame alone
    assert frames[-1].depth is None and frames[-1].mesh_index is None   # only used internally
