"""A frame range of a .blend over worker processes: ``tessera render FILE.blend --frames A-B
-o out/frame_####.png`` (images) or ``--passes ... -o out/frame_####.exr`` (data-set samples).

    python -m tessera_farm FILE.blend --frames A-B -o PATTERN [--passes P]
        [--workers N | --scheduler tcp://HOST:PORT | --slurm-jobs N ...] [--chunk K]
        [render_frames' options]

Where the chunks run (tessera_farm.clusters): one local worker, this process's own
children one after another (no scheduler is needed); N local workers, a Dask LocalCluster
of N one-thread processes (at most one a core and as many as the memory holds:
tessera_farm.capacity); ``--scheduler``, an existing Dask cluster; ``--slurm-jobs``,
dask-jobqueue's SLURMCluster. A chunk of ``--chunk`` frames is one task
(tessera_farm.task.render_chunk), rendered by the worker's render child
(tessera_farm.render_server), which opens the file once and is kept from chunk to chunk.

The job: a manifest (the .blend's SHA-256, Tessera's version, the settings, the frames) in
``OUT/.tessera-job/<id>/`` before the first task; frames already done are skipped, so the
same command again resumes (tessera_farm.resume: a frame whose files no longer match
its record, or whose textures, libraries or caches changed, is rendered again; frames that
other settings wrote are an error, or with ``--overwrite`` rendered again); Dask's retries
(a chunk whose render failed) and its rescheduling (a chunk whose worker died) run a chunk
again, and each attempt leaves a record, from which the report counts retries; at the end
``report.json`` (frames done, skipped, rendered, retried, failed, missing, where the time
went) and ``frames.jsonl`` (each frame's render report). A full disk ends the job with an
error naming the file. The first Ctrl-C (or SIGTERM) stops every render child at once and
waits for them, so the report counts the frames on disk; any later one is ignored. This
module never imports bpy.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import hashlib
import json
import os
import signal
import statistics
import sys
import time
import uuid

from tessera.cli import option_flags
from tessera.post import DiskFull, no_room
from tessera_tools.frame_records import sha256_file
from tessera_tools.pass_table import parse_passes
from tessera_tools.render_frames import build_parser as render_parser
from tessera_tools.render_frames import check_output, frame_files, parse_frames

from . import capacity, clusters
from .child import CannotStart
from .progress import Progress
from .resume import check_frames, frames_key
from .task import ChunkCancelled, attempts, frame_done, job_folder, plan_chunks, read_frame_records, write_json

# render_frames' options passed through to every chunk's child
PASSED = ("passes", "passes_only", "width", "height", "lighting", "shading", "aa", "aa_samples",
          "texture_filter", "exr_compression")
RETRIES = 2


def make_job(blend: str, frames, pattern: str, render_args: list, threads: int, chunk: int,
             samples: bool) -> dict:
    """The job's description, written as its manifest: what a re-run must match to share it."""
    from tessera import __version__  # noqa: PLC0415

    blend = os.path.abspath(blend)
    pattern = os.path.abspath(pattern)
    job = {"blend": blend, "blend_sha256": sha256_file(blend), "tessera": __version__, "frames": list(frames),
           "output": pattern, "samples": samples, "render_args": render_args, "threads": threads, "chunk": chunk}
    job["frames_key"] = frames_key(job)
    job["id"] = hashlib.sha256(json.dumps(job, sort_keys=True).encode()).hexdigest()[:16]
    return job


def write_manifest(job: dict, where: str) -> str:
    folder = job_folder(job)
    os.makedirs(os.path.join(folder, "attempts"), exist_ok=True)
    path = os.path.join(folder, "manifest.json")
    write_json(path, dict(job, started=time.time(), cluster=where))
    return path


class Interrupts:
    """The signal handler of SIGINT and SIGTERM: the first raises KeyboardInterrupt (the job
    stops its renders and writes its report), any later one is ignored, so that the clean-up
    is never cut short. ``seen`` is checked in the job's loop too."""

    def __init__(self):
        self.seen = False
        self.kept: dict = {}

    def __call__(self, signum, frame):
        if not self.seen:
            self.seen = True
            raise KeyboardInterrupt(f"signal {signum}")

    def install(self):
        # SIGTERM too: a kill is a Ctrl-C, the renders stop
        self.kept = {signum: signal.signal(signum, self) for signum in (signal.SIGINT, signal.SIGTERM)}
        return self

    def finish(self) -> None:
        """The job is over: after an interrupt, later signals stay ignored to the end of the
        process (Python puts the default handlers back while it shuts down, and a Ctrl-C then
        would kill it by SIGINT); else the handlers from before are back."""
        for signum, kept in self.kept.items():
            signal.signal(signum, signal.SIG_IGN if self.seen else kept)


