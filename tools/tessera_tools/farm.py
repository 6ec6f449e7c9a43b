"""A frame range over Dask distributed workers: ``tessera render FILE.blend --passes ...
--frames A-B -o out/frame_####.exr --workers N`` (a local cluster) or ``--scheduler
tcp://HOST:PORT`` (an existing one).

    python -m tessera_tools.farm FILE.blend --passes P --frames A-B -o PATTERN
        [--workers N | --scheduler ADDRESS] [--chunk K] [render_frames' options]

bpy must run on the main thread of the process that imported it, and Dask runs a task on
a worker thread, so a task (``render_chunk``) renders its chunk of frames in a child
process, ``python -m tessera_tools.render_frames ... --frames A-B``: the same command,
and so the same frames, as a local render. A blocking ``async def`` task would stop the
worker's heartbeats for the length of a chunk; a thread waiting on a child does not.

Nothing is lost or rendered twice: each frame's files appear complete or not at all
(render_frames writes a temporary name, then renames); a frame whose three files exist
and read back is skipped, by the client when it plans and by the task when it starts (Dask
may run a chunk again after the worker that finished it died), so a re-run resumes; a
task whose child fails raises and Dask's retries run the rest again; a worker that dies
has its chunks moved to the others. Every attempt at a chunk leaves a record under
``OUT/.tessera-job/<job>/attempts/``, from which the report counts retries exactly.
This module never imports bpy.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
import uuid

from .pass_table import parse_passes
from .render_frames import build_parser as render_parser
from .render_frames import check_output, frame_path, parse_frames

JOB_FOLDER = ".tessera-job"
# render_frames' options passed through to every chunk's child
PASSED = ("passes", "passes_only", "width", "height", "lighting", "shading", "aa", "aa_samples",
          "texture_filter", "exr_compression")


def plan_chunks(frames, chunk: int) -> list:
    """Runs of at most ``chunk`` consecutive frames: [(first, last), ...]."""
    if chunk < 1:
        raise ValueError(f"--chunk {chunk}: must be at least 1")
    runs, frames = [], sorted(frames)
    for n in frames:
        if runs and n == runs[-1][1] + 1 and n - runs[-1][0] < chunk:
            runs[-1][1] = n
        else:
            runs.append([n, n])
    return [tuple(r) for r in runs]


def frame_done(pattern: str, frame: int) -> bool:
    """The frame's EXR, .npz and JSON exist and read back (the JSON parses, the .npz's index
    and the EXR's header open): a frame a killed render left is never taken for done."""
    stem = frame_path(pattern, frame)[:-4]
    try:
        with open(stem + ".json") as f:
            json.load(f)
        import numpy as np  # noqa: PLC0415
        with np.load(stem + ".npz") as arrays:
            if not arrays.files:
                return False
        import OpenImageIO as oiio  # noqa: PLC0415
        inp = oiio.ImageInput.open(stem + ".exr")
        if inp is None:
            return False
        inp.close()
        return True
    except (OSError, ValueError):
        return False


