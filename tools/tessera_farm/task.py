"""One chunk of a farm job (tessera_farm.job) on a worker, and the rules its render child keeps.

bpy must run on the main thread of the process that imported it, and Dask runs a task on a
worker thread, so a task (``render_chunk``) has its frames rendered by a child process,
``python -m tessera_farm.render_server``: the .blend opened once with the job's settings,
kept from chunk to chunk of the job (``RenderServer``), so a worker pays Blender's start-up
once; a frame it renders is the same as a one-process render of it (render_frames'
FrameRenderer renders every frame on its own). The task's thread waits on the child without
blocking the worker's event loop, so the worker's heartbeats go on for the length of a chunk.

What a chunk does so that nothing is lost or rendered twice:
- before it starts, it stops an earlier, unfinished attempt's child of the same chunk still
  running on this host (its worker was thought dead), removes the chunk's temporary files,
  and skips the frames already done (``frame_done``: every file there and readable);
- while its child renders it watches the task: a task that Dask cancels (the client released
  it, or the worker is closing) stops its child (SIGTERM, then SIGKILL);
- the child stops itself, removing the temporary file of the frame it writes, on SIGTERM or
  when its parent, the worker, dies (``stop_with_parent``);
- every attempt leaves a record (``attempts/<first>-<last>.<id>.json``: worker, host, child
  pid and log, frames to do and done, error, cancel) beside the job, and the child's
  per-frame records in ``.frames.jsonl``; the child's output is in ``children/``.
This module never imports bpy.
"""
from __future__ import annotations

import glob
import json
import os
import socket
import time
import uuid
import zipfile

from tessera.post import DiskFull, _remove_quietly, no_room

from tessera_tools.frame_records import same_state
from tessera_tools.render_frames import frame_files

from .child import RenderServer, alive, stop_process

JOB_FOLDER = ".tessera-job"


class ChunkCancelled(Exception):
    """Dask cancelled the chunk's task while its child rendered (the child was stopped)."""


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


def job_folder(job: dict) -> str:
    return os.path.join(os.path.dirname(job["output"]), JOB_FOLDER, job["id"])


def frame_done(job: dict, frame: int, record=None, hashed=None) -> bool:
    """Every file of the frame exists and is as the frame's record (``record``, its
    ``digests``) says: the size and modification time it was written with, or the same
    SHA-256 (``hashed``: frame_records.same_state's digests of this run). Without a record,
    every file reads back (a sample's JSON parses, its .npz's index and EXR's header open; an
    image's header opens). Files reach their names checked and whole, so a frame a killed
    render left is never taken for done; the checks are against files changed since."""
    files = frame_files(job["output"], frame, job["samples"])
    digests = (record or {}).get("digests") or {}
    if all(path in digests for path in files):
        return all(digests[path] is not None and same_state(path, digests[path], {} if hashed is None else hashed)
                   for path in files)
    try:
        for path in files:
            if path.endswith(".json"):
                with open(path) as f:
                    json.load(f)
            elif path.endswith(".npz"):
                import numpy as np  # noqa: PLC0415
                with np.load(path) as arrays:
                    if not arrays.files:
                        return False
            elif not _image_opens(path):
                return False
        return True
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        return False


def _image_opens(path: str) -> bool:
    import OpenImageIO as oiio  # noqa: PLC0415

    if not os.path.isfile(path):
        return False
    inp = oiio.ImageInput.open(path)
    if inp is None:
        oiio.geterror()
        return False
    try:
        spec = inp.spec()
        return spec.width > 0 and spec.height > 0
    finally:
        inp.close()


def temporaries(job: dict, frame: int) -> list:
    """Temporary files of the frame's files (tessera.post's ``.<name>.tessera-<hex><ext>``)."""
    found = []
    for path in frame_files(job["output"], frame, job["samples"]):
        folder, name = os.path.split(path)
        found += glob.glob(os.path.join(glob.escape(folder), "." + glob.escape(name) + ".tessera-*"))
    return found


