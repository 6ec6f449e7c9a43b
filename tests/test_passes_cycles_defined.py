"""The passes defined as Cycles defines them (tessera.passes): Position, Mist, Emission and
Diffuse Color, each against its definition evaluated analytically, at the pixel centre for
Position and at every sample for the passes resolved by coverage."""
import numpy as np
import pytest

import tessera
from analytic import pixel_centres, ray_plane, rays
from tessera.limits import SUBPIXEL_ONE
from tessera.samples import sample_offsets

W, H = 96, 72
# the quad on z = 0 that the tilted camera sees whole, with background around it
X0, X1, Y0, Y1 = -1.3, 1.7, -1.1, 1.45


def quad_mesh(x0=X0, x1=X1, y0=Y0, y1=Y1, name="quad", material=0, z=0.0):
    pos = np.array([(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)], np.float32)
    return tessera.Mesh(pos, np.array([(0, 1, 2), (0, 2, 3)], np.int32), name=name,
                        material_indices=np.full(2, material, np.int32))


def tilted_camera(orthographic=False):
    view = tessera.look_at((0.8, -3.0, 2.2), (0.2, 0.1, 0.0))
    projection = (tessera.orthographic(2.0, 1.5, 0.1, 50.0) if orthographic
                  else tessera.perspective(0.75, W / H, 0.1, 50.0))
    return tessera.Camera(view, projection)


def quad_scene(camera, mist=None):
    return tessera.Scene([quad_mesh()], [tessera.Material("m", kd=(0.5, 0.5, 0.5))], [], camera, mist=mist)


def surface_hits(camera, sx, sy):
    """World points where the rays through screen points (sx, sy) meet z = 0, and whether in the quad."""
    origin, direction = rays(camera, W, H, sx, sy)
    hit = ray_plane(origin, direction, (0, 0, 0), (0, 0, 1))
    inside = (hit[..., 0] > X0) & (hit[..., 0] < X1) & (hit[..., 1] > Y0) & (hit[..., 1] < Y1)
    return hit, inside


def cycles_mist_distance(camera, hit):
    """Cycles' camera_distance: the length to the camera centre, the axial depth for orthographic."""
    if camera.orthographic:
        return -(hit @ camera.view[2, :3] + camera.view[2, 3])
    return np.linalg.norm(hit - camera.position, axis=-1)


@pytest.mark.parametrize("orthographic", [False, True])
@pytest.mark.parametrize("aa,samples", [("NONE", 1), ("MSAA", 8)])
def test_position_is_the_world_point_seen_through_the_pixel_centre(orthographic, aa, samples):
    camera = tilted_camera(orthographic)
    settings = tessera.RenderSettings(width=W, height=H, aa=aa, aa_samples=samples, passes=("position", "depth"))
    frame = tessera.render(quad_scene(camera), settings)
    assert frame.position.shape == (H, W, 3) and frame.position.dtype == np.float32
    hit, inside = surface_hits(camera, *pixel_centres(W, H))
    covered = np.isfinite(frame.depth)
    assert inside.mean() > 0.3 and (~covered).mean() > 0.1
    assert (frame.position[~covered] == 0).all()                  # background: 0, as Cycles leaves it
    error = np.linalg.norm(frame.position[inside] - hit[inside], axis=-1)
    scale = np.linalg.norm(hit[inside] - camera.position, axis=-1)
    assert np.median(error / scale) < 1e-6 and (error / scale).max() < 2e-5


def mist_of(mist, distance):
    """Cycles' mist (kernel/film/data_passes.h) written out: saturate((d - start) / depth) ** falloff."""
    exponent = {"QUADRATIC": 2.0, "LINEAR": 1.0, "INVERSE_QUADRATIC": 0.5}[mist.falloff]
    return np.clip((distance - mist.start) / mist.depth, 0, 1) ** exponent


