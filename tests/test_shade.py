"""Shading against the notes' formulas, evaluated independently in float64.

    L = k_a I_a + sum_lights [ k_d (I/r^2) max(0, n.l) + k_s (I/r^2) max(0, n.h)^p ]

Every expected value here is computed in the test itself: the 3D point of a
pixel comes from intersecting the ray through the pixel centre with the
surface (unprojecting with the inverse of projection @ view), and the formula
is written out below (``blinn_phong``). Nothing is taken from tessera.reference
or tessera.shade.blinn_phong_terms.

Geometry that must be compared at 1e-5 is built so that every vertex projects
exactly onto the rasterizer's 1/256-pixel grid (vertices are unprojected from
chosen screen points, or use dyadic coordinates under a 90-degree camera), so
that vertex snapping does not blur the comparison.
"""
import math

import numpy as np
import pytest

import tessera
from tessera import (Camera, Material, Mesh, PointLight, RenderSettings, Scene, SpotLight,
                     SunLight, look_at, orthographic, perspective)
from tessera.limits import LIGHT_MIN_DISTANCE
from tessera.shade import face_normals, vertex_normals
from tessera.shapes import grid_plane, uv_sphere

from analytic import normalize, pixel_centres, ray_plane, rays

W = H = 64


# --- geometry helpers (float64) ----------------------------------------------

def project(camera, width, height, X):
    m = camera.projection @ camera.view
    clip = np.asarray(X, np.float64) @ m[:, :3].T + m[:, 3]
    ndc = clip[..., :2] / clip[..., 3:4]
    return (ndc[..., 0] + 1) * width / 2, (ndc[..., 1] + 1) * height / 2


def plane_quad_from_screen(camera, corners_screen, point=(0, 0, 0), normal=(0, 0, 1)):
    """A quad on a plane whose corners project exactly to the given screen points.

    Returns float32 positions (4, 3) and two triangles, wound so that the face
    normal is ``normal``."""
    s = np.asarray(corners_screen, np.float64)
    o, d = rays(camera, W, H, s[:, 0], s[:, 1])
    pos = ray_plane(o, d, point, normal).astype(np.float32)
    sx, sy = project(camera, W, H, pos)
    assert np.abs(sx - s[:, 0]).max() < 1e-3 and np.abs(sy - s[:, 1]).max() < 1e-3
    tris = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    fn = np.cross(pos[1] - pos[0], pos[2] - pos[0]).astype(np.float64)
    if fn @ np.asarray(normal, np.float64) < 0:
        tris = tris[:, ::-1].copy()
    return pos, tris


def const_normals(n_tri, n):
    return np.broadcast_to(np.asarray(n, np.float32), (n_tri, 3, 3)).copy()


def ray_triangles(origin, direction, tri_pos):
    """Nearest hit of each ray against triangles (T, 3, 3): index (-1 for none),
    3D barycentrics, the point, and the smallest barycentric (distance to an edge)."""
    tri_pos = np.asarray(tri_pos, np.float64)
    shape = origin.shape[:-1]
    best_t = np.full(shape, np.inf)
    index = np.full(shape, -1)
    bary = np.zeros(shape + (3,))
    margin = np.full(shape, -np.inf)
    for k, (a, b, c) in enumerate(tri_pos):
        n = np.cross(b - a, c - a)
        denom = direction @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((a - origin) @ n) / denom
        P = origin + t[..., None] * direction
        nn = n @ n
        la = (np.cross(b - P, c - P) @ n) / nn
        lb = (np.cross(c - P, a - P) @ n) / nn
        lc = 1 - la - lb
        lam = np.stack([la, lb, lc], axis=-1)
        hit = (lam.min(axis=-1) >= -1e-9) & (t > 0) & (t < best_t)
        best_t[hit], index[hit] = t[hit], k
        bary[hit], margin[hit] = lam[hit], lam[hit].min(axis=-1)
    point = origin + best_t[..., None] * direction
    return index, bary, point, margin


# --- the formula --------------------------------------------------------------

def smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


