"""Property-based fuzzing of random scenes with hypothesis.

Three properties, each over random scenes:

* a random closed convex mesh (the convex hull of random points, or a
  uv_sphere) under a random rotation, anisotropic scale and translation, seen
  from outside by a random perspective or orthographic camera, with random
  lights, materials, textures, shading and anti-aliasing: no crash, no NaN in
  any pass, colour finite and >= 0, depth inside [near, far]; every sample is
  covered an even number of times (0 or 2: front and back), 2 or more wherever
  the sample's rays surely pass through the solid, 0 wherever they surely miss
  it; the depth pass is the ray's entry point (within the 1/256 px snap);
* the same meshes seen from inside: every sample covered exactly once;
* random triangle soups (vertices behind the camera, on the near plane, far
  outside the guard band, degenerate, tiny) with random shading: no crash,
  no NaN, depth inside [near, far] (up to the float32 barycentrics of a
  clipped triangle: 2^-24 of its corners' distance from the camera).

The only counts besides 0/2 (outside) and 1 (inside) the renderer may give are
at a fold: where snapping to 1/256 px turned a sub-pixel triangle over (see
stability_tools.inverted_footprint), a closed mesh covers a few samples twice
more. Every such sample must lie in the footprint of a turned-over triangle.

Hypothesis is derandomized (seeded from each test's source) and its database
is off, so a given command runs the same examples every time, in CI too. (It
also mixes literals of the loaded non-test modules, tessera's, into its draws:
``pytest tests/test_fuzz.py`` and the whole suite, which imports more of
tessera first, each draw their own reproducible set.) Each test prints how
many examples it ran and asserts that it ran them all (-s shows the counts;
docs/stability.md quotes them).
"""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tessera
from tessera import (Camera, Material, Mesh, PointLight, RenderSettings, Scene, SpotLight, SunLight,
                     Texture, look_at, orthographic, perspective)
from tessera.limits import SUBPIXEL_ONE
from tessera.shapes import uv_sphere

from analytic import rays
from stability_tools import (check_passes, classify_samples, convex_hull, hull_planes, inverted_footprint,
                             ray_convex, rotation, sample_screen_points, unit)

pytestmark = pytest.mark.stability

EXAMPLES = {"outside": 400, "inside": 400, "soup": 600}
ALL_PASSES = ("depth", "normal", "uv", "coverage")


def fuzz_settings(name):
    return settings(max_examples=EXAMPLES[name], derandomize=True, database=None, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
                    print_blob=True)


def run_counted(name, property_test):
    """Run a @given test and check it ran exactly EXAMPLES[name] examples to the end
    (draws that overrun hypothesis's buffer are not examples and do not count)."""
    calls = []
    property_test(calls)
    print(f"\nfuzz {name}: {len(calls)} examples")
    assert len(calls) == EXAMPLES[name]


# --- random scene parts --------------------------------------------------------

