"""A frame range of a .blend over worker processes: ``tessera render FILE.blend --frames A-B
-o out/frame_####.png`` (images) or ``--passes ... -o out/frame_####.exr`` (data-set samples).

    python -m tessera_tools.farm FILE.blend --frames A-B -o PATTERN [--passes P]
        [--workers N | --scheduler tcp://HOST:PORT | --slurm-jobs N ...] [--chunk K]
        [render_frames' options]

Where the chunks run (tessera_tools.farm_cluster): one local worker, this process's own
children one after another (no scheduler is needed); N local workers, a Dask LocalCluster
of N one-thread processes; ``--scheduler``, an existing Dask cluster; ``--slurm-jobs``,
dask-jobqueue's SLURMCluster. A chunk of ``--chunk`` frames is one task
(tessera_tools.farm_task.render_chunk), rendered by the worker's render child
(tessera_tools.render_server), which opens the file once and is kept from chunk to chunk.

The job: a manifest (the .blend's SHA-256, Tessera's version, the settings, the frames) in
``OUT/.tessera-job/<id>/`` before the first task; frames already done are skipped, so the
same command again resumes (frames that other settings wrote are an error, or with
``--overwrite`` rendered again: frame_owners reads every job's records beside the output); Dask's retries (a chunk whose render failed) and its
rescheduling (a chunk whose worker died) run a chunk again, and each attempt leaves a
record, from which the report counts retries; at the end ``report.json`` (frames done,
skipped, rendered, retried, failed, missing, where the time went) and ``frames.jsonl``
(each frame's render report). This module never imports bpy.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import statistics
import sys
import time
import uuid

from tessera.cli import option_flags

from . import farm_cluster
from .farm_progress import Progress
from .farm_child import CannotStart
from .farm_task import JOB_FOLDER, attempts, frame_done, job_folder, plan_chunks, read_frame_records, write_json
from .pass_table import parse_passes
from .render_frames import build_parser as render_parser
from .render_frames import check_output, frame_files, parse_frames

# render_frames' options passed through to every chunk's child
PASSED = ("passes", "passes_only", "width", "height", "lighting", "shading", "aa", "aa_samples",
          "texture_filter", "exr_compression")
RETRIES = 2


def _file_hash(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def make_job(blend: str, frames, pattern: str, render_args: list, threads: int, chunk: int,
             samples: bool) -> dict:
    """The job's description, written as its manifest: what a re-run must match to share it."""
    from tessera import __version__  # noqa: PLC0415

    blend = os.path.abspath(blend)
    pattern = os.path.abspath(pattern)
    job = {"blend": blend, "blend_sha256": _file_hash(blend), "tessera": __version__, "frames": list(frames),
           "output": pattern, "samples": samples, "render_args": render_args, "threads": threads, "chunk": chunk}
    job["frames_key"] = frames_key(job)
    job["id"] = hashlib.sha256(json.dumps(job, sort_keys=True).encode()).hexdigest()[:16]
    return job


# What decides a frame's files: jobs that differ only in their range, threads or chunk share frames.
PIXEL_KEYS = ("blend", "blend_sha256", "tessera", "output", "samples", "render_args")


def frames_key(job: dict):
    """A digest of what decides the job's frames (PIXEL_KEYS); None for a manifest that lacks them."""
    if any(k not in job for k in PIXEL_KEYS):
        return None
    return hashlib.sha256(json.dumps({k: job[k] for k in PIXEL_KEYS}, sort_keys=True).encode()).hexdigest()[:16]


def frame_owners(job: dict) -> dict:
    """frame -> (frames_key, manifest) of the job that last wrote it into this output, from the
    per-frame records of every job whose manifest is beside it; a frame no job recorded is absent."""
    root = os.path.join(os.path.dirname(job["output"]), JOB_FOLDER)
    latest: dict = {}
    for name in sorted(os.listdir(root)) if os.path.isdir(root) else ():
        try:
            with open(os.path.join(root, name, "manifest.json")) as f:
                manifest = json.load(f)
        except (OSError, ValueError):
            continue
        if manifest.get("output") != job["output"]:
            continue
        key = frames_key(manifest)
        for rec in attempts(manifest).values():
            for attempt in rec:
                for frame in read_frame_records(attempt.get("frames", "")):
                    when = frame.get("time", attempt.get("start", 0.0))
                    if frame["frame"] not in latest or when >= latest[frame["frame"]][0]:
                        latest[frame["frame"]] = (when, key, manifest)
    return {n: (key, manifest) for n, (_, key, manifest) in latest.items()}