def blinn_phong(P, n, eye, lights, kd, ks, shininess, ambient, ka=None, emission=(0, 0, 0), view_dir=None):
    """L = ka Ia + emission + sum kd (I/r^2) max(0, n.l) + ks (I/r^2) max(0, n.h)^p, float64 (N, 3).

    v points from P to ``eye``, or is the constant ``view_dir`` (orthographic cameras)."""
    P = np.asarray(P, np.float64).reshape(-1, 3)
    n = normalize(np.broadcast_to(np.asarray(n, np.float64), P.shape))
    kd, ks = np.asarray(kd, np.float64), np.asarray(ks, np.float64)
    ka = kd if ka is None else np.asarray(ka, np.float64)
    if view_dir is None:
        v = normalize(np.asarray(eye, np.float64) - P)
    else:
        v = np.broadcast_to(normalize(view_dir), P.shape)
    out = np.zeros_like(P) + ka * np.asarray(ambient, np.float64) + np.asarray(emission, np.float64)
    for light in lights:
        if isinstance(light, SunLight):
            d = np.asarray(light.direction, np.float64)
            l = np.broadcast_to(-d / np.linalg.norm(d), P.shape)
            E = np.broadcast_to(light.irradiance * np.asarray(light.color, np.float64), P.shape)
        else:
            to_light = np.asarray(light.position, np.float64) - P
            r2 = (to_light ** 2).sum(axis=1)
            l = to_light / np.sqrt(r2)[:, None]
            scale = 1.0 / np.maximum(r2, LIGHT_MIN_DISTANCE ** 2)
            if isinstance(light, SpotLight):
                axis = normalize(light.direction)
                cos_outer = math.cos(light.cone_angle / 2)
                cos_inner = cos_outer + light.blend * (1 - cos_outer)
                cos_angle = -(l @ axis)
                scale = scale * smoothstep((cos_angle - cos_outer) / (cos_inner - cos_outer))
            E = light.intensity * np.asarray(light.color, np.float64) * scale[:, None]
        ndl = np.maximum((n * l).sum(axis=1), 0.0)
        h = normalize(l + v)
        ndh = np.maximum((n * h).sum(axis=1), 0.0)
        out += kd * E * ndl[:, None] + ks * E * (ndh ** shininess)[:, None]
    return out


# --- scenes -------------------------------------------------------------------

def angled_camera():
    eye = np.array([0.7, -5.0, 4.5])
    view = look_at(eye, (0.3, 0.8, 0.0), up=(0.0, 0.0, 1.0))
    return Camera(view, perspective(np.radians(55), W / H, 0.1, 100.0)), eye


SCREEN_CORNERS = [(-6, -6), (W + 6, -6), (W + 6, H + 6), (-6, H + 6)]


def plane_scene(lights, material, ambient=(0.05, 0.06, 0.07), camera=None, normal=(0, 0, 1)):
    if camera is None:
        camera, _ = angled_camera()
    pos, tris = plane_quad_from_screen(camera, SCREEN_CORNERS, normal=normal)
    mesh = Mesh(pos, tris, name="plane", normals=const_normals(len(tris), normal))
    return Scene([mesh], [material], lights, camera, ambient=ambient)


def plane_points(camera, normal=(0, 0, 1)):
    sx, sy = pixel_centres(W, H)
    o, d = rays(camera, W, H, sx, sy)
    return ray_plane(o, d, (0, 0, 0), normal)


PHONG_MATERIAL = dict(kd=(0.6, 0.5, 0.4), ks=(0.5, 0.45, 0.4), shininess=20.0)


# --- 1. Blinn-Phong per pixel --------------------------------------------------

LIGHT_SETS = {
    "one point": [PointLight((1.0, 1.0, 2.0), intensity=6.0, color=(1.0, 0.9, 0.8))],
    "two points, sun, spot": [
        PointLight((1.0, 1.0, 2.0), intensity=4.0, color=(1.0, 0.9, 0.8)),
        PointLight((-2.0, 3.0, 1.5), intensity=3.0, color=(0.5, 0.7, 1.0)),
        SunLight((0.3, 0.5, -1.0), irradiance=0.4, color=(1.0, 1.0, 0.9)),
        SpotLight((0.5, 0.0, 3.0), direction=(0.1, 0.3, -1.0), intensity=5.0,
                  cone_angle=np.radians(50), blend=0.6, color=(0.9, 1.0, 0.7)),
    ],
}


@pytest.mark.parametrize("lights", LIGHT_SETS.values(), ids=LIGHT_SETS.keys())
def test_phong_pixels_equal_blinn_phong_formula(lights):
    camera, eye = angled_camera()
    scene = plane_scene(lights, Material("m", **PHONG_MATERIAL))
    frame = tessera.render(scene, RenderSettings(W, H, shading="PHONG"))
    assert (frame.color[..., 3] == 1).all()           # the plane covers the frame
    P = plane_points(camera)
    expected = blinn_phong(P, (0, 0, 1), eye, lights, ambient=scene.ambient, **PHONG_MATERIAL)
    got = frame.color[..., :3].reshape(-1, 3)
    assert 0.02 < expected.min() and expected.max() < 3.0   # values of order 0.1 - 1
    err = np.abs(got - expected).max()
    assert err < 1e-5, f"max |rendered - formula| = {err}"
    # the image is not flat: the test would see a wrong distance or angle
    assert expected.max() - expected.min() > 0.3


def test_phong_shininess_zero_makes_specular_the_full_light():
    # max(0, n.h)^0 = 1 (pow(0, 0) = 1 included): specular is ks I / r^2 everywhere
    camera, eye = angled_camera()
    lights = LIGHT_SETS["one point"]
    material = dict(kd=(0.3, 0.2, 0.1), ks=(0.2, 0.3, 0.4), shininess=0.0)
    scene = plane_scene(lights, Material("m", **material))
    frame = tessera.render(scene, RenderSettings(W, H))
    P = plane_points(camera)
    expected = blinn_phong(P, (0, 0, 1), eye, lights, ambient=scene.ambient, **material)
    err = np.abs(frame.color[..., :3].reshape(-1, 3) - expected).max()
    assert err < 1e-5, err