@st.composite
def convex_meshes(draw):
    """(float32 positions, triangles, 4x4 matrix): a closed convex mesh and its transform."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    if draw(st.booleans()):
        n = draw(st.integers(4, 40))
        points = unit(rng.normal(size=(n, 3))) * rng.uniform(0.5, 1.0, (n, 1))
        points = points.astype(np.float32)
        # the hull of the float32 points themselves, so the stored mesh is exactly convex
        tris = convex_hull(points.astype(np.float64))
    else:
        points, tris, _ = uv_sphere(draw(st.integers(3, 24)), draw(st.integers(2, 12)))
    # anisotropy up to 100:1 per axis, overall scale 1e-3 .. 1e3, anywhere within 1e6 of the origin
    scale = 10.0 ** draw(st.floats(-3, 3)) * 10.0 ** rng.uniform(-1, 1, 3)
    if draw(st.booleans()):
        scale[0] = -scale[0]           # a mirroring matrix: the renderer keeps front faces front
    offset = rng.normal(size=3) * 10.0 ** draw(st.floats(-3, 6))
    m = np.eye(4)
    m[:3, :3] = rotation(rng) @ np.diag(scale)
    m[:3, 3] = offset
    return points, tris, m


def outward(tris, m):
    """The triangles wound counter-clockwise from outside after the matrix."""
    return tris[:, ::-1] if np.linalg.det(m[:3, :3]) < 0 else tris


def random_materials(draw, rng):
    """One or two materials: colours, specular, shininess 0 .. 1e6, maybe a texture with its own filter and wrap."""
    mats = []
    for i in range(draw(st.integers(1, 2))):
        kd = rng.uniform(0, 1, 3)
        if draw(st.booleans()):
            h, w = draw(st.integers(1, 17)), draw(st.integers(1, 17))
            kd = Texture.from_array(rng.uniform(0, 1, (h, w, 3)).astype(np.float32), colorspace="linear")
        mats.append(Material(f"m{i}", kd=kd, ks=rng.uniform(0, 1, 3) * draw(st.sampled_from([0.0, 1.0])),
                             shininess=draw(st.sampled_from([0.0, 1.0, 30.0, 1e6])),
                             wrap=draw(st.sampled_from(["REPEAT", "EXTEND", "CLIP", "MIRROR"])),
                             filter=draw(st.sampled_from([None, "NEAREST", "BILINEAR", "TRILINEAR", "ANISOTROPIC"])),
                             emission=rng.uniform(0, 0.1, 3)))
    return mats


def random_lights(draw, rng, centre, size, vertices):
    """0 to 3 lights: inside the mesh, on a vertex, nearby or far; intensities 1e-3 .. 1e38."""
    lights = []
    for _ in range(draw(st.integers(0, 3))):
        where = draw(st.sampled_from(["inside", "vertex", "near", "far"]))
        pos = {"inside": centre, "vertex": vertices[rng.integers(len(vertices))],
               "near": centre + rng.normal(size=3) * size * 2,
               "far": centre + unit(rng.normal(size=3)) * size * 1e4}[where]
        strength = 10.0 ** draw(st.floats(-3, 38)) * size ** 2
        strength = min(strength, 3e38)
        kind = draw(st.sampled_from(["point", "spot", "sun"]))
        if kind == "point":
            lights.append(PointLight(pos, strength, color=rng.uniform(0, 1, 3)))
        elif kind == "spot":
            lights.append(SpotLight(pos, rng.normal(size=3), strength, rng.uniform(0.1, np.pi), rng.uniform(0, 1)))
        else:
            lights.append(SunLight(rng.normal(size=3), min(10.0 ** draw(st.floats(-3, 38)), 3e38)))
    return lights


def random_uvs(rng, positions, triangles):
    """Per-corner uvs: a random affine map of the positions, 1e-3 to 1e6 repeats."""
    a = rng.normal(size=(3, 2)) * 10.0 ** rng.uniform(-3, 6)
    uv = (positions.astype(np.float64) / np.abs(positions).max()) @ a + rng.normal(size=2) * 10.0 ** rng.uniform(0, 6)
    return uv[triangles].astype(np.float32)


def render_settings(draw, W, H, max_samples=16):
    aa = draw(st.sampled_from([("NONE", 1), ("MSAA", 4)] + ([("MSAA", 16)] if max_samples >= 16 else [])))
    return RenderSettings(W, H, aa=aa[0], aa_samples=aa[1], passes=ALL_PASSES,
                          shading=draw(st.sampled_from(["FLAT", "GOURAUD", "PHONG"])),
                          lighting=draw(st.sampled_from(["BLINN_PHONG", "UNLIT"])),
                          two_sided=draw(st.booleans()), threads=draw(st.sampled_from([1, 2])))


def world_vertices(points, m):
    return points.astype(np.float64) @ m[:3, :3].T + m[:3, 3]


def check_closed_coverage(frame, scene, settings, counts_ok, what):
    """Counts outside ``counts_ok`` only where snapping folded the mesh (see the module docstring)."""
    bad = ~counts_ok(frame.coverage)
    if bad.any():
        folded, n = inverted_footprint(scene, settings)
        assert folded[bad].all(), f"{what}: {bad.sum()} samples with counts {np.unique(frame.coverage[bad])} " \
                                  f"outside any turned-over triangle ({n} of them)"
    return int(bad.sum())


# --- the properties --------------------------------------------------------------

FOLDS = {"outside": 0, "inside": 0}


@pytest.mark.slow
def test_closed_convex_meshes_seen_from_outside():
    @fuzz_settings("outside")
    @given(data=st.data())
    def prop(calls, data):
        draw = data.draw
        points, tris, m = draw(convex_meshes())
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        world = world_vertices(points, m)
        centre = world.mean(axis=0)
        radius = np.linalg.norm(world - centre, axis=1).max()
        # a camera outside, the whole mesh in front of its near plane, maybe far off-centre
        direction = unit(rng.normal(size=3))
        eye = centre + direction * radius * 10.0 ** draw(st.floats(np.log10(2.0), 2))
        target = centre + rng.normal(size=3) * radius * 0.3
        W, H = draw(st.integers(8, 32)), draw(st.integers(8, 24))
        up = unit(rng.normal(size=3))
        view = look_at(eye, target, up)
        depth = -(world @ view[2, :3] + view[2, 3])
        near, far = depth.min() * 0.5, depth.max() * 2.0
        if draw(st.booleans()):
            projection = perspective(np.radians(draw(st.floats(10, 120))), W / H, near, far)
        else:
            half = radius * 10.0 ** draw(st.floats(-1, 0.5))
            projection = orthographic(half * W / H, half, near, far)
        cam = Camera(view, projection)
        mats = random_materials(draw, rng)
        mesh = Mesh(points, tris, matrix=m, uvs=random_uvs(rng, points, tris),
                    material_indices=rng.integers(0, len(mats), len(tris)))
        scene = Scene([mesh], mats, random_lights(draw, rng, centre, radius, world), cam,
                      ambient=rng.uniform(0, 0.2, 3))
        settings = render_settings(draw, W, H, max_samples=4)
        frame = tessera.render(scene, settings)
        check_passes(frame, near, far, "outside")
        FOLDS["outside"] += check_closed_coverage(frame, scene, settings, lambda c: (c == 0) | (c == 2), "outside")
        assert (frame.coverage % 2 == 0).all()
        normals, offsets = hull_planes(world, outward(tris, m))

        def hits(o, d):
            t_in, t_out = ray_convex(o, d, normals, offsets)
            return t_in < t_out

        inside, outside = classify_samples(cam, W, H, settings.samples, hits)
        assert (frame.coverage[inside] >= 2).all(), "a hole"
        assert (frame.coverage[outside] == 0).all()
        if settings.samples == 1:
            # The depth pass is where the ray enters the solid, to within the snap: a covered
            # sample is at most 1/512 px per axis from the exact surface it shows, so its depth
            # is the entry depth within the change of that depth over 1/256 px (a grazing ray at
            # the silhouette, leaving within 1e-3 of where it entered, may show the back face).
            sure = inside[..., 0]
            sx, sy = sample_screen_points(W, H, 1)
            entry, leave = [], []
            step = 1 / SUBPIXEL_ONE
            for dx, dy in ((0, 0), (step, 0), (-step, 0), (0, step), (0, -step)):
                o, d = rays(cam, W, H, sx + dx, sy + dy)
                t_in, t_out = ray_convex(o, d, normals, offsets)
                axial = lambda t: -((o + t[..., None] * d) @ view[2, :3] + view[2, 3])[..., 0]  # noqa: E731
                entry.append(axial(t_in)[sure])
                leave.append(axial(t_out)[sure])
            entry, leave = np.array(entry), np.array(leave)
            got = frame.depth[sure].astype(np.float64)
            slack = 2 * np.abs(entry[1:] - entry[0]).max(0) + 1e-5 * entry[0]
            grazing = (leave < entry * (1 + 1e-3)).any(0)
            ok = np.abs(got - entry[0]) <= slack
            ok |= grazing & (got >= entry[0] - slack) & (got <= leave.max(0) * (1 + 1e-5))
            assert ok.all(), dict(got=got[~ok], entry=entry[:, ~ok], leave=leave[:, ~ok], ortho=cam.orthographic,
                                  at=np.argwhere(sure)[~ok], W=W, H=H)
        calls.append(1)

    run_counted("outside", prop)


@pytest.mark.slow
def test_closed_convex_meshes_seen_from_inside():
    @fuzz_settings("inside")
    @given(data=st.data())
    def prop(calls, data):
        draw = data.draw
        points, tris, m = draw(convex_meshes())
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        world = world_vertices(points, m)
        normals, offsets = hull_planes(world, outward(tris, m))
        centre = world.mean(axis=0)
        # somewhere inside, at least 10% of the inradius from every face plane
        inset = offsets - normals @ centre
        eye = centre + rng.uniform(-1, 1, 3) * inset.min() * 0.5
        clearance = (offsets - normals @ eye).min()
        assert clearance > 0
        W, H = draw(st.integers(8, 32)), draw(st.integers(8, 24))
        fov = np.radians(draw(st.floats(20, 140)))
        corner = np.sqrt(1 + np.tan(fov / 2) ** 2 * (1 + (W / H) ** 2))
        near = clearance / (4 * corner)
        far = 4 * np.linalg.norm(world - eye, axis=1).max()
        cam = Camera(look_at(eye, eye + unit(rng.normal(size=3)), unit(rng.normal(size=3))),
                     perspective(fov, W / H, near, far))
        mats = random_materials(draw, rng)
        mesh = Mesh(points, tris, matrix=m, uvs=random_uvs(rng, points, tris))
        scene = Scene([mesh], mats, random_lights(draw, rng, centre, np.abs(inset).min(), world), cam,
                      ambient=rng.uniform(0, 0.2, 3))
        settings = render_settings(draw, W, H)
        frame = tessera.render(scene, settings)
        check_passes(frame, near, far, "inside")
        FOLDS["inside"] += check_closed_coverage(frame, scene, settings, lambda c: c == 1, "inside")
        assert (frame.coverage % 2 == 1).all(), "a hole or a double hit"
        assert (frame.color[..., 3] == 1).all()
        calls.append(1)

    run_counted("inside", prop)


@pytest.mark.slow
def test_random_triangle_soups():
    @fuzz_settings("soup")
    @given(data=st.data())
    def prop(calls, data):
        draw = data.draw
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        n = draw(st.integers(1, 60))
        W, H = draw(st.integers(1, 40)), draw(st.integers(1, 40))
        near, far = 10.0 ** draw(st.floats(-4, 0)), 10.0 ** draw(st.floats(1, 5))
        if draw(st.booleans()):
            projection = perspective(np.radians(draw(st.floats(5, 150))), W / H, near, far)
        else:   # orthographic, its near plane maybe behind the camera
            near = -far if draw(st.booleans()) else near
            projection = orthographic(1.0, H / W, near, far)
        cam = Camera(look_at((0, 0, 0), (0, 0, -1), (0, 1, 0)), projection)
        kind = draw(st.sampled_from(["spread", "behind", "near plane", "huge", "tiny", "slivers", "mixed"]))
        spread = 10.0 ** draw(st.floats(-6, 7))
        pts = rng.normal(size=(3 * n, 3)) * spread + [0, 0, -10.0 ** draw(st.floats(-3, 4))]
        if kind in ("behind", "mixed"):
            pts[rng.random(3 * n) < 0.4, 2] *= -1
        if kind in ("near plane", "mixed"):
            pts[rng.random(3 * n) < 0.4, 2] = -near
        if kind == "huge":
            pts[:, :2] *= 1e6
        if kind == "tiny":
            pts = pts[:1] + rng.normal(size=pts.shape) * spread * 1e-6
        if kind == "slivers":
            pts[2::3] = pts[0::3] + (pts[1::3] - pts[0::3]) * rng.uniform(-1, 2, (n, 1)) + rng.normal(size=(n, 3)) * 1e-7 * spread
        pts = np.clip(pts, -1e30, 1e30).astype(np.float32)
        tris = np.arange(3 * n, dtype=np.int32).reshape(n, 3)
        normals = rng.normal(size=(n, 3, 3)) * 10.0 ** rng.uniform(-30, 30, (n, 3, 1))
        mats = random_materials(draw, rng)
        mesh = Mesh(pts, tris, normals=normals.astype(np.float32) if draw(st.booleans()) else None,
                    uvs=random_uvs(rng, pts, tris), colors=rng.uniform(0, 2, (n, 3, 3)),
                    material_indices=rng.integers(0, len(mats), n))
        lights = random_lights(draw, rng, np.array([0.0, 0, -1]), spread, pts.astype(np.float64))
        scene = Scene([mesh], mats, lights, cam, ambient=rng.uniform(0, 0.2, 3))
        settings = render_settings(draw, W, H)
        frame = tessera.render(scene, settings)
        # a triangle cut by the near plane carries float32 barycentrics of its corners: its depths
        # are in [near, far] to 2^-24 of their distance (found by this test: 8e-5 below near = 1
        # for corners 9e3 away; see docs/stability.md)
        check_passes(frame, near, far, f"soup {kind}", extent=np.abs(pts).max())
        calls.append(1)

    run_counted("soup", prop)