def _differences(ours: dict, theirs: dict) -> str:
    said = []
    if theirs.get("blend_sha256") != ours["blend_sha256"]:
        said.append("the .blend has changed" if theirs.get("blend") == ours["blend"] else
                    f"another .blend ({theirs.get('blend')})")
    if theirs.get("render_args") != ours["render_args"]:
        said.append(f"options {' '.join(theirs.get('render_args') or []) or '(none)'} instead of "
                    f"{' '.join(ours['render_args']) or '(none)'}")
    if theirs.get("tessera") != ours["tessera"]:
        said.append(f"Tessera {theirs.get('tessera')} instead of {ours['tessera']}")
    if theirs.get("samples") != ours["samples"]:
        said.append("data-set samples" if theirs.get("samples") else "images")
    return "; ".join(said) or "other settings"


def frames_to_redo(job: dict, existing, overwrite: bool) -> list:
    """Of ``existing`` (the range's frames whose files are there), those not this job's to keep:
    written by a job with other settings (or by no recorded job, with ``overwrite``). Without
    ``overwrite`` a frame of other settings is an error: resuming would keep it."""
    owners = frame_owners(job)
    foreign = [n for n in existing if n in owners and owners[n][0] != job["frames_key"]]
    if foreign and not overwrite:
        theirs = owners[foreign[0]][1]
        raise ValueError(
            f"-o {job['output']!r}: {len(foreign)} of these frames (first: {foreign[0]}) were rendered with other "
            f"settings ({_differences(job, theirs)}), and a resumed render would keep them; render to another "
            f"folder, or give --overwrite to render them again")
    unknown = [n for n in existing if n not in owners] if overwrite else []
    return sorted(foreign + unknown)


def write_manifest(job: dict, where: str) -> str:
    folder = job_folder(job)
    os.makedirs(os.path.join(folder, "attempts"), exist_ok=True)
    path = os.path.join(folder, "manifest.json")
    write_json(path, dict(job, started=time.time(), cluster=where))
    return path


def run_job(job: dict, existing, cluster, log=print) -> dict:
    """Submit the chunks not done (``existing``: the frames whose files are there, less those of
    ``job["redo"]``), follow them to the end (a progress line), and return the report."""
    frames = job["frames"]
    t0 = time.time()
    redo = set(job.get("redo", ()))           # sent with their chunks, not with every task's job
    # this run's attempts carry its id (not part of the job's identity)
    job = dict({k: v for k, v in job.items() if k != "redo"}, run=uuid.uuid4().hex)
    done_before = [n for n in existing if n not in redo]
    todo = sorted(set(frames) - set(done_before))
    chunks = plan_chunks(todo, job["chunk"])
    redos = [tuple(n for n in range(a, b + 1) if n in redo) for a, b in chunks]
    log(f"job {job['id']}: {len(frames)} frames, {len(done_before)} already done, {len(chunks)} chunks of at "
        f"most {job['chunk']} on {cluster.description}")
    if cluster.dashboard:
        log(f"dashboard: {cluster.dashboard}")
    progress = Progress(len(frames), len(done_before), stream=sys.stdout)
    pending = dict(zip(cluster.submit(chunks, redos, job, RETRIES), chunks))
    unseen = set(todo)   # frames of this run not yet seen written
    failed, interrupted = [], False
    try:
        while pending:
            for future in cluster.wait(list(pending), timeout=1.0):
                chunk = pending.pop(future)
                try:
                    future.result()
                except CannotStart as e:   # every chunk would fail so: the job ends
                    failed.append({"chunk": list(chunk), "error": str(e)[-2000:]})
                    progress.note(f"chunk {chunk[0]}-{chunk[1]} failed, the job ends: {str(e)[-600:]}")
                    cluster.release(future)
                    _stop(cluster, list(pending))
                    pending.clear()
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
        progress.note("interrupted: cancelling the chunks still running (their renders stop, nothing "
                      "half-written stays); the same command resumes")
        _stop(cluster, list(pending))
    progress.close()
    report = _report(job, frames, done_before, chunks, failed, t0, interrupted, cluster)
    log(f"job {job['id']}: {report['done']} of {len(frames)} frames done ({len(done_before)} skipped, "
        f"{report['rendered']} rendered), {len(report['retried_chunks'])} chunks retried, {len(failed)} failed"
        + (f", {len(report['missing'])} missing" if report["missing"] else "")
        + f", {report['seconds']} s, {report['frames_per_second']} frames/s")
    log(f"report: {os.path.join(job_folder(job), 'report.json')}")
    return report