def test_phong_orthographic_camera_views_along_its_axis():
    eye, target = np.array([0.5, -4.0, 4.0]), np.array([0.2, 0.3, 0.0])
    camera = Camera(look_at(eye, target, up=(0, 0, 1)), orthographic(2.0, 2.0, 0.1, 50.0))
    lights = [PointLight((0.3, 0.8, 1.2), intensity=2.0), SunLight((-0.3, 0.2, -1.0), irradiance=0.3)]
    material = dict(kd=(0.6, 0.5, 0.4), ks=(0.6, 0.6, 0.6), shininess=40.0)
    scene = plane_scene(lights, Material("m", **material), camera=camera)
    frame = tessera.render(scene, RenderSettings(W, H))
    assert (frame.color[..., 3] == 1).all()
    P = plane_points(camera)
    expected = blinn_phong(P, (0, 0, 1), eye, lights, ambient=scene.ambient, view_dir=eye - target, **material)
    err = np.abs(frame.color[..., :3].reshape(-1, 3) - expected).max()
    assert err < 1e-5, err
    # a perspective-style v (towards a point) would be visibly different here
    wrong = blinn_phong(P, (0, 0, 1), eye, lights, ambient=scene.ambient, **material)
    assert np.abs(wrong - expected).max() > 0.01


def test_unlit_equals_kd_plus_emission_exactly():
    """UNLIT: the surface's own colour, k_d + emission; lights, k_s and ambient play no part."""
    kd = (0.3, 0.55, 0.8)
    lights = LIGHT_SETS["two points, sun, spot"]
    scene = plane_scene(lights, Material("m", kd=kd, ks=(1, 1, 1), emission=(0.5, 0, 0)))
    frame = tessera.render(scene, RenderSettings(W, H, lighting="UNLIT"))
    expected = np.float32(kd) + np.float32((0.5, 0, 0))
    np.testing.assert_array_equal(frame.color[..., :3], np.broadcast_to(expected, (H, W, 3)))
    np.testing.assert_array_equal(frame.color[..., 3], 1.0)


@pytest.mark.parametrize("shading", ["FLAT", "GOURAUD", "PHONG"])
@pytest.mark.parametrize("ka", [None, (0.2, 0.1, 0.05)])
def test_ambient_only_equals_ka_ia_plus_emission(shading, ka):
    kd, ambient, emission = (0.6, 0.5, 0.4), (0.3, 0.4, 0.5), (0.02, 0.0, 0.1)
    scene = plane_scene([], Material("m", kd=kd, ks=(0.5, 0.5, 0.5), ka=ka, emission=emission),
                        ambient=ambient)
    frame = tessera.render(scene, RenderSettings(W, H, shading=shading))
    ka_ = np.asarray(kd if ka is None else ka)
    expected = ka_ * np.asarray(ambient) + np.asarray(emission)
    err = np.abs(frame.color[..., :3] - expected).max()
    assert err < 1e-6, err


# --- 2. shading frequencies ---------------------------------------------------

# A grid of vertices at pixel centres; camera-space depth is dyadic, so under a
# 90-degree camera every vertex projects exactly onto a pixel centre.
EYE = np.array([1.0, 2.0, 3.0])


def axis_camera(width=W, height=H):
    """Camera at EYE looking along -z (its view matrix is a pure translation), fov 90 degrees."""
    view = look_at(EYE, EYE - (0, 0, 1), up=(0, 1, 0))
    return Camera(view, perspective(np.pi / 2, width / height, 0.1, 100.0))


def vertex_at_pixel(sx, sy, depth, width=W, height=H):
    """World point at camera depth ``depth`` projecting to screen (sx, sy) under axis_camera."""
    x = (sx - width / 2) / (width / 2) * depth
    y = (sy - height / 2) / (height / 2) * depth
    return EYE + (x, y, -depth)


def bumpy_grid():
    """4x4 vertices at pixel centres, depths 2.5 .. 4.25 (dyadic), 18 triangles; the 4
    interior vertices are the ones every pixel around them sees."""
    cols = [4.5, 22.5, 40.5, 58.5]
    pos, at_pixel = [], []
    for j, sy in enumerate(cols):
        for i, sx in enumerate(cols):
            depth = 3.0 + 0.75 * ((i + j) % 2) - 0.25 * i + 0.5 * (j == 2)
            pos.append(vertex_at_pixel(sx, sy, depth))
            at_pixel.append((sx, sy))
    tris = []
    for j in range(3):
        for i in range(3):
            a, b, c, d = 4 * j + i, 4 * j + i + 1, 4 * (j + 1) + i + 1, 4 * (j + 1) + i
            tris += [(a, b, c), (a, c, d)] if (i + j) % 2 == 0 else [(a, b, d), (b, c, d)]
    pos = np.array(pos, np.float32)
    assert np.array_equal(pos.astype(np.float64), np.array(pos, np.float64))
    return pos, np.array(tris, np.int32), np.array(at_pixel)


