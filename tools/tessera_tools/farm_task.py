"""One chunk of a farm job (tessera_tools.farm) on a worker, and the rules its render child keeps.

bpy must run on the main thread of the process that imported it, and Dask runs a task on a
worker thread, so a task (``render_chunk``) renders its frames in a child process,
``python -m tessera_tools.render_frames ... --frames A-B --watch-parent``: the same command,
and so the same frames, as a local render. The thread waits on the child without blocking
the worker's event loop, so the worker's heartbeats go on for the length of a chunk.

What a chunk does so that nothing is lost or rendered twice:
- before it starts, it stops an earlier attempt's child of the same chunk still running on
  this host (its worker died, or its client went away), removes that attempt's temporary
  files, and skips the frames already done (``frame_done``: every file there and readable);
- while its child runs it watches the task: a task that Dask cancels (the client released
  it, or the worker is closing) stops its child (SIGTERM, then SIGKILL);
- the child stops itself, removing its temporary file, on SIGTERM or when its parent, the
  worker, dies (``stop_with_parent``);
- every attempt leaves a record (``attempts/<first>-<last>.<id>.json``: worker, host, child
  pid, frames to do and done, error) beside the job, and the child's output in ``.log``, its
  per-frame records in ``.frames.jsonl``.
This module never imports bpy.
"""
from __future__ import annotations

import glob
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
import zipfile

from .render_frames import frame_files

JOB_FOLDER = ".tessera-job"
# How long a child has to stop on SIGTERM (it finishes the Python step it is in) before SIGKILL.
STOP_GRACE_SECONDS = 20.0
POLL_SECONDS = 0.25


class ChunkCancelled(RuntimeError):
    """Dask cancelled the chunk's task while its child rendered (the child was stopped)."""


def job_folder(job: dict) -> str:
    return os.path.join(os.path.dirname(job["output"]), JOB_FOLDER, job["id"])


def frame_done(job: dict, frame: int) -> bool:
    """Every file of the frame exists and reads back (a sample's JSON parses, its .npz's index
    and EXR's header open; an image's header opens): a frame a killed render left is never
    taken for done. Files reach their names complete (renamed from a temporary name), so a
    header is enough; the check is against files that something else cut short."""
    files = frame_files(job["output"], frame, job["samples"])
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


def render_chunk(chunk: tuple, job: dict, workers_by_host=None, stop=None) -> dict:
    """A Dask task: render the chunk's frames not done yet in a child process. Raises
    RuntimeError when the child fails (Dask's retries run the chunk again) and
    ChunkCancelled when Dask cancels the task (or, outside Dask, ``stop`` is set).
    ``workers_by_host``: Dask's workers per host address, for the child's threads (the
    job's own, else this process's CPUs divided by the workers on its host)."""
    first, last = chunk
    worker, host, cancelled = _task_context(stop)
    threads = job["threads"] or max(1, cpus() // max(1, (workers_by_host or {}).get(host, 1)))
    attempt = os.path.join(job_folder(job), "attempts", f"{first:06d}-{last:06d}.{uuid.uuid4().hex[:8]}")
    stopped = stop_earlier_attempts(job, chunk)
    removed = [path for n in range(first, last + 1) for path in temporaries(job, n)]
    for path in removed:
        _remove_quietly(path)
    todo = [n for n in range(first, last + 1) if not frame_done(job, n)]
    record = {"chunk": [first, last], "worker": worker, "host": socket.gethostname(), "pid": os.getpid(),
              "threads": threads, "run": job.get("run"),
              "start": time.time(), "todo": todo, "skipped": sorted(set(range(first, last + 1)) - set(todo)),
              "stopped_earlier": stopped, "removed_temporaries": removed, "child": None,
              "frames": attempt + ".frames.jsonl"}
    write_json(attempt + ".json", record)
    with open(attempt + ".log", "ab") as log:
        for a, b in _runs(todo):
            argv = [sys.executable, "-m", "tessera_tools.render_frames", job["blend"], "-o", job["output"],
                    "--frames", f"{a}-{b}", "--threads", str(threads), "--watch-parent",
                    "--report-file", attempt + ".frames.jsonl", *job["render_args"]]
            env = dict(os.environ, TESSERA_LAUNCHED=repr(time.time()))
            child = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env)
            record["child"] = child.pid
            write_json(attempt + ".json", record)
            code = _wait(child, cancelled)
            if code is None:
                record["cancelled"] = time.time()
                write_json(attempt + ".json", record)
                raise ChunkCancelled(f"frames {a}-{b} on worker {worker}: the task was cancelled; its render stopped")
            if code != 0:
                record["error"] = _tail(attempt + ".log")
                write_json(attempt + ".json", record)
                raise RuntimeError(f"frames {a}-{b} on worker {worker}: the render exited with {code}: "
                                   f"{record['error'][-800:]}")
    record["end"] = time.time()
    write_json(attempt + ".json", record)
    return {"chunk": [first, last], "worker": worker, "rendered": todo, "skipped": record["skipped"]}


