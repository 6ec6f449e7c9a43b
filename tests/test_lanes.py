"""The float32 lanes (core/kernels/shade_lanes.c) against the double-precision
general path, their two builds against each other, and the variant choice.

Each comparison renders in child processes, since the build and whether the
lanes run are chosen once when the kernels load (TESSERA_SIMD=0: the baseline
build; TESSERA_LANES=0: every pixel on the general path). The lanes agree
with the general path to the tolerances of test_kernel_reference.py (texture
colour to 1e-3 of the brightest value, see its docstring), and the AVX2 and
baseline builds agree bit for bit: both use only correctly rounded operations
(the AVX2 build's fused multiply-adds are libm's exact fmaf on the baseline).
"""
import os
import subprocess
import sys

import numpy as np
import pytest

import tessera
from tessera import limits as L
from tessera.demo import demo_scene, demo_settings
from tessera.shapes import checker, grid_plane, uv_sphere

sys.path.insert(0, os.path.dirname(__file__))
from test_kernel_reference import COLOR_TOLERANCE, UV_TOLERANCE, _textured_scene  # noqa: E402

PASSES = ("depth", "normal", "uv", "mesh_index")


def _soup():
    rng = np.random.default_rng(5)
    n = 80
    pos = rng.uniform(-1.5, 1.5, size=(3 * n, 3))
    mesh = tessera.Mesh(pos, np.arange(3 * n).reshape(-1, 3), normals=rng.normal(size=(n, 3, 3)),
                        colors=rng.uniform(0.2, 1, (n, 3, 3)), material_indices=rng.integers(0, 3, n))
    mats = [tessera.Material(f"m{i}", kd=rng.uniform(0, 1, 3), ks=rng.uniform(0, 1, 3) * (i > 0),
                             shininess=rng.uniform(1, 100), holdout=i == 2) for i in range(3)]
    lights = [tessera.PointLight((1.0, -2.0, 2.0), 6.0),
              tessera.SpotLight((0, -2, 3), (0, 0.4, -1), intensity=15, cone_angle=0.8, blend=0.3),
              tessera.SunLight((0.2, 0.3, -1.0), irradiance=0.7)]
    cam = tessera.Camera(tessera.look_at((0, -4, 1), (0, 0, 0)), tessera.perspective(1.0, 1.0, 0.5, 10))
    return tessera.Scene([mesh], mats, lights, cam, ambient=(0.05, 0.05, 0.05))


def _extreme():
    """A triangle with uvs near 1e6 and a sliver beside an ordinary quad: the
    first two must take the general path (their pixels equal to it bit for bit)."""
    p, t, uv = grid_plane(2.0, 2, uv_repeat=1.0)
    tex = tessera.Texture.from_array(checker(64, 8), colorspace="linear")
    quad = tessera.Mesh(p, t, name="quad", uvs=uv)
    # EXTEND keeps whole periods in: uvs of 100 exceed LANE_MAX_UV
    far_uv = tessera.Mesh(np.float32([[-0.8, -0.8, 0.3], [0.0, -0.8, 0.3], [-0.8, 0.0, 0.3]]), np.int32([[0, 1, 2]]),
                          name="far_uv", material_indices=np.ones(1),
                          uvs=np.float32([[[100, 100], [100.5, 100], [100, 100.5]]]))
    # about 0.2 pixel high and 55 long, across the rows: thinner than LANE_MIN_HEIGHT
    sliver = tessera.Mesh(np.float32([[-1, 0, 0.5], [1, 0.6, 0.5], [-0.00215, 0.30719, 0.5]]), np.int32([[0, 1, 2]]),
                          name="sliver", uvs=np.float32([[[0, 0], [1, 0], [0.5, 0.1]]]))
    cam = tessera.Camera(tessera.look_at((0, -0.5, 3), (0, 0, 0)), tessera.perspective(0.9, 1.0, 0.1, 10))
    mats = [tessera.Material("tex", kd=tex, ks=(0.3, 0.3, 0.3), shininess=30),
            tessera.Material("extend", kd=tex, ks=(0.3, 0.3, 0.3), shininess=30, wrap="EXTEND")]
    return tessera.Scene([quad, far_uv, sliver], mats,
                         [tessera.PointLight((0.3, 0.2, 2.0), 5.0)], cam, ambient=(0.1, 0.1, 0.1))


def _sphere_unlit():
    p, t, uv = uv_sphere(24, 12)
    tex = tessera.Texture.from_array(checker(32, 4), colorspace="linear")
    cam = tessera.Camera(tessera.look_at((0, -3, 1), (0, 0, 0)), tessera.perspective(0.9, 1.0, 0.1, 10))
    return tessera.Scene([tessera.Mesh(p, t, uvs=uv)], [tessera.Material("s", kd=tex, emission=(0.1, 0, 0))],
                         [], cam)


