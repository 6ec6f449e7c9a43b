"""The pipeline as a whole: the report, leaving out unused stages, cancelling."""
import re

import numpy as np
import pytest

import tessera
from tessera.demo import demo_scene, demo_settings
from tessera.plan import Reason
from tessera.shapes import uv_sphere


def _sphere_scene(lights=True, ks=0.0, textured=False):
    p, t, uv = uv_sphere(24, 12)
    kd = tessera.Texture.from_array(np.full((8, 8, 3), 0.5, np.float32), colorspace="linear") if textured else (0.7, 0.2, 0.2)
    mat = tessera.Material("red", kd=kd, ks=(ks, ks, ks), shininess=30)
    cam = tessera.Camera(tessera.look_at((0, -4, 1), (0, 0, 0)), tessera.perspective(0.8, 1, 0.1, 20))
    lit = [tessera.PointLight((2, -3, 3), intensity=20)] if lights else []
    return tessera.Scene([tessera.Mesh(p, t, uvs=uv)], [mat], lit, cam, ambient=(0.1, 0.1, 0.1))


def test_report_lists_every_stage_with_its_time():
    frame = tessera.render(demo_scene(64, 48), demo_settings(64, 48))
    text = str(frame.report)
    assert frame.report.ran("clip")     # timed within setup
    for stage in ("transform", "setup", "bin", "texture", "raster+shade"):
        assert frame.report.ran(stage), stage
        assert frame.report.seconds(stage) > 0, stage      # measured, not left at zero
        shown = re.search(rf"^  {re.escape(stage)} +ran +([0-9.]+)", text, flags=re.M)
        assert shown and float(shown.group(1)) == pytest.approx(frame.report.seconds(stage) * 1e3, abs=0.006)
    assert "Tessera render report" in text and "total" in text


def test_untextured_scene_skips_texture_sampling_and_derivatives():
    frame = tessera.render(_sphere_scene(), tessera.RenderSettings(32, 32))
    assert frame.report.skipped("texture")
    assert frame.report.plan.reason("texture") is Reason.NO_VISIBLE_TEXTURE
    frame = tessera.render(_sphere_scene(textured=True), tessera.RenderSettings(32, 32, texture_filter="BILINEAR"))
    assert frame.report.ran("texture") and frame.report.skipped("uv derivatives")
    frame = tessera.render(_sphere_scene(textured=True), tessera.RenderSettings(32, 32, texture_filter="TRILINEAR"))
    assert frame.report.ran("uv derivatives")


def test_specular_is_skipped_where_ks_is_zero_and_the_image_is_the_same():
    scene = _sphere_scene(ks=0.0)
    skipped = tessera.render(scene, tessera.RenderSettings(48, 48))
    forced = tessera.render(scene, tessera.RenderSettings(48, 48, skip_unused=False))
    assert skipped.report.skipped("specular") and not forced.report.skipped("specular")
    assert np.array_equal(skipped.color, forced.color)
    lit = tessera.render(_sphere_scene(ks=0.5), tessera.RenderSettings(48, 48))
    assert not lit.report.skipped("specular") and lit.color[..., 0].max() > skipped.color[..., 0].max()


def test_no_lights_skips_the_light_loop():
    frame = tessera.render(_sphere_scene(lights=False), tessera.RenderSettings(32, 32, shading="GOURAUD"))
    assert frame.report.skipped("light loop") and not frame.report.ran("vertex lighting")
    covered = frame.color[..., 3] == 1
    # ambient only: k_a I_a with k_a = k_d
    assert np.allclose(frame.color[covered][:, :3], [0.07, 0.02, 0.02], atol=1e-6)


def test_unlit_skips_lighting():
    frame = tessera.render(_sphere_scene(), tessera.RenderSettings(32, 32, lighting="UNLIT"))
    assert frame.report.skipped("lighting")
    covered = frame.color[..., 3] == 1
    assert np.allclose(frame.color[covered][:, :3], [0.7, 0.2, 0.2], atol=1e-7)


def test_per_sample_buffers_only_with_anti_aliasing():
    scene = _sphere_scene()
    assert tessera.render(scene, tessera.RenderSettings(32, 32)).report.skipped("per-sample buffers")
    msaa = tessera.render(scene, tessera.RenderSettings(32, 32, aa="MSAA", aa_samples=4))
    assert not msaa.report.skipped("per-sample buffers")
    # edges get fractional coverage only with samples
    alpha = msaa.color[..., 3]
    assert ((alpha > 0) & (alpha < 1)).any()