def _runs(frames) -> list:
    runs = []
    for n in frames:
        if runs and n == runs[-1][1] + 1:
            runs[-1][1] = n
        else:
            runs.append([n, n])
    return runs


def _task_context(stop=None):
    """(the worker's name, its host address, a function telling whether the task was
    cancelled); outside a Dask task: (None, None, whether ``stop`` is set)."""
    try:
        from distributed import get_worker  # noqa: PLC0415
        w = get_worker()
    except (ImportError, ValueError):
        return None, None, (stop.is_set if stop is not None else (lambda: False))
    key = w.get_current_task()

    def cancelled() -> bool:
        task = w.state.tasks.get(key)
        return task is None or task.state in ("cancelled", "released", "forgotten") or \
            w.status.name in ("closing", "closed", "failed")

    host = w.address.split("://", 1)[-1].rsplit(":", 1)[0]
    return w.name, host, cancelled


def cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _wait(child, cancelled):
    """The child's exit code, or None after stopping it because the task was cancelled."""
    while True:
        try:
            return child.wait(timeout=POLL_SECONDS)
        except subprocess.TimeoutExpired:
            if cancelled():
                stop_process(child.pid, child)
                return None


def stop_process(pid: int, child=None) -> None:
    """SIGTERM (the child removes its temporary file and exits), then SIGKILL after the grace."""
    try:
        os.kill(pid, signal.SIGTERM)
    except ProcessLookupError:
        return
    deadline = time.monotonic() + STOP_GRACE_SECONDS
    while time.monotonic() < deadline:
        if child is not None:
            if child.poll() is not None:
                return
        elif not _alive(pid):
            return
        time.sleep(0.05)
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        return
    if child is not None:
        child.wait()


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"   # a zombie has stopped
    except (OSError, IndexError):
        return False


def _renders_job(pid: int, job: dict) -> bool:
    """Whether process ``pid`` is a render child of this job (its command line names the job's output)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            argv = f.read().split(b"\0")
    except OSError:
        return False
    return b"tessera_tools.render_frames" in argv and os.fsencode(job["output"]) in argv


def stop_earlier_attempts(job: dict, chunk) -> list:
    """Stop the children of this chunk's unfinished earlier attempts still running on this host
    (an attempt whose worker died leaves its child to its watchdog, which takes up to a poll);
    the pids stopped."""
    stopped = []
    host = socket.gethostname()
    for rec in attempts(job).get(tuple(chunk), []):
        pid = rec.get("child")
        if rec.get("end") or rec.get("host") != host or not pid or pid == os.getpid():
            continue
        if _alive(pid) and _renders_job(pid, job):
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


def _tail(path: str, size: int = 4000) -> str:
    try:
        with open(path, "rb") as f:
            f.seek(max(0, os.path.getsize(path) - size))
            return f.read().decode(errors="replace")
    except OSError:
        return ""


def write_json(path: str, value) -> None:
    tmp = f"{path}.{uuid.uuid4().hex[:8]}.part"
    with open(tmp, "w") as f:
        json.dump(value, f)
    os.replace(tmp, path)


def _remove_quietly(path: str) -> None:
    try:
        os.remove(path)
    except OSError:
        pass


def stop_with_parent(poll: float = 0.5) -> None:
    """In a render child: SIGTERM raises KeyboardInterrupt in the main thread (the write in
    progress removes its temporary file, the process exits 130), and a watchdog thread sends
    SIGTERM when the parent process dies (the child is re-parented); if the main thread does
    not get back to Python within STOP_GRACE_SECONDS (a long C call), the process exits."""
    parent = os.getppid()

    def interrupt(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, interrupt)

    def watch():
        while os.getppid() == parent:
            time.sleep(poll)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(STOP_GRACE_SECONDS)
        os._exit(143)

    threading.Thread(target=watch, name="tessera-parent-watch", daemon=True).start()