def render_chunk(chunk: tuple, redo, job: dict, workers_by_host=None, stop=None) -> dict:
    """A Dask task: render the chunk's frames not done yet in a child process, and those of
    ``redo`` (files another job's settings wrote: ``--overwrite``) unless this run has
    rendered them already. Raises RuntimeError when the child fails (Dask's retries run the
    chunk again) and ChunkCancelled when Dask cancels the task (or, outside Dask, ``stop`` is
    set). ``workers_by_host``: Dask's worker threads per host address, for the child's
    threads (the job's own, else this process's CPUs divided by the worker threads on its host)."""
    first, last = chunk
    worker, host, cancelled = _task_context(stop)
    threads = job["threads"] if job["threads"] is not None else \
        max(1, cpus() // max(1, (workers_by_host or {}).get(host, 1)))
    attempt = os.path.join(job_folder(job), "attempts", f"{first:06d}-{last:06d}.{uuid.uuid4().hex[:8]}")
    stopped = stop_earlier_attempts(job, chunk)
    removed = [path for n in range(first, last + 1) for path in temporaries(job, n)]
    for path in removed:
        _remove_quietly(path)
    redo = set(redo) - rendered_in_run(job, chunk)
    todo = [n for n in range(first, last + 1) if n in redo or not frame_done(job, n)]
    record = {"chunk": [first, last], "worker": worker, "host": socket.gethostname(), "pid": os.getpid(),
              "threads": threads, "run": job.get("run"),
              "start": time.time(), "todo": todo, "skipped": sorted(set(range(first, last + 1)) - set(todo)),
              "stopped_earlier": stopped, "removed_temporaries": removed, "child": None,
              "frames": attempt + ".frames.jsonl"}
    write_json(attempt + ".json", record)
    for a, b in plan_chunks(todo, max(1, len(todo))):
        server = RenderServer.for_job(job, threads, cancelled, os.path.join(job_folder(job), "children"))
        if server is None:
            return _cancelled(record, attempt, a, b, worker, cancelled())
        record["child"], record["child_log"] = server.pid, server.log_path
        write_json(attempt + ".json", record)
        reply = server.request(f"{a}-{b}", attempt + ".frames.jsonl", cancelled)
        if reply is None:
            return _cancelled(record, attempt, a, b, worker, cancelled())
        if "error" in reply:
            record["error"] = reply["error"]
            if reply.get("disk_full"):      # the record would not fit either; every chunk would fail so
                raise DiskFull(reply["error"])
            write_json(attempt + ".json", record)
            raise RuntimeError(f"frames {a}-{b} on worker {worker}: {reply['error'][-800:]}")
    record["end"] = time.time()
    write_json(attempt + ".json", record)
    return {"chunk": [first, last], "worker": worker, "rendered": todo, "skipped": record["skipped"]}


def _cancelled(record, attempt, a, b, worker, why):
    record["cancelled"] = time.time()
    write_json(attempt + ".json", record)
    if why == "closing":     # the worker is going away (a SLURM job's time limit): run it elsewhere
        from distributed import Reschedule  # noqa: PLC0415
        raise Reschedule()
    raise ChunkCancelled(f"frames {a}-{b} on worker {worker}: the task was cancelled; its render stopped")


def _task_context(stop=None):
    """(the worker's name, its host address, a function telling why the task should stop:
    None, "cancelled" or "closing"); outside a Dask task: (None, None, "cancelled" once
    ``stop`` is set)."""
    try:
        from distributed import get_worker  # noqa: PLC0415
        w = get_worker()
    except (ImportError, ValueError):
        return None, None, lambda: "cancelled" if stop is not None and stop.is_set() else None
    key = w.get_current_task()

    def stopped():
        if w.status.name in ("closing", "closing_gracefully", "closed", "failed"):
            return "closing"
        task = w.state.tasks.get(key)
        return "cancelled" if task is None or task.state in ("cancelled", "released", "forgotten") else None

    host = w.address.split("://", 1)[-1].rsplit(":", 1)[0]
    return w.name, host, stopped


def cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _renders_job(pid: int, job: dict) -> bool:
    """Whether process ``pid`` is a render child of this job (its command line names the job's output)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            argv = f.read().split(b"\0")
    except OSError:
        return False
    return b"tessera_farm.render_server" in argv and os.fsencode(job["output"]) in argv


def stop_earlier_attempts(job: dict, chunk) -> list:
    """Stop the children of this chunk's unfinished earlier attempts still running on this host
    (an attempt whose worker died leaves its child to its watchdog, which takes up to a poll);
    the pids stopped."""
    stopped = []
    host = socket.gethostname()
    for rec in attempts(job).get(tuple(chunk), []):
        pid = rec.get("child")
        if any(rec.get(k) for k in ("end", "error", "cancelled")) or rec.get("host") != host or not pid:
            continue
        if any(server.pid == pid for server in RenderServer.by_thread.values()):
            continue    # a child of this worker: the earlier attempt was this worker's
        if alive(pid) and _renders_job(pid, job):
            stop_process(pid)
            stopped.append(pid)
    return stopped


def attempts(job: dict) -> dict:
    """(first, last) -> the attempt records of that chunk, oldest first."""
    folder = os.path.join(job_folder(job), "attempts")
    out: dict = {}
    for name in sorted(os.listdir(folder)) if os.path.isdir(folder) else ():
        if name.endswith(".json"):
            try:
                with open(os.path.join(folder, name)) as f:
                    rec = json.load(f)
            except (OSError, ValueError):
                continue
            out.setdefault(tuple(rec["chunk"]), []).append(rec)
    for recs in out.values():
        recs.sort(key=lambda r: r["start"])
    return out


def rendered_in_run(job: dict, chunk) -> set:
    """The frames of ``chunk`` that this run's earlier attempts rendered to the end."""
    return {r["frame"] for rec in attempts(job).get(tuple(chunk), []) if rec.get("run") == job.get("run")
            for r in read_frame_records(rec["frames"])}


def read_frame_records(path: str) -> list:
    """The per-frame JSON lines a render child wrote (render_frames --report-file)."""
    out = []
    try:
        with open(path) as f:
            for line in f:
                try:
                    out.append(json.loads(line))
                except ValueError:
                    continue     # a line cut short by a stopped child
    except OSError:
        pass
    return out


def write_json(path: str, value) -> None:
    """``value`` as ``path``, renamed into place whole; DiskFull when it does not fit."""
    tmp = f"{path}.{uuid.uuid4().hex[:8]}.part"
    try:
        with open(tmp, "w") as f:
            json.dump(value, f)
        os.replace(tmp, path)
    except OSError as e:
        _remove_quietly(tmp)
        raise no_room(path, e) or e from None
