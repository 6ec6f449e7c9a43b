"""Interpolation and texture sampling in real renders, against analytic values.

The expected uv, depth and mip level of a pixel come from intersecting the
ray through its centre with the surface (unprojecting with the inverse of
projection @ view) and evaluating the surface's own affine uv map there: the
notes' point that attributes must be interpolated in 3D, not in the projected
triangle. Quads are chosen so their corners land exactly on the rasterizer's
1/256-pixel grid, so vertex snapping does not blur the comparison.
"""
import math

import numpy as np
import pytest

import tessera
from tessera import (Camera, Material, Mesh, RenderSettings, Scene, Texture, look_at,
                     orthographic, perspective)

import analytic
from analytic import normalize, ray_plane

W = H = 64


# --- geometry helpers (float64) ----------------------------------------------

def pixel_centres(width=W, height=H):
    return analytic.pixel_centres(width, height)


def rays(camera, sx, sy, width=W, height=H):
    return analytic.rays(camera, width, height, sx, sy)


def project(camera, X, width=W, height=H):
    m = camera.projection @ camera.view
    clip = np.asarray(X, np.float64) @ m[:, :3].T + m[:, 3]
    ndc = clip[..., :2] / clip[..., 3:4]
    return np.stack([(ndc[..., 0] + 1) * width / 2, (ndc[..., 1] + 1) * height / 2], axis=-1)


class Parallelogram:
    """Corners c0, c0+eu, c0+eu+ev, c0+ev with uvs (0,0), (R,0), (R,R), (0,R): uv is
    affine in the 3D point, u = R (P - c0).eu / |eu|^2 (eu and ev orthogonal, or not:
    the map is solved exactly)."""

    def __init__(self, c0, eu, ev, repeat=1.0):
        self.c0, self.eu, self.ev = (np.asarray(a, np.float64) for a in (c0, eu, ev))
        self.repeat = repeat
        self.normal = normalize(np.cross(self.eu, self.ev))
        self.positions = np.array([self.c0, self.c0 + self.eu, self.c0 + self.eu + self.ev,
                                   self.c0 + self.ev], np.float32)
        assert np.array_equal(self.positions.astype(np.float64),
                              [self.c0, self.c0 + self.eu, self.c0 + self.eu + self.ev, self.c0 + self.ev])
        self.triangles = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
        corner_uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32) * np.float32(repeat)
        self.uvs = corner_uv[self.triangles]

    def mesh(self, **kw):
        return Mesh(self.positions, self.triangles, name="quad", uvs=self.uvs, **kw)

    def uv_at(self, P):
        """Analytic uv of 3D points P on the plane (least squares on the two edge vectors)."""
        basis = np.stack([self.eu, self.ev], axis=1)                 # (3, 2)
        coeff = (P - self.c0) @ np.linalg.pinv(basis).T              # (.., 2)
        return coeff * self.repeat

    def hit(self, camera, sx, sy, width=W, height=H):
        o, d = rays(camera, sx, sy, width, height)
        return ray_plane(o, d, self.c0, self.normal)


def render_quad(quad, camera, material, width=W, height=H, **settings):
    scene = Scene([quad.mesh()], [material], [], camera)
    settings.setdefault("lighting", "UNLIT")
    return tessera.render(scene, RenderSettings(width, height, **settings))


def axis_view(eye):
    """A camera at ``eye`` looking along -z: the view matrix is a pure translation."""
    eye = np.asarray(eye, np.float64)
    return look_at(eye, eye - (0, 0, 1), up=(0, 1, 0))


# A rectangle running from camera depth 2 to depth 8 under a 90-degree camera:
# corners at screen (16, 16), (48, 16), (36, 44), (28, 44) exactly.
TILT_EYE = np.array([0.0, 0.0, 5.0])
TILTED = Parallelogram(TILT_EYE + (-1, -1, -2), (2, 0, 0), (0, 4, -6))


def tilted_camera():
    return Camera(axis_view(TILT_EYE), perspective(np.pi / 2, 1.0, 0.1, 100.0))


# A screen-aligned square under an orthographic camera, 48 x 48 pixels.
def ortho_camera():
    return Camera(axis_view((0, 0, 5)), orthographic(1.0, 1.0, 0.1, 20.0))