def run_job(job: dict, existing, cluster, log=print, interrupts=None) -> dict:
    """Submit the chunks not done (``existing``: the frames whose files are there, less those of
    ``job["redo"]``), follow them to the end (a progress line), and return the report."""
    frames = job["frames"]
    t0 = time.time()
    redo = set(job.get("redo", ()))           # sent with their chunks, not with every task's job
    # this run's attempts carry its id (not part of the job's identity)
    job = dict({k: v for k, v in job.items() if k != "redo"}, run=job.get("run") or uuid.uuid4().hex)
    done_before = [n for n in existing if n not in redo]
    todo = sorted(set(frames) - set(done_before))
    chunks = plan_chunks(todo, job["chunk"])
    redos = [tuple(n for n in range(a, b + 1) if n in redo) for a, b in chunks]
    log(f"job {job['id']}: {len(frames)} frames, {len(done_before)} already done, {len(chunks)} chunks of at "
        f"most {job['chunk']} on {cluster.description}")
    if cluster.dashboard:
        log(f"dashboard: {cluster.dashboard}")
    progress = Progress(len(frames), len(done_before), stream=sys.stdout)
    pending: dict = {}
    unseen = set(todo)   # frames of this run not yet seen written
    failed, interrupted = [], False
    try:
        pending = dict(zip(cluster.submit(chunks, redos, job, RETRIES), chunks))
        while pending:
            if interrupts is not None and interrupts.seen:
                raise KeyboardInterrupt     # the signal's exception was swallowed in a library's wait
            for future in cluster.wait(list(pending), timeout=1.0):
                chunk = pending.pop(future)
                try:
                    future.result()
                except (concurrent.futures.CancelledError, ChunkCancelled):
                    pass     # stopped because the job ends: its frames are counted as missing, not failed
                except (CannotStart, DiskFull) as e:   # every chunk would fail so: the job ends
                    failed.append({"chunk": list(chunk), "error": str(e)[-2000:]})
                    progress.note(f"chunk {chunk[0]}-{chunk[1]} failed, the job ends: {str(e)[-600:]}")
                    cluster.release(future)
                    ending, pending = list(pending), {}
                    _stop(cluster, ending, job)
                    break
                except Exception as e:   # noqa: BLE001 - a chunk's failure is reported, the others go on
                    failed.append({"chunk": list(chunk), "error": f"{type(e).__name__}: {e}"[-2000:]})
                    progress.note(f"chunk {chunk[0]}-{chunk[1]} failed: {type(e).__name__}: {str(e)[-300:]}")
                # at once: a finished chunk whose result the scheduler still holds on a worker is run
                # again when that worker dies (it would only find its frames done, but costs a start)
                cluster.release(future)
            unseen -= {n for n in unseen if _written(job, n)}
            progress.update(len(frames) - len(unseen))
    except KeyboardInterrupt:
        interrupted = True
        progress.note("interrupted: stopping the renders (a frame being written is removed); the same "
                      "command resumes")
        _stop(cluster, list(pending), job)
    progress.close()
    report = _report(job, frames, done_before, chunks, failed, t0, interrupted, cluster)
    log(f"job {job['id']}: {report['done']} of {len(frames)} frames done ({len(done_before)} skipped, "
        f"{report['rendered']} rendered), {len(report['retried_chunks'])} chunks retried, {len(failed)} failed"
        + (f", {len(report['missing'])} missing" if report["missing"] else "")
        + f", {report['seconds']} s, {report['frames_per_second']} frames/s")
    if "not_written" in report:
        log(f"report not written: {report['not_written']}")
    else:
        log(f"report: {os.path.join(job_folder(job), 'report.json')}")
    return report


def _stop(cluster, futures, job) -> None:
    """Cancel ``futures`` and stop the job's render children, waiting until they have: the
    frames on disk are then final for the report."""
    cluster.cancel(futures)
    cluster.stop_renders(job)