def _file_hash(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def make_job(blend: str, frames, pattern: str, render_args: list, threads: int, chunk: int) -> dict:
    """The job's description, written as its manifest: what a re-run must match to share it."""
    from tessera import __version__  # noqa: PLC0415

    blend = os.path.abspath(blend)
    pattern = os.path.abspath(pattern)
    job = {"blend": blend, "blend_sha256": _file_hash(blend), "tessera": __version__, "frames": list(frames),
           "output": pattern, "render_args": render_args, "threads": threads, "chunk": chunk}
    job["id"] = hashlib.sha256(json.dumps(job, sort_keys=True).encode()).hexdigest()[:16]
    return job


def job_folder(job: dict) -> str:
    return os.path.join(os.path.dirname(job["output"]), JOB_FOLDER, job["id"])


def write_manifest(job: dict) -> str:
    folder = job_folder(job)
    os.makedirs(os.path.join(folder, "attempts"), exist_ok=True)
    path = os.path.join(folder, "manifest.json")
    tmp = f"{path}.{uuid.uuid4().hex[:8]}.tmp"
    with open(tmp, "w") as f:
        json.dump(dict(job, started=time.time()), f, indent=1)
    os.replace(tmp, path)
    return path


def render_chunk(chunk: tuple, job: dict) -> dict:
    """A Dask task: render the chunk's frames not done yet in a child process; the attempt's
    record beside the job. Raises RuntimeError (Dask retries it) when the child fails."""
    first, last = chunk
    todo = [n for n in range(first, last + 1) if not frame_done(job["output"], n)]
    try:
        from distributed import get_worker  # noqa: PLC0415
        worker = get_worker().name
    except (ImportError, ValueError):
        worker = None
    record = {"chunk": [first, last], "worker": worker, "pid": os.getpid(), "start": time.time(),
              "todo": todo, "skipped": sorted(set(range(first, last + 1)) - set(todo))}
    attempt = os.path.join(job_folder(job), "attempts", f"{first:06d}-{last:06d}.{uuid.uuid4().hex[:8]}.json")
    _write_json(attempt, record)
    for a, b in plan_chunks(todo, len(todo) or 1):
        argv = [sys.executable, "-m", "tessera_tools.render_frames", job["blend"], "-o", job["output"],
                "--frames", f"{a}-{b}", "--threads", str(job["threads"]), *job["render_args"]]
        done = subprocess.run(argv, capture_output=True, text=True)
        if done.returncode != 0:
            record["error"] = done.stderr[-2000:]
            _write_json(attempt, record)
            raise RuntimeError(f"frames {a}-{b} on worker {worker}: exit {done.returncode}: {done.stderr[-800:]}")
    record["end"] = time.time()
    _write_json(attempt, record)
    return {"chunk": [first, last], "worker": worker, "rendered": todo, "skipped": record["skipped"]}


def _write_json(path: str, value) -> None:
    tmp = f"{path}.tmp"
    with open(tmp, "w") as f:
        json.dump(value, f)
    os.replace(tmp, path)


def attempts(job: dict) -> dict:
    """(first, last) -> the attempt records of that chunk, oldest first."""
    folder = os.path.join(job_folder(job), "attempts")
    out: dict = {}
    for name in sorted(os.listdir(folder)) if os.path.isdir(folder) else ():
        if name.endswith(".json"):
            with open(os.path.join(folder, name)) as f:
                rec = json.load(f)
            out.setdefault(tuple(rec["chunk"]), []).append(rec)
    for recs in out.values():
        recs.sort(key=lambda r: r["start"])
    return out


def default_workers() -> int:
    """Two cores a worker (bpy's process and Tessera's threads), at least one."""
    return max(1, (os.cpu_count() or 1) // 2)


def connect(workers: int | None, scheduler: str | None):
    """A Client on an existing scheduler, or on a local cluster of ``workers`` processes of one
    thread each (spawned, not forked)."""
    import dask  # noqa: PLC0415
    from distributed import Client, LocalCluster  # noqa: PLC0415

    # one chunk at a time per worker thread, the rest kept on the scheduler: a chunk queued
    # on a worker that dies would count as a failure it never started
    dask.config.set({"distributed.scheduler.worker-saturation": 1.0})
    if scheduler:
        return Client(scheduler, timeout="30s")
    cluster = LocalCluster(n_workers=workers, processes=True, threads_per_worker=1, dashboard_address=":0")
    return Client(cluster)


def run_job(job: dict, client, log=print) -> dict:
    """Submit the chunks not done, follow them to the end, and return the report."""
    from distributed import as_completed  # noqa: PLC0415

    frames = job["frames"]
    done_before = [n for n in frames if frame_done(job["output"], n)]
    todo = [n for n in frames if n not in set(done_before)]
    chunks = plan_chunks(todo, job["chunk"])
    log(f"job {job['id']}: {len(frames)} frames, {len(done_before)} already done, {len(chunks)} chunks of at most "
        f"{job['chunk']}; dashboard {client.dashboard_link}")
    keys = [f"tessera-{job['id']}-{a:06d}-{b:06d}" for a, b in chunks]
    futures = client.map(render_chunk, chunks, job=job, key=keys, pure=False, retries=2) if chunks else []
    t0, rendered, failed = time.time(), 0, []
    for future in as_completed(futures):
        try:
            result = future.result()
        except Exception as e:   # noqa: BLE001 - a chunk's failure is reported, the others go on
            failed.append(f"{future.key}: {e}")
            log(f"  failed: {future.key}: {e}")
        else:
            rendered += len(result["rendered"])
            rate = rendered / max(time.time() - t0, 1e-9)
            left = len(todo) - rendered
            log(f"  {len(done_before) + rendered}/{len(frames)} frames, {rate:.2f} frames/s, "
                f"ETA {left / rate if rate else float('inf'):.0f} s (chunk {result['chunk'][0]}-{result['chunk'][1]} "
                f"on {result['worker']})")
        future.release()
    records = attempts(job)
    retried = sorted(f"{a}-{b}" for (a, b), recs in records.items() if len(recs) > 1 and (a, b) in set(chunks))
    missing = [n for n in frames if not frame_done(job["output"], n)]
    report = {"frames": len(frames), "skipped": len(done_before), "rendered": rendered, "retried_chunks": retried,
              "failed": failed, "missing": missing, "seconds": round(time.time() - t0, 2)}
    _write_json(os.path.join(job_folder(job), "report.json"), report)
    log(f"job {job['id']}: {len(frames) - len(missing)} of {len(frames)} frames done ({len(done_before)} skipped, "
        f"{rendered} rendered), {len(retried)} chunks retried, {len(failed)} failed, {report['seconds']} s")
    return report


def build_parser() -> argparse.ArgumentParser:
    p = render_parser()
    p.prog = "tessera render (on Dask)"
    p.add_argument("--workers", type=int, help=f"local worker processes (default: cores / 2 = {default_workers()})")
    p.add_argument("--scheduler", help="an existing Dask scheduler, tcp://HOST:PORT (instead of local workers)")
    p.add_argument("--chunk", type=int, default=4, help="frames per task (default: %(default)s)")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        parse_passes(args.passes)
        if args.frames is None:
            raise ValueError("--frames A-B: the range to spread over the workers")
        frames = parse_frames(args.frames)
        check_output(args.output, frames)
        if not os.path.isfile(args.file):
            raise ValueError(f"{args.file!r}: no such file")
        if args.workers is not None and args.scheduler:
            raise ValueError("give --workers or --scheduler, not both")
        if args.workers is not None and args.workers < 1:
            raise ValueError(f"--workers {args.workers}: must be at least 1")
        workers = args.workers or default_workers()
        threads = args.threads or max(1, (os.cpu_count() or 1) // workers)
        render_args = []
        for name in PASSED:
            value = getattr(args, name)
            if value is None or value is False:
                continue
            flag = "--" + name.replace("_", "-")
            render_args += [flag] if value is True else [flag, str(value)]
        job = make_job(args.file, frames, args.output, render_args, threads, args.chunk)
        plan_chunks(frames, args.chunk)
    except ValueError as e:
        print(f"tessera render: error: {e}", file=sys.stderr)
        return 2
    os.makedirs(os.path.dirname(job["output"]), exist_ok=True)
    write_manifest(job)
    client = connect(workers, args.scheduler)
    try:
        report = run_job(job, client)
    finally:
        client.close()
        if not args.scheduler and client.cluster is not None:
            client.cluster.close()
    return 0 if not report["missing"] and not report["failed"] else 1


if __name__ == "__main__":
    sys.exit(main())