FLAT = Parallelogram((-0.75, -0.75, 0), (1.5, 0, 0), (0, 1.5, 0))


# --- 1. perspective-correct, not affine ---------------------------------------

def test_tilted_quad_uv_is_perspective_correct_and_not_screen_affine():
    camera = tilted_camera()
    np.testing.assert_allclose(project(camera, TILTED.positions),
                               [[16, 16], [48, 16], [36, 44], [28, 44]], atol=1e-9)
    frame = render_quad(TILTED, camera, Material("m"), passes=("uv",))
    sx, sy = pixel_centres()
    analytic = TILTED.uv_at(TILTED.hit(camera, sx, sy))
    covered = frame.color[..., 3] > 0
    inside = (analytic > 1e-3).all(axis=-1) & (analytic < 1 - 1e-3).all(axis=-1)
    outside = (analytic < -1e-3).any(axis=-1) | (analytic > 1 + 1e-3).any(axis=-1)
    assert covered[inside].all() and not covered[outside].any()
    assert covered.sum() > 400
    err = np.abs(frame.uv[covered] - analytic[covered]).max()
    assert err < 1e-4, err

    # what interpolating with 2D (screen) barycentrics would give instead
    screen = project(camera, TILTED.positions)
    affine = np.full(sx.shape + (2,), np.nan)
    corner_uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float64)
    for tri in TILTED.triangles:
        a, b, c = screen[tri]
        area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        la = ((b[0] - sx) * (c[1] - sy) - (b[1] - sy) * (c[0] - sx)) / area
        lb = ((c[0] - sx) * (a[1] - sy) - (c[1] - sy) * (a[0] - sx)) / area
        lc = 1 - la - lb
        at = (la >= 0) & (lb >= 0) & (lc >= 0)
        uv = la[..., None] * corner_uv[tri[0]] + lb[..., None] * corner_uv[tri[1]] + lc[..., None] * corner_uv[tri[2]]
        affine[at] = uv[at]
    both = covered & np.isfinite(affine).all(axis=-1)
    gap = np.abs(affine[both] - frame.uv[both]).max()
    assert gap > 0.1, gap      # an affine interpolator would fail the check above


def test_tilted_quad_perspective_correct_with_a_rotated_camera():
    # the same check without the exact grid: an arbitrary view, vertices snapped
    eye = np.array([0.4, -3.0, 2.5])
    camera = Camera(look_at(eye, (0.1, 0.8, 0.0), up=(0, 0, 1)), perspective(np.radians(50), 1.0, 0.1, 50))
    quad = Parallelogram((-1, -1, 0), (2, 0, 0), (0, 4, 0))
    frame = render_quad(quad, camera, Material("m"), passes=("uv",))
    sx, sy = pixel_centres()
    analytic = quad.uv_at(quad.hit(camera, sx, sy))
    covered = frame.color[..., 3] > 0
    assert covered.sum() > 1000
    err = np.abs(frame.uv[covered] - analytic[covered]).max()
    assert err < 1e-4, err


def test_clipped_ground_plane_interpolates_like_the_unclipped_surface():
    # a 200 x 200 floor running behind the camera: its triangles cross the near
    # plane, and the near-plane cuts land far outside the guard band
    eye = np.array([0.3, -2.0, 1.0])
    camera = Camera(look_at(eye, (0.0, 3.0, 0.2), up=(0, 0, 1)), perspective(np.radians(50), 1.0, 0.1, 500))
    floor = Parallelogram((-100, -100, 0), (200, 0, 0), (0, 200, 0), repeat=200.0)
    frame = render_quad(floor, camera, Material("m"), passes=("uv", "depth"))
    depth_of_corners = -(floor.positions @ camera.view[2, :3] + camera.view[2, 3])
    assert (depth_of_corners < 0).any()                            # some corner is behind the eye
    # more crossings than triangles: after the near plane the guard band cut the pieces again
    assert frame.report.plan.facts("clip")["cuts"] > len(floor.triangles), frame.report.plan.facts("clip")
    sx, sy = pixel_centres()
    P = floor.hit(camera, sx, sy)
    analytic = floor.uv_at(P)
    axial = -(P @ camera.view[2, :3] + camera.view[2, 3])
    covered = frame.color[..., 3] > 0
    on_floor = (axial > 0) & (analytic > 1e-3).all(axis=-1) & (analytic < 200 - 1e-3).all(axis=-1)
    off_floor = (axial < 0) | (analytic < -1e-3).any(axis=-1) | (analytic > 200 + 1e-3).any(axis=-1)
    assert covered[on_floor].all() and not covered[off_floor].any() and covered.sum() > 1500
    err = np.abs(frame.uv[covered] - analytic[covered]).max()
    assert err < 1e-4, err
    assert (np.abs(frame.depth[covered] - axial[covered]) / axial[covered]).max() < 1e-4