def hand_vertex_normals(pos, tris):
    """N_v = sum_i N_i / |sum_i N_i| with unit face normals N_i (the notes)."""
    p = np.asarray(pos, np.float64)
    sums = np.zeros_like(p)
    for t in tris:
        n = np.cross(p[t[1]] - p[t[0]], p[t[2]] - p[t[0]])
        for k in t:
            sums[k] += n / np.linalg.norm(n)
    return normalize(sums)


def frame_index(sx, sy, height=H):
    """(row, column) of the pixel whose centre is (sx, sy)."""
    return int(height - 1 - math.floor(sy)), int(math.floor(sx))


GRID_LIGHTS = [PointLight(EYE + (0.8, 1.0, -1.0), intensity=2.0, color=(1.0, 0.9, 0.8)),
               PointLight(EYE + (-1.5, -0.5, -2.0), intensity=0.8, color=(0.6, 0.7, 1.0))]
GRID_MATERIAL = dict(kd=(0.7, 0.6, 0.5), ks=(0.4, 0.4, 0.4), shininess=12.0)
GRID_AMBIENT = (0.05, 0.05, 0.05)


def grid_render(shading, passes=()):
    pos, tris, at_pixel = bumpy_grid()
    camera = axis_camera()
    scene = Scene([Mesh(pos, tris, name="grid")], [Material("m", **GRID_MATERIAL)], GRID_LIGHTS,
                  camera, ambient=GRID_AMBIENT)
    frame = tessera.render(scene, RenderSettings(W, H, shading=shading, passes=passes))
    sx, sy = pixel_centres(W, H)
    o, d = rays(camera, W, H, sx, sy)
    index, bary, point, margin = ray_triangles(o, d, pos[tris])
    # The mesh's outline runs through pixel centres, which the top-left rule
    # gives to the mesh or not; every other pixel is covered iff its ray hits.
    covered = frame.color[..., 3] > 0
    assert (index[covered] >= 0).all() and covered[margin > 1e-9].all()
    index = np.where(covered, index, -1)
    return frame, pos, tris, at_pixel, index, bary, point, margin


def test_flat_one_colour_per_triangle_equal_to_formula_at_centroid():
    frame, pos, tris, _, index, _, _, margin = grid_render("FLAT")
    p = pos.astype(np.float64)
    centroids = p[tris].mean(axis=1)
    fn = normalize(np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]]))
    expected = np.concatenate([blinn_phong(centroids[k], fn[k], EYE, GRID_LIGHTS,
                                           ambient=GRID_AMBIENT, **GRID_MATERIAL)
                               for k in range(len(tris))])
    color = frame.color[..., :3]
    covered = index >= 0
    assert len(np.unique(expected.round(4), axis=0)) == len(tris)   # every face looks different
    worst = 0.0
    for k in range(len(tris)):
        inside = (index == k) & (margin > 1e-3)   # away from edges: no doubt which triangle
        assert inside.sum() > 10
        values = color[inside]
        assert (values == values[0]).all(), f"triangle {k} is not one colour"
        worst = max(worst, np.abs(values[0] - expected[k]).max())
    assert worst < 1e-5, worst
    # and every covered pixel (edges included) has one of the face colours
    d = np.abs(color[covered][:, None, :] - expected[None].astype(np.float32)).max(axis=2)
    assert d.min(axis=1).max() < 1e-5


def test_gouraud_vertex_colours_and_perspective_correct_interpolation():
    frame, pos, tris, at_pixel, index, bary, point, _ = grid_render("GOURAUD")
    vn = hand_vertex_normals(pos, tris)
    vertex_color = blinn_phong(pos, vn, EYE, GRID_LIGHTS, ambient=GRID_AMBIENT, **GRID_MATERIAL)
    color = frame.color[..., :3]
    # at the interior vertices, which sit exactly on pixel centres: the vertex's own colour
    for v in (5, 6, 9, 10):
        r, c = frame_index(*at_pixel[v])
        err = np.abs(color[r, c] - vertex_color[v]).max()
        assert err < 1e-5, (v, err)
    # inside: the 3D (perspective-correct) barycentric blend of the three vertex colours
    covered = index >= 0
    expected = np.einsum("...k,...kc->...c", bary[covered], vertex_color[tris[index[covered]]])
    err = np.abs(color[covered] - expected).max()
    assert err < 1e-5, err
    # Gouraud is not Phong here: per-pixel lighting at the same points differs visibly
    phong = blinn_phong(point[covered],
                        np.einsum("...k,...kc->...c", bary[covered], vn[tris[index[covered]]]),
                        EYE, GRID_LIGHTS, ambient=GRID_AMBIENT, **GRID_MATERIAL)
    assert np.abs(phong - expected).max() > 0.01


