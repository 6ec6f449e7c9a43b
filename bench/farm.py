"""Frame ranges: frames per second of one plain ``bpy.ops.render.render(animation=True)``
process and of ``tessera render FILE.blend --frames`` (tessera_farm) on one and two
local workers and on one worker of a running Dask cluster, on the same animation, with
where a frame's time goes.

    .venv/bin/python bench/farm.py [--runs 3] [--frames 1-24] [--width 1280] [--height 720]
        [--aa-samples 4] [--chunk 4] [--blend sample_blends/turntable.blend]

Every configuration renders the same frames to PNG (Blender's writer, the same settings)
with the engine TESSERA, each run into an empty folder (nothing skipped), the
configurations interleaved so that all see the same load; the figures are medians over
``--runs``. Frames per second: frames / wall clock from the command's launch to its exit
(start-up and the file's opening included, as a user waits for them). Where a frame's
time goes (seconds, medians over frames):

- cluster start: the farm's LocalCluster (or its connection to the running one), once;
- startup: interpreter start, bpy's import and the add-on's registration, per render
  process (the plain run has one; the farm one per worker, kept from chunk to chunk);
- file open: ``open_mainfile`` of the .blend, per render process;
- frame change: ``scene.frame_set`` (plain: from a frame's file write to the next frame's
  render_pre handler, Blender's own frame step);
- export, core render, result write: the engine's own phases (tessera_addon.timings);
- blender: the rest of the render operator (depsgraph, set-up) and Blender's PNG write;
- file write: the farm's rename into place (plain: none).
- peak MiB: peak RSS of a render process.

``1 Dask worker`` is a LocalCluster of one worker started by this script before the runs
and reached with ``--scheduler``: the cost of Dask itself, without a cluster's start-up.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TURNTABLE = os.path.join(REPO, "sample_blends", "turntable.blend")
STEPS = ("cluster start", "startup", "file open", "frame change", "export", "core render", "result write", "blender", "file write")


# ------------------------------------------------------------------ the plain process

def plain(blend, first, last, width, height, aa_samples, out, record_path) -> None:
    """``bpy.ops.render.render(animation=True)`` as a headless script would run it; the
    handlers stamp each frame (perf_counter) and copy the engine's phases."""
    import bpy  # noqa: PLC0415

    from tessera_addon import timings  # noqa: PLC0415
    from tessera_addon.session import ensure_registered  # noqa: PLC0415

    ensure_registered()
    ready = time.time()
    bpy.ops.wm.open_mainfile(filepath=blend, load_ui=False)
    opened = time.time()
    scene = bpy.context.scene
    r = scene.render
    r.engine = "TESSERA"
    r.resolution_x, r.resolution_y, r.resolution_percentage = width, height, 100
    scene.tessera.aa, scene.tessera.aa_samples = ("MSAA", aa_samples) if aa_samples > 1 else ("NONE", 1)
    r.image_settings.file_format, r.image_settings.color_mode = "PNG", "RGBA"
    r.filepath = os.path.join(out, "f_####")
    scene.frame_start, scene.frame_end = first, last
    frames = []

    def pre(scene, *_):
        frames.append({"frame": scene.frame_current, "pre": time.perf_counter()})

    def post(scene, *_):
        frames[-1]["post"] = time.perf_counter()
        frames[-1]["phases"] = {name: sum(t.phases.get(name, 0.0) for t in timings.LAST) for name in timings.PHASES}
        frames[-1]["engine"] = sum(t.seconds for t in timings.LAST)

    def write(scene, *_):
        frames[-1]["write"] = time.perf_counter()

    bpy.app.handlers.render_pre.append(pre)
    bpy.app.handlers.render_post.append(post)
    bpy.app.handlers.render_write.append(write)
    bpy.ops.render.render(animation=True)
    launched = float(os.environ["TESSERA_LAUNCHED"])
    with open(record_path, "w") as f:
        json.dump({"startup": ready - launched, "file open": opened - ready, "frames": frames,
                   "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}, f)
    sys.stdout.flush()
    os._exit(0)   # bpy 4.2's exit crash (tessera_tools.common.exit_process); 5.3 exits cleanly too


def plain_steps(record) -> dict:
    frames = [f for f in record["frames"] if "write" in f]
    out = {"startup": record["startup"], "file open": record["file open"]}
    out["frame change"] = _median([b["pre"] - a["write"] for a, b in zip(frames, frames[1:])])
    for name in ("export", "core render", "result write"):
        out[name] = _median([f["phases"].get(name, 0.0) for f in frames])
    out["blender"] = _median([(f["write"] - f["pre"]) - f["engine"] for f in frames])
    out["file write"] = 0.0
    return out


def _median(values):
    return statistics.median(values) if values else float("nan")


# ------------------------------------------------------------------ the measurements

def run(config, args, address, tmp) -> dict:
    out = tempfile.mkdtemp(prefix="run-", dir=tmp)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", TESSERA_LAUNCHED=repr(time.time()))
    look = ["--width", str(args.width), "--height", str(args.height), "--aa-samples", str(args.aa_samples)]
    if config == "plain":
        record_path = os.path.join(tmp, "plain.json")
        argv = [sys.executable, os.path.abspath(__file__), "--plain", args.blend, str(args.first), str(args.last),
                *look[1::2], out, record_path]
    else:
        where = {"1 local worker": ["--workers", "1"], "2 local workers": ["--workers", "2"],
                 "1 Dask worker": ["--scheduler", address]}[config]
        argv = [sys.executable, "-m", "tessera_farm", args.blend, "--frames", f"{args.first}-{args.last}",
                "--chunk", str(args.chunk), *where, *look, "-o", os.path.join(out, "f_####.png")]
    start = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=REPO)
    wall = time.perf_counter() - start
    frames = args.last - args.first + 1
    written = len([n for n in os.listdir(out) if n.endswith(".png") and not n.startswith(".")])
    if done.returncode != 0 or written != frames:
        raise RuntimeError(f"{config}: exit {done.returncode}, {written} of {frames} frames\n"
                           f"{done.stdout[-2000:]}\n{done.stderr[-3000:]}")
    if config == "plain":
        with open(record_path) as f:
            record = json.load(f)
        steps, peak, processes = plain_steps(record), record["peak_rss_mib"], 1
    else:
        (job,) = os.listdir(os.path.join(out, ".tessera-job"))
        with open(os.path.join(out, ".tessera-job", job, "report.json")) as f:
            report = json.load(f)
        med = report["median_seconds"]
        steps = {"startup": med.get("process startup", float("nan")), "file open": med.get("process file open"),
                 **{s: med.get(s, 0.0) for s in STEPS[3:]}}
        peak, processes = report["peak_rss_mib_per_render_process"], report["render_processes"]
        steps["cluster start"] = report["cluster_start_seconds"] or 0.0
    steps.setdefault("cluster start", 0.0)
    return {"fps": frames / wall, "wall": wall, "steps": steps, "peak": peak, "processes": processes}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--frames", default="1-24")
    p.add_argument("--width", type=int, default=1280)
    p.add_argument("--height", type=int, default=720)
    p.add_argument("--aa-samples", type=int, default=4)
    p.add_argument("--chunk", type=int, default=4)
    p.add_argument("--blend", default=TURNTABLE)
    p.add_argument("--configs", default="plain,1 local worker,2 local workers,1 Dask worker")
    p.add_argument("--plain", nargs=8, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.plain:
        blend, first, last, w, h, aa, out, record = args.plain
        plain(blend, int(first), int(last), int(w), int(h), int(aa), out, record)
        return 0
    args.first, args.last = (int(x) for x in args.frames.split("-"))
    configs = [c.strip() for c in args.configs.split(",") if c.strip()]
    from distributed import Client, LocalCluster  # noqa: PLC0415

    import dask  # noqa: PLC0415
    dask.config.set({"distributed.scheduler.worker-saturation": 1.0})
    cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=40) if "1 Dask worker" in configs else None
    results = {c: [] for c in configs}
    started = time.time()
    try:
        with tempfile.TemporaryDirectory(prefix="tessera-bench-farm-") as tmp:
            for _ in range(args.runs):
                for config in configs:          # interleaved: every configuration sees the same load
                    results[config].append(run(config, args, cluster.scheduler_address if cluster else None, tmp))
    finally:
        if cluster is not None:
            Client(cluster).close()
            cluster.close()
    frames = args.last - args.first + 1
    print(f"{os.path.relpath(args.blend, REPO)}, frames {args.frames} ({frames}), {args.width}x{args.height}, "
          f"MSAA {args.aa_samples}, PNG, chunk {args.chunk}; {os.cpu_count()} cores; medians of {args.runs} runs "
          f"({time.time() - started:.0f} s in all, load average {os.getloadavg()[0]:.2f} at the end)")
    base = statistics.median(r["fps"] for r in results["plain"]) if "plain" in results else None
    head = f"{'configuration':<18} {'frames/s':>8} {'x plain':>7} {'wall s':>7} {'procs':>5} {'peak MiB':>8}  " + \
           "  ".join(f"{s:>12}" for s in STEPS)
    print(head)
    for config, rs in results.items():
        fps = statistics.median(r["fps"] for r in rs)
        steps = {s: statistics.median(r["steps"][s] for r in rs) for s in STEPS}
        ratio = f"{fps / base:7.2f}" if base else f"{'-':>7}"
        print(f"{config:<18} {fps:8.2f} {ratio} {statistics.median(r['wall'] for r in rs):7.2f} "
              f"{rs[0]['processes']:5d} {statistics.median(r['peak'] for r in rs):8.0f}  "
              + "  ".join(f"{steps[s]:12.4f}" for s in STEPS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
