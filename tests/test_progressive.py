"""The progressive worker behind the viewport: newest request wins, stale ones
are dropped or cancelled, and the accumulated frame is TAA's frame."""
import threading
import time

import numpy as np
import pytest

import tessera
from tessera.progressive import preview_size
from tessera.shapes import uv_sphere


def sphere_scene(segments=48, eye=(0.0, -4.0, 1.0)):
    pos, tris, _uvs = uv_sphere(segments, segments // 2)
    mesh = tessera.Mesh(pos, tris, name="sphere")
    camera = tessera.Camera(tessera.look_at(eye, (0, 0, 0)), tessera.perspective(0.8, 4 / 3, 0.1, 100.0))
    return tessera.Scene([mesh], [tessera.Material("m", kd=(0.8, 0.3, 0.2))],
                         [tessera.PointLight((2.0, -3.0, 3.0), 30.0)], camera, ambient=(0.05,) * 3)


@pytest.fixture
def worker():
    w = tessera.ProgressiveRenderer()
    yield w
    w.close()
    assert not w.alive


def test_accumulated_frame_is_taa_frame_bit_for_bit(worker):
    scene = sphere_scene()
    settings = tessera.RenderSettings(width=80, height=60, background=(0.1, 0.1, 0.1, 1.0))
    steps = []
    done = threading.Event()
    w = tessera.ProgressiveRenderer(on_frame=lambda f: (steps.append(f), f.final and done.set()))
    try:
        w.request(scene, settings, samples=6, preview_divisor=4)
        assert done.wait(60)
    finally:
        w.close()
    assert [s.samples for s in steps] == [0, 1, 2, 3, 4, 5, 6]
    assert steps[0].size == preview_size(80, 60, 4) == (20, 15) and steps[0].color.shape == (15, 20, 4)
    assert [s.final for s in steps] == [False] * 6 + [True]
    taa = tessera.render(scene, tessera.RenderSettings(width=80, height=60, background=(0.1, 0.1, 0.1, 1.0),
                                                       aa="TAA", aa_samples=6))
    assert np.array_equal(steps[-1].color, taa.color)
    # each step is the mean of the sub-frames so far: the first differs from the last
    assert not np.array_equal(steps[1].color, steps[-1].color)
    assert all(np.isfinite(s.color).all() for s in steps)


def test_one_sample_is_the_plain_frame(worker):
    scene = sphere_scene()
    settings = tessera.RenderSettings(width=64, height=48)
    g = worker.request(scene, settings, samples=1)
    frame = worker.wait(g)
    assert frame.final and frame.samples == 1 and frame.generation == g
    assert np.array_equal(frame.color, tessera.render(scene, settings).color)


def test_newest_request_wins_and_stale_ones_are_dropped(worker):
    big = sphere_scene(segments=256)
    settings = tessera.RenderSettings(width=320, height=240)
    eyes = [(np.sin(a) * 4, -np.cos(a) * 4, 1.0) for a in np.linspace(0, 1, 12)]
    for eye in eyes:
        scene = sphere_scene(segments=256, eye=eye)
        last = worker.request(scene, settings, samples=8)
    frame = worker.wait(last, timeout=120)
    assert frame is not None and frame.generation == last and frame.final
    # twelve requests arrived faster than one renders: most never started, any started was cancelled
    assert worker.dropped + worker.cancelled >= 10, (worker.dropped, worker.cancelled)
    expect = tessera.render(sphere_scene(segments=256, eye=eyes[-1]),
                            tessera.RenderSettings(width=320, height=240, aa="TAA", aa_samples=8))
    assert np.array_equal(frame.color, expect.color)
    assert not worker.busy()
    del big


def test_a_request_cancels_the_render_in_flight(worker):
    settings = tessera.RenderSettings(width=640, height=480)
    worker.request(sphere_scene(segments=512), settings, samples=64)
    t0 = time.monotonic()
    while worker.latest() is None and time.monotonic() - t0 < 60:
        time.sleep(0.005)
    small = tessera.RenderSettings(width=32, height=24)
    g = worker.request(sphere_scene(segments=16), small, samples=1)
    frame = worker.wait(g, timeout=60)
    assert frame.generation == g and frame.size == (32, 24)
    assert worker.cancelled == 1


def test_region_is_cropped_and_scaled_for_the_preview(worker):
    scene = sphere_scene()
    settings = tessera.RenderSettings(width=80, height=60, region=(10, 5, 50, 45))
    seen = []
    w = tessera.ProgressiveRenderer(on_frame=seen.append)
    try:
        w.wait(w.request(scene, settings, samples=1, preview_divisor=4))
    finally:
        w.close()
    coarse, full = seen
    assert full.region == (10, 5, 50, 45) and full.color.shape == (40, 40, 4)
    whole = tessera.render(scene, tessera.RenderSettings(width=80, height=60))
    assert np.array_equal(full.color, whole.color[60 - 45:60 - 5, 10:50])
    x0, y0, x1, y1 = coarse.region
    assert (x0, y0, x1, y1) == (2, 1, 13, 12) and coarse.color.shape == (11, 11, 4)


def test_a_failing_request_is_reported_and_the_worker_lives_on(worker):
    scene = sphere_scene()
    bad = tessera.RenderSettings(width=64, height=48, memory_budget=1000.0)
    g = worker.request(scene, bad)
    worker.wait(g)
    generation, message = worker.error()
    assert generation == g and "memory" in message.lower()
    ok = worker.request(scene, tessera.RenderSettings(width=64, height=48))
    assert worker.wait(ok).generation == ok and worker.error() is None


def test_bad_arguments_say_what_is_wrong(worker):
    scene = sphere_scene()
    with pytest.raises(ValueError, match="samples 0"):
        worker.request(scene, tessera.RenderSettings(), samples=0)
    with pytest.raises(ValueError, match="preview_divisor 100"):
        worker.request(scene, tessera.RenderSettings(), preview_divisor=100)
    worker.close()
    with pytest.raises(RuntimeError, match="closed"):
        worker.request(scene, tessera.RenderSettings())


def test_peak_is_the_frames_largest_value():
    scene = sphere_scene()
    w = tessera.ProgressiveRenderer()
    try:
        frame = w.wait(w.request(scene, tessera.RenderSettings(width=48, height=36, background=(0, 0, 0, 1))))
    finally:
        w.close()
    assert frame.peak == float(frame.color.max()) and frame.peak >= 1.0


def test_the_coarse_region_covers_the_border_where_the_size_does_not_divide():
    from tessera.progressive import _scaled_region
    w, h = preview_size(1001, 601, 8)
    x0, y0, x1, y1 = _scaled_region((3, 7, 1000, 600), 1001, 601, 8)
    # mapped back to full-resolution pixels, the coarse region holds the whole border
    assert x0 * 1001 / w <= 3 and y0 * 601 / h <= 7
    assert x1 * 1001 / w >= 1000 and y1 * 601 / h >= 600
    assert (x1, y1) == (w, h)