def test_vertex_colours_are_interpolated_perspective_correctly():
    # corner colours affine in uv, hence affine in 3D: the rendered colour is that map
    camera = tilted_camera()
    corner_uv = TILTED.uvs.astype(np.float64)
    colour_of = lambda uv: np.stack([0.2 + 0.6 * uv[..., 0], 0.3 + 0.5 * uv[..., 1],  # noqa: E731
                                     0.9 - 0.4 * uv[..., 0] + 0.1 * uv[..., 1]], axis=-1)
    kd = np.array([0.5, 1.0, 0.8])
    mesh = Mesh(TILTED.positions, TILTED.triangles, name="quad", uvs=TILTED.uvs, colors=colour_of(corner_uv))
    frame = tessera.render(Scene([mesh], [Material("m", kd=kd)], [], camera),
                           RenderSettings(W, H, lighting="UNLIT"))
    sx, sy = pixel_centres()
    expected = kd * colour_of(TILTED.uv_at(TILTED.hit(camera, sx, sy)))
    covered = frame.color[..., 3] > 0
    err = np.abs(frame.color[..., :3][covered] - expected[covered]).max()
    assert err < 1e-5, err


# --- 2. bilinear is exact on a linear ramp ------------------------------------

RAMP_A = np.array([0.5, -0.3, 0.2])
RAMP_B = np.array([0.2, 0.6, -0.4])
RAMP_C = np.array([0.1, 0.4, 0.5])


def ramp_texture(n=8):
    centre = (np.arange(n) + 0.5) / n
    v, u = np.meshgrid(centre, centre, indexing="ij")      # row j is v (origin='bottom')
    texels = u[..., None] * RAMP_A + v[..., None] * RAMP_B + RAMP_C
    assert texels.min() >= 0
    return Texture.from_array(texels.astype(np.float32), colorspace="linear", origin="bottom")


CAMERAS = {"orthographic": (ortho_camera, FLAT), "perspective tilted": (tilted_camera, TILTED)}


@pytest.mark.parametrize("make_camera, quad", CAMERAS.values(), ids=CAMERAS.keys())
def test_bilinear_reproduces_a_linear_ramp(make_camera, quad):
    n = 8
    material = Material("ramp", kd=ramp_texture(n), wrap="EXTEND")
    frame = render_quad(quad, make_camera(), material, texture_filter="BILINEAR", passes=("uv",))
    covered = frame.color[..., 3] > 0
    uv = frame.uv[covered].astype(np.float64)
    got = frame.color[..., :3][covered]
    lo, hi = 0.5 / n, 1 - 0.5 / n
    interior = ((uv >= lo) & (uv <= hi)).all(axis=1)
    assert interior.sum() > 300
    expected = uv[:, :1] * RAMP_A + uv[:, 1:] * RAMP_B + RAMP_C
    err = np.abs(got[interior] - expected[interior]).max()
    assert err < 1e-5, err
    # EXTEND: past the outer texel centres the ramp stops at its edge value
    clamped = np.clip(uv, lo, hi)
    expected = clamped[:, :1] * RAMP_A + clamped[:, 1:] * RAMP_B + RAMP_C
    assert (~interior).sum() > 50
    assert np.abs(got - expected).max() < 1e-5


def test_ortho_magnified_quad_uv_pass_matches_geometry():
    frame = render_quad(FLAT, ortho_camera(), Material("m"), passes=("uv",))
    covered = frame.color[..., 3] > 0
    assert covered.sum() == 48 * 48 and covered[8:56, 8:56].all()
    sx, sy = pixel_centres()
    analytic = np.stack([(sx - 8) / 48, (sy - 8) / 48], axis=-1)
    assert np.abs(frame.uv[covered] - analytic[covered]).max() < 1e-6


