"""The kernels' thread pool (core/kernels/pool.c): workers kept between frames,
shared by concurrent callers, absent in a forked child, switched off by
TESSERA_POOL=0; none of it changes a bit of the image."""
import json
import os
import subprocess
import sys
import threading
import time
import warnings

import numpy as np
import pytest

import tessera
from tessera import _kernels
from tessera import limits as L
from tessera.demo import demo_scene, demo_settings

PASSES = ("depth", "normal", "uv")


def frame_arrays(frame):
    return [frame.color] + [getattr(frame, name) for name in PASSES]


def assert_same_frame(a, b):
    for name, x, y in zip(("color",) + PASSES, frame_arrays(a), frame_arrays(b)):
        assert np.array_equal(x, y), name


def small_render(threads, **settings):
    return tessera.render(demo_scene(96, 64), demo_settings(96, 64, threads=threads, passes=PASSES, **settings))


def run_python(code, **env):
    """Runs code in a fresh interpreter (its own pool, read from its own environment); its last stdout line."""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env={**os.environ, **env})
    assert done.returncode == 0, done.stderr
    return done.stdout.strip().splitlines()[-1]


def test_pool_limits_are_exported():
    assert L.POOL_MAX_WORKERS == L.MAX_THREADS - 1
    assert _kernels.pool_counts()["pooled"] == (os.environ.get("TESSERA_POOL") != "0")


def test_workers_are_kept_between_frames():
    small_render(2)
    before = _kernels.pool_counts()
    for _ in range(3):
        small_render(2)
    after = _kernels.pool_counts()
    if before["pooled"]:
        assert after["threads_started"] == before["threads_started"]
        assert after["workers"] >= 1
    else:
        assert after["threads_started"] > before["threads_started"]


SPAWN_VS_POOL = """
import json, numpy as np, tessera
from tessera import _kernels
from tessera.demo import demo_scene, demo_settings
scene = demo_scene(96, 64)
started = []
for _ in range(3):
    before = _kernels.pool_counts()["threads_started"]
    frame = tessera.render(scene, demo_settings(96, 64, threads=2, passes=("depth",)))
    started.append(_kernels.pool_counts()["threads_started"] - before)
np.save({path!r}, np.concatenate([frame.color.ravel(), frame.depth.ravel()]))
counters = {{k: v for k, v in frame.report.counters.items() if not k.endswith("cpu_ms")}}
threads = frame.report.plan.facts("threads")
print(json.dumps(dict(pooled=_kernels.pool_counts()["pooled"], started=started, counters=counters, threads=threads)))
"""


def test_tessera_pool_0_starts_threads_per_call_and_renders_the_same_bits(tmp_path):
    pooled = json.loads(run_python(SPAWN_VS_POOL.format(path=str(tmp_path / "pool.npy")), TESSERA_POOL="1"))
    spawned = json.loads(run_python(SPAWN_VS_POOL.format(path=str(tmp_path / "spawn.npy")), TESSERA_POOL="0"))
    # pooled: one worker, started in the first frame and never again; per call: every frame starts threads
    assert pooled["pooled"] and pooled["started"] == [1, 0, 0]
    assert not spawned["pooled"] and all(n >= 1 for n in spawned["started"])
    assert pooled["threads"]["pooled"] and pooled["threads"]["workers"] == 1       # kept between frames
    assert not spawned["threads"]["pooled"]                                          # started per call
    assert pooled["counters"] == spawned["counters"]
    assert np.array_equal(np.load(tmp_path / "pool.npy"), np.load(tmp_path / "spawn.npy"))


GROWTH = """
import numpy as np
from tessera import _kernels
n = 20000            # items enough for every thread count below (parallel_for keeps under 4096 on one)
world, clip = np.empty((n, 3)), np.empty((n, 4))
workers = []
for threads in (3, 2, 5, 1, 64, 1000):
    _kernels.transform_vertices(np.zeros((n, 3), np.float32), tuple(np.eye(4)[:3].ravel()),
                                tuple(np.eye(4).ravel()), world, clip, threads)
    workers.append(_kernels.pool_counts()["workers"])
print(workers, _kernels.pool_counts()["threads_started"])
"""