def test_gouraud_misses_the_highlight_inside_a_face_and_phong_catches_it():
    pos, tris, _ = uv_sphere(8, 4)
    p = pos.astype(np.float64)
    vn = hand_vertex_normals(pos, tris)
    # a triangle of the upper band; aim camera and light along its centre's interpolated normal
    k = next(i for i, t in enumerate(tris) if 0 not in t and p[t, 2].min() > -0.1)
    axis = normalize(vn[tris[k]].mean(axis=0))
    eye = 4.0 * axis
    camera = Camera(look_at(eye, (0, 0, 0), up=(0, 0, 1)), perspective(np.radians(35), 1.0, 0.1, 20))
    light = PointLight(eye, intensity=9.0)

    def render(shading, kd, ks):
        scene = Scene([Mesh(pos, tris, name="sphere")], [Material("m", kd=kd, ks=ks, shininess=50)],
                      [light], camera)
        return tessera.render(scene, RenderSettings(W, H, shading=shading)).color[..., :3]

    phong_spec, gouraud_spec = render("PHONG", 0, 1), render("GOURAUD", 0, 1)
    peak = 9.0 / (4.0 - 1.0) ** 2    # I / r^2 at the sphere point facing the light head-on
    assert phong_spec.max() > 0.8 * peak
    assert phong_spec.max() - gouraud_spec.max() > 0.2, (phong_spec.max(), gouraud_spec.max())
    # Gouraud's largest specular is at most what the vertices themselves see
    vertex_spec = blinn_phong(p, vn, eye, [light], kd=0, ks=1, shininess=50, ambient=0).max()
    assert gouraud_spec.max() <= vertex_spec + 1e-5
    # while diffuse-only images barely differ
    phong_diff, gouraud_diff = render("PHONG", 0.8, 0), render("GOURAUD", 0.8, 0)
    covered = phong_diff.max(axis=2) > 0
    mean_diff = np.abs(phong_diff - gouraud_diff)[covered].mean()
    assert mean_diff < 0.1 * (phong_spec.max() - gouraud_spec.max()), mean_diff


# --- 3. vertex normals --------------------------------------------------------

def test_vertex_normals_tetrahedron_are_normalized_sums_of_unit_face_normals():
    positions = np.array([[0, 0, 0], [3, 0, 0], [0, 1, 0], [0.2, 0.3, 2]], np.float64)
    triangles = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]], np.int32)
    fn = face_normals(positions[triangles])
    # face normals: unit (p1 - p0) x (p2 - p0)
    by_hand = [np.cross(positions[b] - positions[a], positions[c] - positions[a]) for a, b, c in triangles]
    np.testing.assert_allclose(fn, normalize(by_hand), atol=1e-12)
    got = vertex_normals(positions, triangles, fn)
    np.testing.assert_allclose(got, hand_vertex_normals(positions, triangles), atol=1e-12)


def test_vertex_normals_ignore_face_area_and_isolated_vertices_get_plus_z():
    positions = np.array([[0, 0, 0], [10, 0, 0], [0, 1, 0], [0, 0, 0.1], [5, 5, 5]], np.float64)
    triangles = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2]], np.int32)   # vertex 4 is unused
    got = vertex_normals(positions, triangles, face_normals(positions[triangles]))
    np.testing.assert_allclose(got[0], -np.ones(3) / np.sqrt(3), atol=1e-12)
    np.testing.assert_allclose(got[1], normalize([0, -1, -1]), atol=1e-12)
    np.testing.assert_allclose(got[4], [0, 0, 1], atol=0)


@pytest.mark.parametrize("shading", ["GOURAUD", "PHONG"])
def test_normal_pass_interpolates_averaged_vertex_normals(shading):
    frame, pos, tris, at_pixel, index, bary, _, _ = grid_render(shading, passes=("normal",))
    vn = hand_vertex_normals(pos, tris)
    covered = index >= 0
    expected = normalize(np.einsum("...k,...kc->...c", bary[covered], vn[tris[index[covered]]]))
    err = np.abs(frame.normal[covered] - expected).max()
    assert err < 1e-5, err
    for v in (5, 6, 9, 10):
        r, c = frame_index(*at_pixel[v])
        assert np.abs(frame.normal[r, c] - vn[v]).max() < 1e-6
    assert (frame.normal[~covered] == 0).all()


def test_flat_normal_pass_is_the_face_normal():
    frame, pos, tris, _, index, _, _, margin = grid_render("FLAT", passes=("normal",))
    p = pos.astype(np.float64)
    fn = normalize(np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]]))
    inside = (index >= 0) & (margin > 1e-3)
    err = np.abs(frame.normal[inside] - fn[index[inside]]).max()
    assert err < 1e-6, err


def test_given_normals_follow_the_inverse_transpose_of_the_mesh_matrix():
    pos, tris, _ = grid_plane(size=2.0, divisions=2)
    n_obj = normalize([1.0, 0.0, 1.0])
    matrix = np.diag([2.0, 0.5, 1.0, 1.0])
    matrix[:3, 3] = (0.2, -0.1, 0.0)
    camera = Camera(look_at((0, 0, 4), (0, 0, 0), up=(0, 1, 0)), perspective(np.radians(60), 1.0, 0.1, 50))
    mesh = Mesh(pos, tris, name="plane", normals=const_normals(len(tris), n_obj), matrix=matrix)
    frame = tessera.render(Scene([mesh], [Material("m")], [PointLight((0, 0, 2))], camera),
                           RenderSettings(W, H, passes=("normal",)))
    covered = frame.color[..., 3] > 0
    assert covered.sum() > 500
    expected = normalize(np.linalg.inv(matrix[:3, :3]).T @ n_obj)          # (0.5, 0, 1) / |.|
    np.testing.assert_allclose(expected, normalize([0.5, 0, 1]), atol=1e-12)
    assert np.abs(frame.normal[covered] - expected).max() < 1e-6