# --- 3. nearest returns texels ------------------------------------------------

@pytest.mark.parametrize("make_camera, quad", CAMERAS.values(), ids=CAMERAS.keys())
def test_nearest_returns_the_texel_under_the_uv(make_camera, quad):
    n = 8
    rng = np.random.default_rng(7)
    level0 = rng.random((n, n, 3)).astype(np.float32)       # row j is v (origin='bottom')
    tex = Texture.from_array(level0, colorspace="linear", origin="bottom")
    frame = render_quad(quad, make_camera(), Material("m", kd=tex, wrap="EXTEND"),
                        texture_filter="NEAREST", passes=("uv",))
    covered = frame.color[..., 3] > 0
    got = frame.color[..., :3][covered]
    # every colour is one of the texels, bit for bit
    texels = level0.reshape(-1, 3)
    match = (got[:, None, :] == texels[None]).all(axis=2)
    assert match.any(axis=1).all()
    # and it is the texel containing the pixel's uv
    scaled = frame.uv[covered].astype(np.float64) * n
    clear = (np.abs(scaled - np.round(scaled)) > 1e-3).all(axis=1)
    assert clear.sum() > 300
    i = np.clip(np.floor(scaled[:, 0]), 0, n - 1).astype(int)
    j = np.clip(np.floor(scaled[:, 1]), 0, n - 1).astype(int)
    np.testing.assert_array_equal(got[clear], level0[j[clear], i[clear]])
    assert len(np.unique(got, axis=0)) > 0.5 * n * n    # many different texels are seen


# --- 4. mip level D = log2 L --------------------------------------------------

def level_texture(width=256, height=None):
    height = width if height is None else height
    tex = Texture.from_array(np.zeros((height, width, 3), np.float32), colorspace="linear")
    tex.levels = [np.full_like(level, float(i)) for i, level in enumerate(tex.levels)]
    assert tex.level_count == int(math.log2(max(width, height))) + 1
    return tex


FOV = np.radians(60)