def test_the_pool_grows_to_the_most_threads_asked_for_and_never_past_max_threads():
    """A job of T threads wakes T - 1 workers (the caller is the T-th); more than
    MAX_THREADS asked for run on MAX_THREADS."""
    workers, started = run_python(GROWTH, TESSERA_POOL="1").rsplit(" ", 1)
    top = L.POOL_MAX_WORKERS
    assert workers == str([2, 2, 4, 4, top, top])
    assert int(started) == top


def test_three_python_threads_rendering_at_once_match_serial_renders():
    """render() releases the GIL in the kernels: three Python threads share the
    pool (each job's caller works on its own when the workers are busy)."""
    jobs = [(demo_scene(160, 96), demo_settings(160, 96, threads=2, passes=PASSES)),
            (demo_scene(128, 128), demo_settings(128, 128, threads=3, aa="MSAA", aa_samples=4, passes=PASSES)),
            (demo_scene(200, 72), demo_settings(200, 72, threads=2, lighting="UNLIT", passes=PASSES))]
    serial = [tessera.render(scene, settings) for scene, settings in jobs]
    results = [[] for _ in jobs]
    errors = []
    start = threading.Barrier(len(jobs))

    def render(i):
        try:
            start.wait()
            for _ in range(4):
                results[i].append(tessera.render(*jobs[i]))
        except BaseException as e:   # reported below: a thread's exception is otherwise lost
            errors.append(e)

    threads = [threading.Thread(target=render, args=(i,)) for i in range(len(jobs))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    assert not any(t.is_alive() for t in threads), "a render thread is stuck"
    assert not errors, errors
    for reference, frames in zip(serial, results):
        assert len(frames) == 4
        for frame in frames:
            assert_same_frame(frame, reference)
            assert frame.report.counters["shades"] == reference.report.counters["shades"]
    assert _kernels.pool_counts()["workers"] <= L.POOL_MAX_WORKERS


def wait_for_child(pid, seconds=120):
    """The child's exit code; a child that hangs (a lock held across the fork) is killed and fails the test."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        time.sleep(0.02)
    os.kill(pid, 9)
    os.waitpid(pid, 0)
    pytest.fail("the forked child hung")


# the child's exit codes
CHILD_SAME, CHILD_DIFFERENT, CHILD_POOL_NOT_EMPTY, CHILD_RAISED = 0, 3, 4, 5


def fork_and_render(reference, threads):
    """Forks; the child checks that it starts with no pool worker, renders, and
    exits with CHILD_SAME if its image is the parent's bit for bit."""
    with warnings.catch_warnings():
        # Python 3.12+ warns that a multi-threaded process forks: what this test is about
        warnings.simplefilter("ignore", DeprecationWarning)
        pid = os.fork()
    if pid == 0:
        code = CHILD_RAISED
        try:
            if _kernels.pool_counts()["workers"] != 0:
                code = CHILD_POOL_NOT_EMPTY
            else:
                frame = small_render(threads)
                same = all(np.array_equal(x, y) for x, y in zip(frame_arrays(frame), frame_arrays(reference)))
                grew = (_kernels.pool_counts()["workers"] > 0) == _kernels.pool_counts()["pooled"]
                code = CHILD_SAME if same and grew else CHILD_DIFFERENT
        finally:
            os._exit(code)
    return wait_for_child(pid)


def test_a_forked_child_starts_with_an_empty_pool_and_renders_the_same_bits():
    reference = small_render(3)
    assert (_kernels.pool_counts()["workers"] > 0) == _kernels.pool_counts()["pooled"]
    assert fork_and_render(reference, threads=3) == CHILD_SAME
    assert_same_frame(small_render(3), reference)      # the parent's pool still works


def test_fork_while_another_thread_renders():
    """Forks while a second Python thread renders frame after frame (it spends
    most of its time in the kernels, its job queued in the pool, the pool's
    and the scratch list's locks taken and released): every child renders
    the parent's image."""
    reference = small_render(2)
    stop = threading.Event()
    rendered = []

    def keep_rendering():
        while not stop.is_set():
            rendered.append(small_render(2))

    worker = threading.Thread(target=keep_rendering)
    worker.start()
    try:
        while not rendered:
            time.sleep(0.001)
        codes = []
        for i in range(8):
            time.sleep(0.003 * i)          # fork at different points of the other thread's frame
            codes.append(fork_and_render(reference, threads=2))
    finally:
        stop.set()
        worker.join(timeout=300)
    assert codes == [CHILD_SAME] * 8
    for frame in rendered:
        assert_same_frame(frame, reference)