@pytest.mark.parametrize("two_sided", [False, True])
def test_flat_face_normal_of_a_mirrored_mesh_still_faces_out(two_sided):
    # a mirroring matrix turns the winding round; the face must still face +z
    pos, tris, _ = grid_plane(size=2.0, divisions=1)
    matrix = np.diag([-1.5, 1.0, 1.0, 1.0])
    eye = np.array([0.3, -2.0, 3.0])
    camera = Camera(look_at(eye, (0, 0, 0), up=(0, 0, 1)), perspective(np.radians(60), 1.0, 0.1, 50))
    lights = [PointLight((0.5, 0.5, 1.5), intensity=2.0)]
    material = dict(kd=(0.7, 0.6, 0.5), ks=(0.3, 0.3, 0.3), shininess=10.0)
    scene = Scene([Mesh(pos, tris, name="plane", matrix=matrix)], [Material("m", **material)], lights,
                  camera, ambient=(0.05, 0.05, 0.05))
    frame = tessera.render(scene, RenderSettings(W, H, shading="FLAT", two_sided=two_sided, passes=("normal",)))
    world = pos.astype(np.float64) @ matrix[:3, :3].T
    sx, sy = pixel_centres(W, H)
    index, _, _, margin = ray_triangles(*rays(camera, W, H, sx, sy), world[tris])
    inside = (index >= 0) & (margin > 1e-3)
    assert inside.sum() > 500
    face = blinn_phong(world[tris].mean(axis=1), (0, 0, 1), eye, lights, ambient=scene.ambient, **material)
    err = np.abs(frame.color[..., :3][inside] - face[index[inside]]).max()
    assert err < 1e-5, err
    assert np.abs(frame.normal[inside] - (0, 0, 1)).max() < 1e-6


# --- 4. two-sided lighting ----------------------------------------------------

def test_back_face_two_sided_lit_as_front_one_sided_ambient_only():
    eye = np.array([0.4, -4.0, -3.5])                 # below the plane, which faces +z
    camera = Camera(look_at(eye, (0.2, 0.5, 0.0), up=(0, 0, 1)), perspective(np.radians(55), 1.0, 0.1, 100))
    lights = [PointLight((0.8, -1.0, -2.0), intensity=5.0), SunLight((0.2, 0.1, 1.0), irradiance=0.3)]
    ambient = (0.05, 0.06, 0.07)
    scene = plane_scene(lights, Material("m", **PHONG_MATERIAL), ambient=ambient, camera=camera)
    P = plane_points(camera)
    two = tessera.render(scene, RenderSettings(W, H, two_sided=True, passes=("normal",)))
    assert (two.color[..., 3] == 1).all()
    expected = blinn_phong(P, (0, 0, -1), eye, lights, ambient=ambient, **PHONG_MATERIAL)
    assert expected.min() > 2 * np.max(ambient)       # really lit from this side
    err = np.abs(two.color[..., :3].reshape(-1, 3) - expected).max()
    assert err < 1e-5, err
    np.testing.assert_allclose(two.normal.reshape(-1, 3), np.broadcast_to([0, 0, -1], (H * W, 3)), atol=1e-7)

    one = tessera.render(scene, RenderSettings(W, H, two_sided=False, passes=("normal",)))
    ambient_only = np.asarray(PHONG_MATERIAL["kd"]) * np.asarray(ambient)
    err = np.abs(one.color[..., :3] - ambient_only).max()
    assert err < 1e-6, err
    np.testing.assert_allclose(one.normal.reshape(-1, 3), np.broadcast_to([0, 0, 1], (H * W, 3)), atol=1e-7)