def _written(job: dict, frame: int) -> bool:
    # the frame's last file to be renamed into place (a sample's JSON) is there
    return os.path.exists(frame_files(job["output"], frame, job["samples"])[-1])


def _report(job, frames, done_before, chunks, failed, t0, interrupted, cluster) -> dict:
    # this run's attempts (an earlier run's are in the folder too), and the frames their children wrote
    mine = {c: [r for r in recs if r.get("run") == job["run"]] for c, recs in attempts(job).items()}
    retried = sorted(f"{a}-{b}" for a, b in chunks if len(mine.get((a, b), [])) > 1)
    records = [frame for c in chunks for rec in mine.get(c, []) for frame in read_frame_records(rec["frames"])]
    missing = [n for n in frames if not frame_done(job, n)]
    rendered = len(frames) - len(missing) - len(done_before)
    seconds = time.time() - t0
    report = {"job": job["id"], "frames": len(frames), "done": len(frames) - len(missing),
              "skipped": len(done_before), "rendered": rendered, "retried_chunks": retried,
              "attempts": {f"{a}-{b}": len(mine.get((a, b), [])) for a, b in chunks},
              "renders_per_frame": _renders_per_frame(records),
              "failed": failed, "missing": missing, "interrupted": interrupted, "seconds": round(seconds, 2),
              "frames_per_second": round(rendered / seconds, 3) if seconds > 0 else None,
              "render_processes": len({(r.get("host"), r["pid"]) for r in records}),
              "cluster_start_seconds": getattr(cluster, "seconds", None),
              "median_seconds": _medians(records),
              "peak_rss_mib_per_render_process": max((r.get("peak_rss_mib", 0) for r in records), default=None)}
    jsonl = os.path.join(job_folder(job), "frames.jsonl")
    try:
        write_json(os.path.join(job_folder(job), "report.json"), report)
        with open(jsonl, "a") as f:
            for rec in sorted(records, key=lambda r: r["frame"]):
                f.write(json.dumps(rec) + "\n")
    except OSError as e:     # a full disk: the summary is still printed
        report["not_written"] = str(no_room(jsonl, e) or e)
    return report


def _renders_per_frame(records) -> dict:
    """How many times each frame of this run was rendered to the end (its files written and
    its record kept): 1 each when nothing was rendered twice."""
    counts: dict = {}
    for r in records:
        counts[r["frame"]] = counts.get(r["frame"], 0) + 1
    return {str(n): counts[n] for n in sorted(counts)}


def _medians(records) -> dict:
    """Median seconds a frame spent in each step, and the start-up and file open of a process."""
    out = {}
    steps = sorted({k for r in records for k in r.get("times", {})})
    for step in steps:
        out[step] = round(statistics.median(r["times"][step] for r in records if step in r.get("times", {})), 4)
    if records:
        out["frame"] = round(statistics.median(r["seconds"] for r in records), 4)
    for step in ("startup", "add-on register", "file open"):
        values = [r["process"][step] for r in records if r.get("process", {}).get(step) is not None]
        if values:
            out[f"process {step}"] = round(statistics.median(values), 4)
    return out


# the first bytes of a .blend: plain, gzip- or zstd-compressed
BLEND_MAGIC = (b"BLENDER", b"\x1f\x8b", b"\x28\xb5\x2f\xfd")


def check_blend(path: str) -> None:
    """ValueError unless ``path`` is a file that starts as a .blend does (checked here, without
    Blender, so that a wrong file fails once, not in every worker)."""
    if not os.path.isfile(path):
        raise ValueError(f"{path!r}: no such file")
    with open(path, "rb") as f:
        head = f.read(8)
    if not head.startswith(BLEND_MAGIC):
        raise ValueError(f"{path!r}: not a .blend file (it does not start as one)")


def check_settings(args) -> None:
    """The render options every worker would refuse, refused here once: Blender's size bounds
    (tessera.cli's), then tessera.RenderSettings' own validation of the rest."""
    import tessera  # noqa: PLC0415
    from tessera.cli import check_blend_size  # noqa: PLC0415

    check_blend_size(args)
    options = {name: getattr(args, name) for name in ("width", "height", "threads") if getattr(args, name) is not None}
    mode = args.aa or ("MSAA" if (args.aa_samples or 1) > 1 else "NONE")
    # TAA's count is the add-on's rule (it needs bpy): a worker's render child refuses it,
    # and the job ends at the first chunk (child.CannotStart)
    if args.aa_samples is not None and mode != "TAA":
        options.update(aa=mode, aa_samples=args.aa_samples)
    try:
        tessera.RenderSettings(**options)
    except ValueError as e:
        raise ValueError(str(e).removeprefix("render settings: ")) from None