@pytest.mark.parametrize("orthographic", [False, True])
@pytest.mark.parametrize("falloff", ["QUADRATIC", "LINEAR", "INVERSE_QUADRATIC"])
@pytest.mark.parametrize("aa,samples", [("NONE", 1), ("MSAA", 4), ("MSAA", 16)])
def test_mist_is_the_mean_of_every_sample_s_mist(orthographic, falloff, aa, samples):
    """Each of a pixel's samples counts its own ray's surface (1 - m), background samples 0, and the
    pixel is 1 - their mean: Cycles' accumulation, at MSAA's sample positions."""
    camera = tilted_camera(orthographic)
    mist = tessera.Mist(start=3.0, depth=2.0, falloff=falloff)
    settings = tessera.RenderSettings(width=W, height=H, aa=aa, aa_samples=samples, passes=("mist",))
    frame = tessera.render(quad_scene(camera, mist), settings)
    offsets = sample_offsets(samples) / SUBPIXEL_ONE
    r, c = np.mgrid[0:H, 0:W]
    clear, seen = np.zeros((H, W)), np.zeros((H, W), int)
    for ox, oy in offsets:
        hit, inside = surface_hits(camera, c + ox, (H - 1 - r) + oy)
        clear += np.where(inside, 1 - mist_of(mist, cycles_mist_distance(camera, hit)), 0)
        seen += inside
    expected = 1 - clear / samples
    assert frame.mist.shape == (H, W) and frame.mist.dtype == np.float32
    spread = expected[(expected > 0.02) & (expected < 0.98)]
    assert spread.size > 0.2 * W * H                              # the ramp crosses the quad
    error = np.abs(frame.mist - expected)
    # vertices snap to the raster's fixed point: a sample within 1/256 px of the quad's border may flip
    assert (error < 2e-5).mean() > 0.995 and error.max() <= 1 / samples + 2e-5
    assert (frame.mist[seen == 0] == 1).mean() > 0.995             # background counts m = 1
    edge = (seen > 0) & (seen < samples)                           # partly covered pixels: coverage counts
    assert samples == 1 or (edge.sum() > 20 and (error[edge] < 2e-5).mean() > 0.9)


def test_mist_of_a_supersampled_frame_counts_its_sub_samples():
    camera = tilted_camera()
    mist = tessera.Mist(start=3.0, depth=2.0, falloff="LINEAR")
    frame = tessera.render(quad_scene(camera, mist), tessera.RenderSettings(
        width=W, height=H, aa="SSAA", aa_samples=4, passes=("mist",)))
    r, c = np.mgrid[0:H, 0:W]
    clear = np.zeros((H, W))
    for ox, oy in ((0.25, 0.25), (0.75, 0.25), (0.25, 0.75), (0.75, 0.75)):
        hit, inside = surface_hits(camera, c + ox, (H - 1 - r) + oy)
        clear += np.where(inside, 1 - mist_of(mist, cycles_mist_distance(camera, hit)), 0)
    error = np.abs(frame.mist - (1 - clear / 4))
    assert (error < 2e-5).mean() > 0.995 and error.max() <= 0.25 + 2e-5


def test_mist_settings_are_checked():
    with pytest.raises(ValueError, match="falloff 'CUBIC' is not one of"):
        tessera.Mist(falloff="CUBIC")
    with pytest.raises(ValueError, match="depth -1 must be a finite number >= 0"):
        tessera.Mist(depth=-1)
    with pytest.raises(ValueError, match="mist must be a tessera.Mist"):
        quad_scene(tilted_camera(), mist=(5, 25))


def test_a_mist_depth_of_zero_makes_every_surface_0_as_in_cycles():
    """Cycles' inverse depth is 0 for a depth of 0: m = 0 on every surface, so the pass is 0 there."""
    mist = tessera.Mist(start=1.0, depth=0.0, falloff="LINEAR")
    frame = tessera.render(quad_scene(tilted_camera(), mist), tessera.RenderSettings(
        width=W, height=H, passes=("mist", "depth")))
    covered = np.isfinite(frame.depth)
    assert covered.mean() > 0.3 and (frame.mist[covered] == 0).all() and (frame.mist[~covered] == 1).all()


# Two quads side by side, seen straight on by an orthographic camera where a world unit is a pixel;
# the left one ends at x = 8.4 (0.4 into column 8, on no sample: they lie on sixteenths), the right
# one at x = 14.5, after which the frame is background.
EW, EH, EDGE, END = 16, 8, 8.4, 14.5