def _stop(cluster, futures) -> None:
    """Cancel ``futures`` and wait for their renders to stop; a second Ctrl-C meanwhile is ignored."""
    kept = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        cluster.cancel(futures)
    finally:
        signal.signal(signal.SIGINT, kept)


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
    write_json(os.path.join(job_folder(job), "report.json"), report)
    with open(os.path.join(job_folder(job), "frames.jsonl"), "a") as f:
        for rec in sorted(records, key=lambda r: r["frame"]):
            f.write(json.dumps(rec) + "\n")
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
    """The render options every worker would refuse, refused here once (tessera.RenderSettings'
    rules)."""
    from tessera.scene import MSAA_COUNTS, SSAA_COUNTS  # noqa: PLC0415

    for name in ("width", "height"):
        value = getattr(args, name)
        if value is not None and not 1 <= value <= 65536:
            raise ValueError(f"--{name} {value}: must be between 1 and 65536")
    if args.threads is not None and args.threads < 0:
        raise ValueError(f"--threads {args.threads}: must be 0 (all cores) or more")
    mode, samples = args.aa, args.aa_samples
    if samples is not None:
        mode = mode or ("MSAA" if samples > 1 else "NONE")
        allowed = {"MSAA": MSAA_COUNTS, "SSAA": SSAA_COUNTS}.get(mode)
        if allowed is not None and samples not in allowed:
            raise ValueError(f"{mode} takes {', '.join(map(str, allowed))} samples, not {samples}")
        # TAA's count is the add-on's rule (it needs bpy): a worker's render child refuses it,
        # and the job ends at the first chunk (farm_child.CannotStart)


def build_parser() -> argparse.ArgumentParser:
    p = render_parser()
    p.prog = "tessera render --frames"
    farm_cluster.add_arguments(p)
    p.add_argument("--chunk", type=int, default=4, help="frames per task (default: %(default)s)")
    p.add_argument("--overwrite", action="store_true",
                   help="render again the range's frames that other settings (or no recorded job) wrote; "
                        "without it such frames are an error, since a resumed render would keep them")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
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
        where = farm_cluster.choose(args)
        threads = args.threads if args.threads is not None else where.threads_per_worker
        job = make_job(args.file, frames, args.output, option_flags(args, PASSED), threads, args.chunk,
                       samples=bool(names))
        plan_chunks(frames, args.chunk)
        existing = [n for n in frames if frame_done(job, n)]
        job["redo"] = frames_to_redo(job, existing, args.overwrite)     # not part of the job's identity
    except ValueError as e:
        print(f"tessera render: error: {e}", file=sys.stderr)
        return 2
    if args.slurm_print_script:
        print(farm_cluster.slurm_cluster(args).job_script())
        return 0
    args.slurm_log_directory = os.path.join(job_folder(job), "slurm")   # not slurm-N.out where this runs
    signal.signal(signal.SIGTERM, signal.default_int_handler)   # a kill is a Ctrl-C: tasks cancelled
    started = time.perf_counter()
    try:
        cluster = where.start()
        cluster.seconds = round(time.perf_counter() - started, 3)   # the report states the cluster's start-up
    except KeyboardInterrupt:
        return 130
    except (OSError, TimeoutError, ValueError) as e:
        print(f"tessera render: cannot reach the cluster ({where.description}): {e}", file=sys.stderr)
        return 1
    try:
        os.makedirs(os.path.dirname(job["output"]), exist_ok=True)
        write_manifest(job, where.description)
        report = run_job(job, existing, cluster)
    finally:
        cluster.close()
    if report["interrupted"]:
        return 130
    return 0 if not report["missing"] and not report["failed"] else 1


if __name__ == "__main__":
    sys.exit(main())
