"""One chunk of a farm job (tessera_tools.farm) on a worker, and the rules its render child keeps.

bpy must run on the main thread of the process that imported it, and Dask runs a task on a
worker thread, so a task (``render_chunk``) has its frames rendered by a child process,
``python -m tessera_tools.render_server``: the .blend opened once with the job's settings,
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


class ChunkCancelled(Exception):
    """Dask cancelled the chunk's task while its child rendered (the child was stopped)."""


class CannotStart(RuntimeError):
    """The render child could not open the file with the job's settings: every chunk would
    fail the same way, so the job ends (farm.run_job)."""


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
    ``workers_by_host``: Dask's worker threads per host address, for the child's threads (the
    job's own, else this process's CPUs divided by the worker threads on its host)."""
    first, last = chunk
    worker, host, cancelled = _task_context(stop)
    threads = job["threads"] if job["threads"] is not None else \
        max(1, cpus() // max(1, (workers_by_host or {}).get(host, 1)))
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
    for a, b in _runs(todo):
        server = RenderServer.for_job(job, threads, cancelled)
        if server is None:
            return _cancelled(record, attempt, a, b, worker, cancelled())
        record["child"], record["child_log"] = server.pid, server.log_path
        write_json(attempt + ".json", record)
        reply = server.request(f"{a}-{b}", attempt + ".frames.jsonl", cancelled)
        if reply is None:
            return _cancelled(record, attempt, a, b, worker, cancelled())
        if "error" in reply:
            record["error"] = reply["error"]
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


class RenderServer:
    """A task thread's render child (tessera_tools.render_server), kept from chunk to chunk of
    one job: one per thread of this process (a Dask worker runs a task a thread). A child that
    fails, is stopped or belongs to another job (or thread count) is replaced."""
    by_thread: dict = {}

    def __init__(self, job: dict, threads: int):
        self.key = (job["id"], threads)
        folder = os.path.join(job_folder(job), "children")
        os.makedirs(folder, exist_ok=True)
        self.log_path = os.path.join(folder, f"{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:6]}.log")
        read_end, write_end = os.pipe()
        argv = [sys.executable, "-m", "tessera_tools.render_server", job["blend"], "-o", job["output"],
                "--threads", str(threads), "--reply-fd", str(write_end), *job["render_args"]]
        env = dict(os.environ, TESSERA_LAUNCHED=repr(time.time()))
        with open(self.log_path, "ab") as log:
            # a session of its own: a Ctrl-C at the terminal reaches the farm, which stops the
            # child itself (one signal, so its clean-up is never cut short)
            self.child = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=log, stderr=subprocess.STDOUT,
                                          pass_fds=(write_end,), env=env, start_new_session=True)
        os.close(write_end)
        self.replies, self.pending = read_end, b""
        self.pid = self.child.pid

    @classmethod
    def current(cls):
        return cls.by_thread.get(threading.get_ident())

    @classmethod
    def for_job(cls, job, threads, stopped):
        """This thread's running child for the job, or a new one once it has opened the file;
        None if the task was stopped meanwhile. CannotStart if a new child cannot open the file."""
        server = cls.current()
        if server is not None and (server.key != (job["id"], threads) or server.child.poll() is not None):
            server.close()
            server = None
        if server is None:
            server = cls(job, threads)
            cls.by_thread[threading.get_ident()] = server
            try:
                ready = server._reply(stopped)
            except RuntimeError as e:
                raise CannotStart(f"the render child cannot start: {e}") from None
            if ready is None:
                return None
            if "error" in ready:
                server.close()
                raise CannotStart(f"the render child cannot start: {ready['error']}")
        return server

    def request(self, frames: str, report_file: str, stopped):
        """Render ``frames``; the child's reply, or None after stopping it because the task stopped."""
        try:
            self.child.stdin.write((json.dumps({"frames": frames, "report_file": report_file}) + "\n").encode())
            self.child.stdin.flush()
        except OSError:
            pass    # it died: _reply says how
        return self._reply(stopped)

    def _reply(self, stopped):
        import select  # noqa: PLC0415

        while b"\n" not in self.pending:
            readable, _, _ = select.select([self.replies], [], [], POLL_SECONDS)
            if readable:
                block = os.read(self.replies, 65536)
                if block:
                    self.pending += block
                    continue
                code = self.child.wait()
                self.close()
                raise RuntimeError(f"the render child exited with {code}: {_tail(self.log_path)[-1500:]}")
            if stopped():
                self.close(stop=True)
                return None
        line, self.pending = self.pending.split(b"\n", 1)
        return json.loads(line)

    def close(self, stop: bool = False) -> None:
        """End the child: stopped at once (``stop``), else by closing its input (it exits)."""
        for thread, server in list(RenderServer.by_thread.items()):
            if server is self:
                del RenderServer.by_thread[thread]
        if stop:
            stop_process(self.child.pid, self.child)
        else:
            try:
                self.child.stdin.close()
                self.child.wait(timeout=STOP_GRACE_SECONDS)
            except (OSError, subprocess.TimeoutExpired):
                stop_process(self.child.pid, self.child)
        try:
            os.close(self.replies)
        except OSError:
            pass


def close_render_children() -> int:
    """End this process's render children (at a job's end: the farm's own, and each Dask
    worker's through Client.run); how many there were."""
    servers = list(RenderServer.by_thread.values())
    for server in servers:
        server.close()
    return len(servers)


def _runs(frames) -> list:
    runs = []
    for n in frames:
        if runs and n == runs[-1][1] + 1:
            runs[-1][1] = n
        else:
            runs.append([n, n])
    return runs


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
    return b"tessera_tools.render_server" in argv and os.fsencode(job["output"]) in argv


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


STOPPING = threading.Event()


def stop_with_parent(poll: float = 0.5) -> None:
    """In a render child: the first SIGTERM or SIGINT raises KeyboardInterrupt in the main
    thread (the write in progress removes its temporary file) and sets STOPPING, which the
    child checks after a render that the engine ended on it (the engine reports the interrupt
    as a failed render); later signals are ignored, so a clean-up is never interrupted. A
    watchdog thread sends SIGTERM when the parent process dies (the child is re-parented); if
    the main thread is not back in Python within STOP_GRACE_SECONDS (a long C call), it exits."""
    parent = os.getppid()

    def interrupt(signum, frame):
        if STOPPING.is_set():
            return
        STOPPING.set()
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, interrupt)
    signal.signal(signal.SIGINT, interrupt)

    def watch():
        while os.getppid() == parent:
            time.sleep(poll)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(STOP_GRACE_SECONDS)
        os._exit(143)

    threading.Thread(target=watch, name="tessera-parent-watch", daemon=True).start()