def edge_scene(materials):
    camera = tessera.Camera(tessera.look_at((EW / 2, EH / 2, 10), (EW / 2, EH / 2, 0), up=(0, 1, 0)),
                            tessera.orthographic(EW / 2, EH / 2, 1.0, 20.0))
    return tessera.Scene([quad_mesh(0, EDGE, 0, EH, "left", 0), quad_mesh(EDGE, END, 0, EH, "right", 1)],
                         materials, [tessera.PointLight((8, 4, 3), 20.0)], camera)


def shares(xs, edge):
    """The share of the pixel's sample columns ``xs`` (in the pixel) left of ``edge`` (in the pixel)."""
    return float(np.mean(np.asarray(xs) < edge))


@pytest.mark.parametrize("aa,samples,xs", [
    ("NONE", 1, [0.5]),
    ("MSAA", 8, list(sample_offsets(8)[:, 0] / SUBPIXEL_ONE)),
    ("SSAA", 16, [0.125, 0.375, 0.625, 0.875] * 4)])
def test_emission_and_diffuse_color_are_each_sample_s_material_term(aa, samples, xs):
    """Each sample counts its own material's emission, and its k_d (Principled: base colour x
    (1 - metallic), which is k_d), the background none: whole pixels show one material's, the
    edge columns the shares of their samples; lights, specular and ambient play no part."""
    left = tessera.Material("left", kd=(0.6, 0.3, 0.1), ks=(0.5, 0.5, 0.5), emission=(0.0, 2.0, 0.5))
    right = tessera.Material("right", kd=(0.05, 0.2, 0.9), emission=(4.0, 0.0, 0.0))
    scene = edge_scene([left, right])
    scene.ambient = np.array([0.3, 0.3, 0.3])
    frame = tessera.render(scene, tessera.RenderSettings(width=EW, height=EH, aa=aa, aa_samples=samples,
                                                         passes=("emission", "diffuse_color")))
    for values, attribute in ((("kd", "diffuse_color")), ("emission", "emission")):
        got = getattr(frame, attribute)
        assert got.shape == (EH, EW, 3) and got.dtype == np.float32
        a = left.kd_value if values == "kd" else left.emission
        b = right.kd_value if values == "kd" else right.emission
        np.testing.assert_allclose(got[:, :8], np.broadcast_to(a, (EH, 8, 3)), rtol=1e-6)
        np.testing.assert_allclose(got[:, 9:14], np.broadcast_to(b, (EH, 5, 3)), rtol=1e-6)
        share = shares(xs, 0.4)
        np.testing.assert_allclose(got[:, 8], np.broadcast_to(share * a + (1 - share) * b, (EH, 3)), rtol=1e-5)
        np.testing.assert_allclose(got[:, 14], np.broadcast_to(shares(xs, 0.5) * b, (EH, 3)), rtol=1e-5)
        assert (got[:, 15] == 0).all()
    assert frame.report.ran("emission pass") and frame.report.ran("diffuse_color pass")


def test_diffuse_color_carries_the_texture_and_costs_nothing_unless_asked():
    """A textured k_d: each pixel's texel (nearest, at the uv the pixel shows) times k_d."""
    rng = np.random.default_rng(3)
    texels = np.concatenate([rng.random((4, 4, 3)), np.ones((4, 4, 1))], axis=-1).astype(np.float32)
    textured = tessera.Material("textured", kd=tessera.Texture(texels), filter="NEAREST")
    mesh = quad_mesh(0, EW, 0, EH, "wall", 0)
    mesh.uvs = np.array([[(0, 0), (1, 0), (1, 1)], [(0, 0), (1, 1), (0, 1)]], np.float32)
    scene = edge_scene([textured, tessera.Material("unused")])
    scene.meshes = [mesh]
    frame = tessera.render(scene, tessera.RenderSettings(width=EW, height=EH, passes=("diffuse_color", "uv")))
    u = np.clip((frame.uv[..., 0] * 4).astype(int), 0, 3)
    v = np.clip((frame.uv[..., 1] * 4).astype(int), 0, 3)
    np.testing.assert_allclose(frame.diffuse_color, texels[v, u, :3], rtol=1e-6)
    plain = tessera.render(scene, tessera.RenderSettings(width=EW, height=EH, passes=("uv",)))
    assert plain.diffuse_color is None and plain.emission is None and plain.mist is None
    assert not plain.report.ran("diffuse_color pass") and plain.report.skipped("mist pass")