@pytest.mark.parametrize("distance, repeat", [(0.3, 1), (1.0, 1), (2.0, 1), (5.0, 1), (3.0, 4), (8.0, 16)])
def test_mip_level_of_a_facing_plane_at_known_distance(distance, repeat):
    n, size = 256, 2.0
    tex = level_texture(n)
    camera = Camera(look_at((0, 0, distance), (0, 0, 0), up=(0, 1, 0)), perspective(FOV, 1.0, 0.05, 100))
    quad = Parallelogram((-size / 2, -size / 2, 0), (size, 0, 0), (0, size, 0), repeat=repeat)
    frame = render_quad(quad, camera, Material("m", kd=tex), texture_filter="TRILINEAR")
    # one pixel covers 2 d tan(fov/2) / H world units, i.e. n * repeat / size texels per world unit
    footprint = n * repeat * (2 * distance * math.tan(FOV / 2) / H) / size
    expected = min(max(math.log2(footprint), 0.0), tex.level_count - 1)
    got = frame.color[H // 2, W // 2, 0]
    assert frame.color[H // 2, W // 2, 3] == 1
    assert abs(got - expected) < 0.02, (got, expected, math.log2(footprint))
    # a facing plane has the same footprint everywhere
    covered = frame.color[..., 3] > 0
    assert np.abs(frame.color[..., 0][covered] - expected).max() < 0.02


@pytest.mark.parametrize("tw, th", [(256, 256), (256, 32), (32, 256)])
def test_mip_level_of_a_tilted_plane_matches_analytic_derivatives(tw, th):
    repeat = 2.0
    tex = level_texture(tw, th)
    n = np.array([tw, th], np.float64)        # du in texels of the width, dv of the height
    eye = np.array([0.3, -3.0, 1.6])
    camera = Camera(look_at(eye, (0.0, 1.0, 0.0), up=(0, 0, 1)), perspective(FOV, 1.0, 0.05, 100))
    quad = Parallelogram((-2, -2, 0), (4, 0, 0), (0, 8, 0), repeat=repeat)
    frame = render_quad(quad, camera, Material("m", kd=tex), texture_filter="TRILINEAR", passes=("uv",))
    sx, sy = pixel_centres()
    h = 1e-3
    uv = lambda dx, dy: quad.uv_at(quad.hit(camera, sx + dx, sy + dy)) * n   # noqa: E731 (texels)
    ddx = (uv(h, 0) - uv(-h, 0)) / (2 * h)
    ddy = (uv(0, h) - uv(0, -h)) / (2 * h)
    footprint = np.maximum(np.linalg.norm(ddx, axis=-1), np.linalg.norm(ddy, axis=-1))
    D = np.clip(np.log2(footprint), 0, tex.level_count - 1)
    covered = frame.color[..., 3] > 0
    assert covered.sum() > 1500
    err = np.abs(frame.color[..., 0][covered] - D[covered])
    assert err.max() < 0.02, err.max()
    # the plane spans several levels, so a constant or a wrong axis would show
    assert np.ptp(D[covered]) > 1.5
    # the anisotropy is real: the footprints along x and y differ by > 2x somewhere
    ratio = np.linalg.norm(ddy / n, axis=-1) / np.linalg.norm(ddx / n, axis=-1)   # in uv units
    assert ratio[covered].max() > 2.0


# --- 5. depth pass ------------------------------------------------------------

def test_depth_pass_is_axial_camera_depth_and_background_is_inf():
    eye = np.array([0.4, -3.0, 2.5])
    camera = Camera(look_at(eye, (0.1, 0.8, 0.0), up=(0, 0, 1)), perspective(np.radians(50), 1.0, 0.1, 50))
    quad = Parallelogram((-1, -1, 0), (2, 0, 0), (0, 4, 0))
    frame = render_quad(quad, camera, Material("m"), passes=("depth",))
    sx, sy = pixel_centres()
    P = quad.hit(camera, sx, sy)
    axial = -(P @ camera.view[2, :3] + camera.view[2, 3])
    covered = frame.color[..., 3] > 0
    assert 500 < covered.sum() < W * H - 500
    rel = np.abs(frame.depth[covered] - axial[covered]) / axial[covered]
    assert rel.max() < 1e-4, rel.max()
    # axial, not Euclidean distance: off-axis pixels would differ by > 1 %
    euclid = np.linalg.norm(P - eye, axis=-1)
    assert (np.abs(euclid - axial)[covered] / axial[covered]).max() > 0.01
    assert np.isposinf(frame.depth[~covered]).all()
    assert np.ptp(axial[covered]) > 1.0


# --- 6. orthographic: affine in screen space -----------------------------------

# A parallelogram tilted in depth with dyadic x, y: under ortho(1, 1) on 64 px every
# corner lands on the 1/256-pixel grid.
ORTHO_TILTED = Parallelogram((-0.75, -0.625, -1.0), (1.25, 0.25, 1.5), (-0.25, 1.25, 0.75))


def test_orthographic_uv_and_depth_are_affine_in_screen_space():
    camera = ortho_camera()
    frame = render_quad(ORTHO_TILTED, camera, Material("m"), passes=("uv", "depth"))
    sx, sy = pixel_centres()
    P = ORTHO_TILTED.hit(camera, sx, sy)
    analytic = ORTHO_TILTED.uv_at(P)
    covered = frame.color[..., 3] > 0
    assert covered.sum() > 800
    err = np.abs(frame.uv[covered] - analytic[covered]).max()
    assert err < 1e-5, err
    # uv affine in (sx, sy): fit a plane to the rendered uv, residual ~ float32 rounding
    A = np.stack([sx[covered], sy[covered], np.ones(covered.sum())], axis=1)
    for k in range(2):
        coef, *_ = np.linalg.lstsq(A, frame.uv[covered][:, k].astype(np.float64), rcond=None)
        assert np.abs(A @ coef - frame.uv[covered][:, k]).max() < 1e-5
    # depth is affine too (no perspective): camera at z = 5 looking down -z
    axial = 5.0 - P[..., 2]
    rel = np.abs(frame.depth[covered] - axial[covered]) / axial[covered]
    assert rel.max() < 1e-5, rel.max()