@pytest.mark.parametrize("shading", ["FLAT", "GOURAUD"])
def test_back_face_two_sided_flat_and_gouraud(shading):
    eye = np.array([0.4, -4.0, -3.5])
    camera = Camera(look_at(eye, (0.2, 0.5, 0.0), up=(0, 0, 1)), perspective(np.radians(55), 1.0, 0.1, 100))
    # the sun lights the huge faces' far-away centroids too
    lights = [PointLight((0.8, -1.0, -2.0), intensity=5.0), SunLight((0.2, 0.1, 1.0), irradiance=0.3)]
    scene = plane_scene(lights, Material("m", **PHONG_MATERIAL), camera=camera)
    two = tessera.render(scene, RenderSettings(W, H, shading=shading, two_sided=True))
    one = tessera.render(scene, RenderSettings(W, H, shading=shading, two_sided=False))
    ambient_only = np.asarray(PHONG_MATERIAL["kd"]) * np.asarray(scene.ambient)
    assert np.abs(one.color[..., :3] - ambient_only).max() < 1e-6
    # two-sided: the formula with the flipped normal, at the face centroids (flat)
    # or at the vertices, blended with 3D barycentrics (Gouraud)
    pos, tris = scene.meshes[0].positions.astype(np.float64), scene.meshes[0].triangles
    sx, sy = pixel_centres(W, H)
    index, bary, _, margin = ray_triangles(*rays(camera, W, H, sx, sy), pos[tris])
    assert (index >= 0).all()
    down = (0, 0, -1)
    if shading == "FLAT":
        face = blinn_phong(pos[tris].mean(axis=1), down, eye, lights, ambient=scene.ambient, **PHONG_MATERIAL)
        expected = face[index]
    else:
        vertex = blinn_phong(pos, down, eye, lights, ambient=scene.ambient, **PHONG_MATERIAL)
        expected = np.einsum("...k,...kc->...c", bary, vertex[tris[index]])
    inside = margin > 1e-4
    err = np.abs(two.color[..., :3][inside] - expected[inside]).max()
    assert err < 1e-5, err
    assert (expected - ambient_only > 0.05).all()


# --- 5. spot light ------------------------------------------------------------

def test_spot_light_inner_cone_full_outer_zero_blend_smoothstep():
    eye = np.array([0.0, -0.5, 6.0])
    camera = Camera(look_at(eye, (0, 0, 0), up=(0, 1, 0)), perspective(np.radians(60), 1.0, 0.1, 100))
    spot = SpotLight((0.3, -0.2, 2.0), direction=(0.1, 0.2, -1.0), intensity=4.0,
                     cone_angle=np.radians(70), blend=0.5)
    kd = (0.8, 0.6, 0.4)
    scene = plane_scene([spot], Material("m", kd=kd), ambient=(0, 0, 0), camera=camera)
    frame = tessera.render(scene, RenderSettings(W, H))
    P = plane_points(camera).reshape(-1, 3)
    to_light = np.asarray(spot.position) - P
    r2 = (to_light ** 2).sum(axis=1)
    l = to_light / np.sqrt(r2)[:, None]
    full = np.asarray(kd) * (4.0 / r2 * l[:, 2])[:, None]          # n = +z, no cone
    cos_angle = -(l @ normalize(spot.direction))
    cos_outer = math.cos(np.radians(35))                             # cone_angle is the full angle
    cos_inner = cos_outer + 0.5 * (1 - cos_outer)
    got = frame.color[..., :3].reshape(-1, 3)
    inner, outer = cos_angle > cos_inner + 1e-4, cos_angle < cos_outer - 1e-4
    band = ~inner & ~outer
    assert inner.sum() > 100 and outer.sum() > 100 and band.sum() > 300
    assert np.abs(got[inner] - full[inner]).max() < 1e-5
    assert (got[outer] == 0).all()
    t = (cos_angle[band] - cos_outer) / (cos_inner - cos_outer)
    expected = full[band] * smoothstep(t)[:, None]
    err = np.abs(got[band] - expected).max()
    assert err < 1e-5, err
    # the band is really a smooth ramp, not a step at either cone
    frac = got[band][:, 0] / full[band][:, 0]
    assert frac.min() < 0.1 and frac.max() > 0.9 and ((frac > 0.3) & (frac < 0.7)).sum() > 20


def test_spot_light_without_blend_has_a_hard_edge():
    eye = np.array([0.0, -0.5, 6.0])
    camera = Camera(look_at(eye, (0, 0, 0), up=(0, 1, 0)), perspective(np.radians(60), 1.0, 0.1, 100))
    spot = SpotLight((0.3, -0.2, 2.0), direction=(0.1, 0.2, -1.0), intensity=4.0,
                     cone_angle=np.radians(60), blend=0.0)
    scene = plane_scene([spot], Material("m", kd=(1, 1, 1)), ambient=(0, 0, 0), camera=camera)
    frame = tessera.render(scene, RenderSettings(W, H))
    P = plane_points(camera).reshape(-1, 3)
    to_light = np.asarray(spot.position) - P
    r2 = (to_light ** 2).sum(axis=1)
    l = to_light / np.sqrt(r2)[:, None]
    full = 4.0 / r2 * l[:, 2]
    cos_angle = -(l @ normalize(spot.direction))
    cos_outer = math.cos(np.radians(30))
    got = frame.color[..., 0].reshape(-1)
    inside, outside = cos_angle > cos_outer + 1e-6, cos_angle < cos_outer - 1e-6
    assert inside.sum() > 300 and outside.sum() > 300
    assert np.abs(got[inside] - full[inside]).max() < 1e-5
    assert (got[outside] == 0).all()


# --- 6. a light on the surface -----------------------------------------------