def _grazing_floor(wrap, texture):
    """A floor seen at a grazing angle: footprints from magnified to far minified, anisotropy
    ratios past MAX_ANISOTROPY, uvs over the texture's borders on every side."""
    p, t, uv = grid_plane(6.0, 4, uv_repeat=3.0)
    mesh = tessera.Mesh(p, t, uvs=uv - 1.1)
    cam = tessera.Camera(tessera.look_at((0.3, -3.2, 0.35), (0, 0, 0.05)), tessera.perspective(1.1, 1.5, 0.05, 20))
    return tessera.Scene([mesh], [tessera.Material("floor", kd=texture, ks=(0.2, 0.2, 0.2), shininess=20, wrap=wrap)],
                         [tessera.PointLight((0.5, -1.0, 2.0), 6.0)], cam, ambient=(0.1, 0.1, 0.1))


def _texture(kind):
    if kind == "npot":   # 37 x 23 noise: odd level sizes down to 1 x 1, no two neighbours alike
        pixels = np.random.default_rng(3).uniform(0, 1, (23, 37, 3)).astype(np.float32)
    elif kind == "one":  # 1 x 1: one level, every tap the same texel
        pixels = np.float32([[[0.8, 0.4, 0.1]]])
    else:                # a checker: hard edges, where a probe's position shows most
        pixels = checker(64, 8)
    return tessera.Texture.from_array(pixels, colorspace="linear")


def case(name):
    """(scene, settings) of the named comparison case."""
    if name.startswith("demo"):
        _, shading, aa = name.split("-")
        samples = int(aa)
        return demo_scene(96, 64), demo_settings(96, 64, shading=shading, aa="MSAA" if samples > 1 else "NONE",
                                                 aa_samples=max(samples, 4), passes=PASSES)
    if name.startswith("textured"):
        _, wrap, filt = name.split("-")
        return _textured_scene(wrap), tessera.RenderSettings(72, 48, texture_filter=filt, passes=PASSES)
    if name.startswith("ortho"):
        return _textured_scene("MIRROR", orthographic=True), tessera.RenderSettings(
            72, 48, aa="MSAA", aa_samples=8, passes=PASSES)
    if name.startswith("soup"):
        shading = name.split("-")[1]
        return _soup(), tessera.RenderSettings(64, 64, shading=shading, passes=PASSES)
    if name.startswith("grazing"):
        _, kind, wrap, filt = name.split("-")
        return _grazing_floor(wrap, _texture(kind)), tessera.RenderSettings(72, 48, texture_filter=filt, passes=PASSES)
    if name == "extreme":
        return _extreme(), tessera.RenderSettings(64, 64, passes=PASSES)
    if name == "dense":   # triangles of a pixel or two: their boxes are below LANE_MIN_BOX_PIXELS
        p, t, _ = uv_sphere(160, 80)
        cam = tessera.Camera(tessera.look_at((0, -3, 1), (0, 0, 0)), tessera.perspective(0.9, 1.0, 0.1, 10))
        return (tessera.Scene([tessera.Mesh(p, t)], [tessera.Material("s", kd=(0.6, 0.5, 0.4), ks=(0.3, 0.3, 0.3))],
                              [tessera.PointLight((1, -2, 2), 6.0)], cam),
                tessera.RenderSettings(64, 64, passes=PASSES))
    if name == "unlit":
        return _sphere_unlit(), tessera.RenderSettings(64, 64, lighting="UNLIT", passes=PASSES)
    raise ValueError(name)


WRAPS = ("REPEAT", "EXTEND", "MIRROR", "CLIP")
FILTERS = ("NEAREST", "BILINEAR", "TRILINEAR", "ANISOTROPIC")
CASES = ([f"demo-{s}-{a}" for s in ("FLAT", "GOURAUD", "PHONG") for a in (1, 4)]
         + [f"textured-{w}-{f}" for w in ("REPEAT", "MIRROR", "CLIP") for f in ("NEAREST", "TRILINEAR", "ANISOTROPIC")]
         + [f"grazing-npot-{w}-{f}" for w in WRAPS for f in FILTERS]
         + [f"grazing-checker-{w}-ANISOTROPIC" for w in WRAPS]
         + [f"grazing-one-{w}-{f}" for w in ("REPEAT", "CLIP") for f in FILTERS]
         + ["ortho", "soup-PHONG", "soup-GOURAUD", "extreme", "unlit", "dense"])