def test_passes_are_only_allocated_when_requested():
    frame = tessera.render(_sphere_scene(), tessera.RenderSettings(32, 32))
    assert frame.depth is None and frame.normal is None and frame.uv is None
    assert frame.report.skipped("depth pass")
    frame = tessera.render(_sphere_scene(), tessera.RenderSettings(32, 32, passes=("depth", "normal", "uv")))
    assert frame.depth.shape == (32, 32) and frame.normal.shape == (32, 32, 3) and frame.uv.shape == (32, 32, 2)


def test_cancel_raises_and_returns_nothing():
    calls = []

    def cancel():
        calls.append(1)
        return len(calls) > 1

    with pytest.raises(tessera.RenderCancelled):
        tessera.render(demo_scene(256, 256), demo_settings(256, 256, threads=1), cancel=cancel)
    assert len(calls) == 2


def test_progress_reaches_one():
    seen = []
    tessera.render(demo_scene(256, 128), demo_settings(256, 128), progress=seen.append)
    assert seen[-1] == 1.0 and all(a <= b for a, b in zip(seen, seen[1:]))


def test_empty_scene_renders_background():
    cam = tessera.Camera(np.eye(4), tessera.perspective(1.0, 1, 0.1, 10))
    frame = tessera.render(tessera.Scene([], [], [], cam), tessera.RenderSettings(8, 8, background=(0.1, 0.2, 0.3, 1)))
    assert np.allclose(frame.color, [0.1, 0.2, 0.3, 1])


def test_memory_is_estimated_before_rendering():
    scene = _sphere_scene()
    need = tessera.estimate_memory(scene, tessera.RenderSettings(1920, 1080))
    assert 1920 * 1080 * 16 < need < 1920 * 1080 * 64
    with pytest.raises(ValueError, match="memory budget"):
        tessera.render(scene, tessera.RenderSettings(1920, 1080, memory_budget=1e6))


def test_render_region_computes_only_its_pixels():
    scene = demo_scene(64, 48)
    full = tessera.render(scene, demo_settings(64, 48, passes=("depth",)))
    region = (10, 5, 40, 30)   # x0, y0, x1, y1 with y up
    part = tessera.render(scene, demo_settings(64, 48, passes=("depth",), region=region))
    rows = slice(48 - 30, 48 - 5)            # frame rows are top first
    cols = slice(10, 40)
    assert np.array_equal(part.color[rows, cols], full.color[rows, cols])
    outside = np.ones((48, 64), bool)
    outside[rows, cols] = False
    assert np.allclose(part.color[outside], demo_settings(8, 8).background)
    assert np.isinf(part.depth[outside]).all()
    assert part.report.counters["samples_tested"] < full.report.counters["samples_tested"]
    with pytest.raises(ValueError, match="region"):
        demo_settings(64, 48, region=(10, 5, 70, 30))


def test_default_memory_budget_follows_the_machine():
    """Three quarters of the physical memory, not a fixed figure."""
    total = tessera.scene.physical_memory()
    assert total > 2**30
    assert tessera.RenderSettings().memory_budget == pytest.approx(0.75 * total)


def test_budget_error_names_what_dominates():
    scene = demo_scene(64, 48)
    settings = tessera.RenderSettings(16384, 16384, memory_budget=2**30)
    with pytest.raises(tessera.MemoryBudgetError, match=r"most of it is frame buffers \(\d+\.\d\d GiB\)") as e:
        tessera.render(scene, settings)
    assert e.value.need > e.value.budget == 2**30
    assert max(e.value.parts, key=e.value.parts.get) == "frame buffers"
    assert sum(e.value.parts.values()) == e.value.need


def test_ssaa_frame_memory_counts_the_supersampled_frame():
    """SSAA k x k renders a k^2 larger frame first: the estimate made from the settings alone counts it."""
    plain = tessera.frame_memory(tessera.RenderSettings(640, 480, threads=1))
    ssaa = tessera.frame_memory(tessera.RenderSettings(640, 480, aa="SSAA", aa_samples=16, threads=1))
    tiles = tessera.limits.TILE_SIZE ** 2 * 8
    assert ssaa - tiles == 16 * (plain - tiles)