def build_parser() -> argparse.ArgumentParser:
    p = render_parser()
    p.prog = "tessera render --frames"
    clusters.add_arguments(p)
    p.add_argument("--chunk", type=int, default=4, help="frames per task (default: %(default)s)")
    p.add_argument("--overwrite", action="store_true",
                   help="render again the range's frames that other settings (or no recorded job) wrote; "
                        "without it such frames are an error, since a resumed render would keep them")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    interrupts = Interrupts().install()    # from here on: a Ctrl-C at any point is exit 130, once
    try:
        return _main(args, interrupts)
    except KeyboardInterrupt:
        print("tessera render: interrupted", file=sys.stderr)
        return 130
    finally:
        interrupts.finish()


def _main(args, interrupts) -> int:
    try:
        names = parse_passes(args.passes) if args.passes else ()
        if args.passes_only and not names:
            raise ValueError("--passes-only: name the passes too (--passes depth,normal,...)")
        if args.frames is None:
            raise ValueError("--frames A-B: the range to render")
        frames = parse_frames(args.frames)
        check_output(args.output, frames, samples=bool(names))
        check_blend(args.file)
        if args.frame is not None:
            raise ValueError("give --frames or --frame, not both")
        if args.report_file is not None:
            raise ValueError("--report-file: the farm writes every frame's record to OUT/.tessera-job/<job>/frames.jsonl")
        check_settings(args)
        where = clusters.choose(args)
        plan_chunks(frames, args.chunk)

        def job_on(where):
            threads = args.threads if args.threads is not None else where.threads_per_worker
            return make_job(args.file, frames, args.output, option_flags(args, PASSED), threads, args.chunk,
                            samples=bool(names))

        job = job_on(where)
        existing, redo = check_frames(job, frames, args.overwrite)
    except ValueError as e:
        print(f"tessera render: error: {e}", file=sys.stderr)
        return 2
    if args.slurm_print_script:
        print(clusters.slurm_cluster(args).job_script())
        return 0
    try:
        if where.local_workers > 1:
            fitted = capacity.fit(where.local_workers, job,
                                  lambda text: print(f"tessera render: warning: {text}", file=sys.stderr))
            if fitted != where.local_workers:
                where = clusters.local(fitted)
                job = job_on(where)
        job["redo"], job["run"] = redo, uuid.uuid4().hex     # neither is part of the job's identity
        args.slurm_log_directory = os.path.join(job_folder(job), "slurm")   # not slurm-N.out where this runs
        return _run(job, existing, where, interrupts)
    except CannotStart as e:
        print(f"tessera render: {e}", file=sys.stderr)
        return 1
    except DiskFull as e:
        print(f"tessera render: error: {e}", file=sys.stderr)
        return 1


def _run(job, existing, where, interrupts) -> int:
    started = time.perf_counter()
    try:
        cluster = where.start()
        cluster.seconds = round(time.perf_counter() - started, 3)   # the report states the cluster's start-up
    except (OSError, TimeoutError, ValueError) as e:
        what = "cannot start the cluster" if where.starts else "cannot reach the cluster"
        print(f"tessera render: {what} ({where.description}): {e}", file=sys.stderr)
        return 1
    report = None
    try:
        os.makedirs(os.path.dirname(job["output"]), exist_ok=True)
        write_manifest(job, where.description)
        report = run_job(job, existing, cluster, interrupts=interrupts)
    except KeyboardInterrupt:   # outside run_job's loop (its report is written after the loop)
        print("tessera render: interrupted", file=sys.stderr)
        _stop(cluster, [], dict(job))
    finally:
        try:
            cluster.close()
        except KeyboardInterrupt:   # the first signal came during the close: later ones are ignored
            cluster.close()
    if report is None or report["interrupted"] or interrupts.seen:
        return 130
    return 0 if not report["missing"] and not report["failed"] else 1


if __name__ == "__main__":
    sys.exit(main())
