"""The C kernel against the pure-NumPy reference of the per-pixel stage.

The reference runs in float64. The kernel's general path (double) agrees to
1e-5; its float32 lanes (shade_lanes.c, most pixels) keep 1e-5 for depth,
normals and uvs but not for texture colour: the perspective weights carry
2^-24 relative error, so a uv moves by about 2^-22 of the triangle's uv span,
and on the demo floor (14 repeats of its checker across one triangle, about
3.6k texels) a texel position by up to 1e-3 texel; a bilinear colour moves by
up to that times the texture's contrast. COLOR_TOLERANCE is that bound
(LANE_MAX_TEXEL_SPAN keeps every lane triangle within it); test_lanes.py
compares the lanes with the general path directly.
"""
import numpy as np
import pytest

import tessera
from tessera.demo import demo_scene, demo_settings
from tessera.reference import render_reference
from tessera.shapes import checker, grid_plane, uv_sphere


COLOR_TOLERANCE = 1e-3   # relative to the brightest value; see the module's docstring
UV_TOLERANCE = 5e-5      # 2^-22 of the demo floor's uv span of 14, with its whole periods added back


def assert_frames_match(a, b, tol=1e-5):
    assert a.color.shape == b.color.shape
    assert np.abs(a.color - b.color).max() <= COLOR_TOLERANCE * max(1.0, np.abs(b.color).max())
    for name, limit in (("normal", tol), ("uv", UV_TOLERANCE)):
        x, y = getattr(a, name), getattr(b, name)
        if y is not None:
            assert np.abs(x - y).max() <= limit, name
    if b.depth is not None:
        assert np.array_equal(np.isinf(a.depth), np.isinf(b.depth))
        fin = np.isfinite(b.depth)
        assert np.allclose(a.depth[fin], b.depth[fin], rtol=tol, atol=0)


@pytest.mark.parametrize("shading", ["FLAT", "GOURAUD", "PHONG"])
@pytest.mark.parametrize("aa,samples", [("NONE", 1), ("MSAA", 4), ("MSAA", 16)])
def test_demo_scene_matches(shading, aa, samples):
    scene = demo_scene(80, 48)
    settings = demo_settings(80, 48, shading=shading, aa=aa, aa_samples=samples, passes=("depth", "normal", "uv"))
    assert_frames_match(tessera.render(scene, settings), render_reference(scene, settings))


def _textured_scene(wrap, orthographic=False):
    rng = np.random.default_rng(7)
    tex = tessera.Texture.from_array(rng.uniform(0, 1, (37, 23, 3)).astype(np.float32), colorspace="linear")
    cb = tessera.Texture.from_array(checker(64, 8), colorspace="linear")
    p, t, uv = grid_plane(4.0, 3, uv_repeat=2.5)
    uv = uv - 0.7   # reach outside [0, 1] on every side
    colors = rng.uniform(0.3, 1.0, size=(len(t), 3, 3))
    plane = tessera.Mesh(p, t, name="plane", uvs=uv, colors=colors, material_indices=np.zeros(len(t)))
    sp, st, suv = uv_sphere(12, 6, 0.8)
    m = np.eye(4)
    m[:3, 3] = (0.5, 0.3, 0.9)
    ball = tessera.Mesh(sp, st, name="ball", uvs=suv, material_indices=np.ones(len(st)), matrix=m)
    mats = [tessera.Material("noise", kd=tex, ks=(0.3, 0.2, 0.1), shininess=12, wrap=wrap, ka=(0.2, 0.1, 0.0)),
            tessera.Material("ball", kd=cb, ks=(0.5, 0.5, 0.5), shininess=40, emission=(0.05, 0.0, 0.02), wrap=wrap)]
    lights = [tessera.SunLight((0.3, 0.2, -1.0), irradiance=1.5),
              tessera.SpotLight((0, -1, 3), (0, 0.3, -1), intensity=20, cone_angle=0.9, blend=0.4),
              tessera.PointLight((1, 1, 1.0), intensity=3)]
    eye = (0.8, -3.5, 2.5)
    view = tessera.look_at(eye, (0, 0, 0.3))
    proj = tessera.orthographic(2.5, 1.6, 0.1, 20) if orthographic else tessera.perspective(0.9, 72 / 48, 0.1, 20)
    return tessera.Scene([plane, ball], mats, lights, tessera.Camera(view, proj), ambient=(0.1, 0.1, 0.1))


@pytest.mark.parametrize("wrap", ["REPEAT", "EXTEND", "CLIP", "MIRROR"])
@pytest.mark.parametrize("texture_filter", ["NEAREST", "BILINEAR", "TRILINEAR", "ANISOTROPIC"])
def test_textured_scene_matches(wrap, texture_filter):
    scene = _textured_scene(wrap)
    settings = tessera.RenderSettings(72, 48, texture_filter=texture_filter, passes=("depth", "uv"))
    assert_frames_match(tessera.render(scene, settings), render_reference(scene, settings))


@pytest.mark.parametrize("shading", ["FLAT", "GOURAUD", "PHONG"])
def test_orthographic_msaa_two_sided_matches(shading):
    scene = _textured_scene("REPEAT", orthographic=True)
    for two_sided in (True, False):
        settings = tessera.RenderSettings(72, 48, shading=shading, aa="MSAA", aa_samples=8, two_sided=two_sided,
                                          passes=("depth", "normal"))
        assert_frames_match(tessera.render(scene, settings), render_reference(scene, settings))


def test_random_triangle_soup_matches():
    rng = np.random.default_rng(3)
    for trial in range(5):
        n = 60
        pos = rng.uniform(-1.5, 1.5, size=(3 * n, 3))
        normals = rng.normal(size=(n, 3, 3))
        mesh = tessera.Mesh(pos, np.arange(3 * n).reshape(-1, 3), normals=normals,
                            material_indices=rng.integers(0, 3, n))
        mats = [tessera.Material(f"m{i}", kd=rng.uniform(0, 1, 3), ks=rng.uniform(0, 1, 3) * (i > 0),
                                 shininess=rng.uniform(1, 100)) for i in range(3)]
        lights = [tessera.PointLight(rng.uniform(-3, 3, 3), intensity=rng.uniform(1, 10)) for _ in range(2)]
        cam = tessera.Camera(tessera.look_at((0, -4, 1), (0, 0, 0)), tessera.perspective(1.0, 1.0, 0.5, 10))
        scene = tessera.Scene([mesh], mats, lights, cam, ambient=(0.05, 0.05, 0.05))
        for shading in ("FLAT", "GOURAUD", "PHONG"):
            settings = tessera.RenderSettings(48, 48, shading=shading, aa="MSAA" if trial % 2 else "NONE",
                                              passes=("depth", "normal"))
            assert_frames_match(tessera.render(scene, settings), render_reference(scene, settings))


@pytest.mark.parametrize("texture_filter", ["TRILINEAR", "ANISOTROPIC"])
@pytest.mark.parametrize("lod_bias", [-1.5, 0.75])
def test_lod_bias_matches(texture_filter, lod_bias):
    scene = _textured_scene("REPEAT")
    settings = tessera.RenderSettings(72, 48, texture_filter=texture_filter, lod_bias=lod_bias)
    biased = tessera.render(scene, settings)
    assert_frames_match(biased, render_reference(scene, settings))
    plain = tessera.render(scene, tessera.RenderSettings(72, 48, texture_filter=texture_filter))
    assert np.abs(biased.color - plain.color).max() > 1e-3   # the bias changes the image