def render_in_child(tmp_path, names, **env):
    """Render every case in one child process with `env`: {name: dict of arrays, and the shading
    variant's name, build and share of the covered pixels}."""
    out = tmp_path / ("frames_" + "_".join(f"{k}{v}" for k, v in sorted(env.items())) + ".npz")
    code = ("import sys, numpy as np, tessera; sys.path.insert(0, sys.argv[1]); import test_lanes as T\n"
            "arrays = {}\n"
            "for name in sys.argv[3:]:\n"
            "    scene, settings = T.case(name)\n"
            "    f = tessera.render(scene, settings)\n"
            "    for p in ('color',) + T.PASSES: arrays[name + '/' + p] = getattr(f, p)\n"
            "    v = f.report.plan.facts('shading variant')\n"
            "    arrays[name + '/variant'] = np.array(str(v['variant']))\n"
            "    arrays[name + '/build'] = np.array(str(v['build']))\n"
            "    arrays[name + '/share'] = np.array(100.0 * v['lane_pixels'] / max(v['covered'], 1))\n"
            "np.savez(sys.argv[2], **arrays)\n")
    subprocess.run([sys.executable, "-c", code, os.path.dirname(__file__), str(out), *names], check=True,
                   env=dict(os.environ, **env))
    with np.load(out) as data:
        frames = {}
        for key in data.files:
            name, what = key.split("/")
            frames.setdefault(name, {})[what] = data[key]
    return frames


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("lanes")
    return {"lanes": render_in_child(tmp, CASES), "general": render_in_child(tmp, CASES, TESSERA_LANES="0"),
            "baseline": render_in_child(tmp, CASES, TESSERA_SIMD="0")}


@pytest.mark.parametrize("name", CASES)
def test_lanes_agree_with_the_general_path(renders, name):
    lanes, general = renders["lanes"][name], renders["general"][name]
    assert str(general["variant"]) == "None" and str(lanes["variant"]) != "None"     # lanes off, on
    peak = max(1.0, np.abs(general["color"]).max())
    assert np.isfinite(lanes["color"]).all()
    assert np.abs(lanes["color"] - general["color"]).max() <= COLOR_TOLERANCE * peak
    np.testing.assert_array_equal(np.isinf(lanes["depth"]), np.isinf(general["depth"]))
    fin = np.isfinite(general["depth"])
    np.testing.assert_allclose(lanes["depth"][fin], general["depth"][fin], rtol=1e-5, atol=0)
    assert np.abs(lanes["normal"] - general["normal"]).max() <= 1e-5
    assert np.abs(lanes["uv"] - general["uv"]).max() <= UV_TOLERANCE
    np.testing.assert_array_equal(lanes["mesh_index"], general["mesh_index"])


@pytest.mark.parametrize("name", CASES)
def test_avx2_and_baseline_builds_are_bit_identical(renders, name):
    if not tessera._kernels.lane_variant(np.zeros(L.INT_PARAMS, np.int32), np.zeros(L.MATERIAL_STRIDE, np.float32))[1] == "avx2":
        pytest.fail("this machine has AVX2 (the CI machines do): the AVX2 build should run")
    lanes, baseline = renders["lanes"][name], renders["baseline"][name]
    assert str(baseline["build"]) == "baseline" and str(lanes["build"]) == "avx2"
    for what in ("color",) + PASSES:
        np.testing.assert_array_equal(lanes[what], baseline[what], err_msg=what)


def test_most_pixels_run_in_lanes_and_the_extreme_triangles_do_not(renders):
    """The report's share; the triangle whose uvs exceed LANE_MAX_UV and the
    sliver leave their pixels to the general path, so those pixels equal it exactly."""
    share = {name: float(r["share"]) for name, r in renders["lanes"].items()}
    assert share["demo-PHONG-1"] > 85 and share["textured-REPEAT-TRILINEAR"] > 85
    assert share["dense"] < 5   # a dense mesh's tiny triangles cost less on the general path
    assert share["demo-PHONG-4"] < share["demo-PHONG-1"]   # edge pixels of MSAA on the general path
    lanes, general = renders["lanes"]["extreme"], renders["general"]["extreme"]
    scene, _ = case("extreme")
    for mesh_index in (1, 2):
        mine = lanes["mesh_index"] == mesh_index
        assert mine.sum() > 0
        np.testing.assert_array_equal(lanes["color"][mine], general["color"][mine])
    assert share["extreme"] < 100


@pytest.mark.parametrize("name,variant", [("demo-PHONG-1", "phong_textured"), ("soup-PHONG", "phong"),
                                          ("soup-GOURAUD", "prelit"), ("unlit", "unlit_textured"),
                                          ("demo-FLAT-1", "prelit_textured")])
def test_the_report_names_the_variant_the_scene_needs(renders, name, variant):
    assert str(renders["lanes"][name]["variant"]) == variant


def test_a_scene_without_specular_runs_the_diffuse_variant():
    scene = demo_scene(48, 32)
    for m in scene.materials:
        m.ks = np.zeros(3)
    frame = tessera.render(scene, demo_settings(48, 32))
    assert frame.report.plan.facts("shading variant")["variant"] == "phong_diffuse_textured"
