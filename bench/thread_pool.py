"""Frame time with the kernels' thread pool (workers kept between frames)
against threads started per call (TESSERA_POOL=0), in one run.

    .venv/bin/python bench/thread_pool.py [--rounds N] [--threads T] [cases...]

Cases: "loop", one parallel loop alone (transform_vertices over 4096
vertices, the fewest that parallel_for splits), called many times: the cost
per call of its threads; "small", a 256x256 sphere of 360 triangles rendered
many times (the per-call cost shows in a frame); "sphere", the 9.8k-triangle
sphere at 1920x1080 of bench/llvmpipe.py. TESSERA_POOL is read when the
kernels load, so each mode renders in its own child process; the two modes'
children take turns, --rounds times (the first mode alternates), so both see
the same machine load. A child renders a warm-up, then its frames, and
reports their median wall time, the threads the kernels started per frame
(_kernels.pool_counts) and the threads its process has afterwards
(/proc/self/task). Printed: the median over the rounds of each mode and of
the rounds' pool/spawn ratios."""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
MODES = {"pool": "1", "spawn": "0"}
# case: (rings of the sphere, frame size, frames a child renders); "loop": (vertices, None, calls)
CASES = {"loop": (4096, None, 2000), "small": (10, (256, 256), 200), "sphere": (50, (1920, 1080), 15)}


def _loop_call(threads):
    """One call of transform_vertices over CASES["loop"][0] vertices: a render's parallel loop alone."""
    import numpy as np
    from tessera import _kernels
    n = CASES["loop"][0]
    positions, world, clip = np.zeros((n, 3), np.float32), np.empty((n, 3)), np.empty((n, 4))
    to_world, mvp = tuple(np.eye(4)[:3].ravel()), tuple(np.eye(4).ravel())
    threads = threads or len(os.sched_getaffinity(0))
    return lambda: _kernels.transform_vertices(positions, to_world, mvp, world, clip, threads), n


def _child(key, threads):
    sys.path.insert(0, HERE)
    import tessera
    from llvmpipe_bench.scenes import sphere_case
    rings, size, frames = CASES[key]
    if key == "loop":
        frame, triangles = _loop_call(threads)
    else:
        case = sphere_case(key=key, label=key, rings=rings, size=size)
        settings = case.settings(threads or None)
        triangles = case.triangles

        def frame():
            tessera.render(case.scene, settings)
    for _ in range(3):
        frame()
    before = tessera._kernels.pool_counts()
    seconds, cpu = [], []
    for _ in range(frames):
        t0, c0 = time.perf_counter(), time.process_time()
        frame()
        seconds.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    counts = tessera._kernels.pool_counts()
    print(json.dumps(dict(ms=1e3 * statistics.median(seconds), cpu_ms=1e3 * statistics.median(cpu),
                          triangles=triangles,
                          started_per_frame=(counts["threads_started"] - before["threads_started"]) / frames,
                          jobs_per_frame=(counts["jobs"] - before["jobs"]) / frames,
                          threads_alive=len(os.listdir("/proc/self/task")), pooled=counts["pooled"])))


def _run_child(key, mode, threads):
    cmd = [sys.executable, __file__, "--child", key, "--threads", str(threads)]
    env = {**os.environ, "TESSERA_POOL": MODES[mode], "OPENBLAS_NUM_THREADS": "1"}
    run = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    result = json.loads(run.stdout.strip().splitlines()[-1])
    assert result["pooled"] == (mode == "pool"), result
    return result


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("cases", nargs="*", default=list(CASES))
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--threads", type=int, default=0, help="threads per frame, 0 = all cores")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        return _child(a.child, a.threads)
    print(f"median over {a.rounds} rounds (each a child's median of its frames) of the wall and CPU time of a "
          f"frame, {a.threads or 'all'} threads per frame, {len(os.sched_getaffinity(0))} cpus")
    print(f"{'case':30} {'pool ms':>8} {'spawn ms':>8} {'pool/spawn':>10} {'cpu pool':>8} {'cpu spawn':>9}"
          "   jobs/frame; threads started per frame (pool, spawn); alive after (pool, spawn)")
    for key in a.cases:
        rounds = {mode: [] for mode in MODES}
        for r in range(a.rounds):
            for mode in (list(MODES) if r % 2 == 0 else list(MODES)[::-1]):
                rounds[mode].append(_run_child(key, mode, a.threads))

        def median(mode, name):
            return statistics.median(x[name] for x in rounds[mode])
        ratio = statistics.median(p["ms"] / s["ms"] for p, s in zip(rounds["pool"], rounds["spawn"]))
        alive = {mode: max(x["threads_alive"] for x in rounds[mode]) for mode in MODES}
        vertices, size, frames = CASES[key]
        label = (f"loop {vertices} vertices x{frames}" if size is None else
                 f"{key} {rounds['pool'][0]['triangles']} tris {size[0]}x{size[1]} x{frames}")
        print(f"{label:30} {median('pool', 'ms'):8.3f} {median('spawn', 'ms'):8.3f} {ratio:10.3f} "
              f"{median('pool', 'cpu_ms'):8.3f} {median('spawn', 'cpu_ms'):9.3f}   {median('pool', 'jobs_per_frame'):.0f}; "
              f"{median('pool', 'started_per_frame'):.1f}, {median('spawn', 'started_per_frame'):.1f}; "
              f"{alive['pool']}, {alive['spawn']}", flush=True)


if __name__ == "__main__":
    main()