@pytest.mark.parametrize("shading", ["PHONG", "GOURAUD"])
def test_point_light_on_the_surface_is_finite_and_the_brightest_pixel(shading):
    n = 63                                            # odd: the optical axis hits a pixel centre
    camera = Camera(look_at((0, 0, 5), (0, 0, 0), up=(0, 1, 0)), perspective(np.radians(40), 1.0, 0.1, 100))
    pos, tris, _ = grid_plane(size=4.0, divisions=2)  # has a vertex at the origin
    assert (np.abs(pos).sum(axis=1) == 0).any()
    kd, ks, ambient, intensity = 0.5, 0.3, 0.1, 1.0
    scene = Scene([Mesh(pos, tris, name="plane", normals=const_normals(len(tris), (0, 0, 1)))],
                  [Material("m", kd=(kd,) * 3, ks=(ks,) * 3, shininess=30)],
                  [PointLight((0, 0, 0), intensity=intensity)], camera, ambient=(ambient,) * 3)
    color = tessera.render(scene, RenderSettings(n, n, shading=shading)).color[..., :3]
    assert np.isfinite(color).all() and (color >= 0).all()
    r, c = np.unravel_index(np.argmax(color[..., 0]), color.shape[:2])
    assert (r, c) == (n // 2, n // 2)
    # l falls back to n (head on), v = n, so h = n: I / r_min^2 in both terms
    expected = kd * ambient + (kd + ks) * intensity / np.float64(np.float32(LIGHT_MIN_DISTANCE)) ** 2
    np.testing.assert_allclose(color[r, c], expected, rtol=1e-5)


def test_c_corner_assembly_equals_the_numpy_formulas():
    from tessera import _kernels
    rng = np.random.default_rng(5)
    world = rng.normal(size=(300, 3))
    tris = rng.integers(0, 300, (900, 3)).astype(np.int32)
    tris[:5, 2] = tris[:5, 1]                       # some degenerate faces: zero normal, no vote
    corner_pos = np.empty((900, 3, 3), np.float32)
    face_n = np.empty((900, 3), np.float32)
    corner_n = np.empty((900, 3, 3), np.float32)
    facing = np.empty(900, np.float32)
    eye = (0.3, -4.0, 0.5)
    none = np.zeros(1, np.float32)
    _kernels.assemble_mesh(world, tris, corner_pos, face_n, corner_n, True, none, (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), (0, 1, 2), facing, eye,
                           (0.0, 1.0, 0.0), False, 2)
    assert np.array_equal(corner_pos, world[tris].astype(np.float32))
    expected_face = face_normals(world[tris])
    assert np.allclose(face_n, expected_face, atol=1e-6) and (face_n[:5] == 0).all()
    expected_vertex = vertex_normals(world, tris, expected_face)[tris]
    assert np.allclose(corner_n, expected_vertex, atol=1e-6)
    towards = np.asarray(eye) - world[tris].mean(axis=1)
    expected_facing = np.where((expected_face * towards).sum(axis=1) >= 0, 1, -1)
    assert np.array_equal(facing, expected_facing)
    _kernels.assemble_mesh(world, tris, corner_pos, face_n, corner_n, True, none, (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0), (0, 1, 2), facing, eye,
                           (0.0, 1.0, 0.0), True, 1)
    assert np.array_equal(facing, np.where(expected_face @ [0.0, -1.0, 0.0] >= 0, 1, -1))
    # given normals: through the inverse transpose (row vectors, n M^-1), unit,
    # corners permuted for a mirrored mesh, zero ones replaced by the face normal
    given = rng.normal(size=(900, 3, 3)).astype(np.float32)
    given[7, 1] = 0
    inverse = rng.normal(size=(3, 3))
    for threads in (1, 2):
        repaired = _kernels.assemble_mesh(world, tris, corner_pos, face_n, corner_n, False, given,
                                          tuple(inverse.ravel()), (0, 2, 1), facing, eye, (0.0, 1.0, 0.0),
                                          False, threads)
        expected = given[:, [0, 2, 1]].astype(np.float64) @ inverse
        with np.errstate(invalid="ignore"):       # the zero normal: replaced below
            expected /= np.linalg.norm(expected, axis=-1, keepdims=True)
        expected[7, 2] = face_n[7]
        assert repaired == 1
        assert np.allclose(corner_n, expected, atol=1e-6)


def test_simd_and_baseline_lighting_agree(tmp_path):
    """The batched Blinn-Phong has an AVX2 + FMA build and a baseline one; both
    must give the formula's image (run in child processes: the choice is made once)."""
    import subprocess
    import sys
    script = (
        "import numpy as np, tessera\n"
        "from tessera.demo import demo_scene\n"
        "s = demo_scene(96, 64)\n"
        "f = tessera.render(s, tessera.RenderSettings(96, 64, aa='MSAA', aa_samples=4))\n"
        "np.save(__import__('sys').argv[1], f.color)\n")
    images = {}
    for simd in ("0", "1"):
        out = tmp_path / f"simd{simd}.npy"
        env = dict(__import__("os").environ, TESSERA_SIMD=simd)
        subprocess.run([sys.executable, "-c", script, str(out)], check=True, env=env)
        images[simd] = np.load(out)
    assert np.isfinite(images["0"]).all() and images["0"].max() > 0.1
    np.testing.assert_allclose(images["1"], images["0"], rtol=1e-6, atol=1e-7)
