"""A farm worker's render child, seen from both sides: the worker keeps one per task thread
(``RenderServer``: started, asked for chunks, stopped), and the child keeps the rules of
stopping (``stop_with_parent``). The child is ``python -m tessera_farm.render_server``; it
talks on its stdin (requests) and a pipe of its own (replies), since stdout carries
Blender's messages. This module never imports bpy.
"""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid

# How long a child has to stop on SIGTERM (it finishes the Python step it is in) before SIGKILL.
STOP_GRACE_SECONDS = 20.0
POLL_SECONDS = 0.25


class CannotStart(RuntimeError):
    """The render child could not open the file with the job's settings: every chunk would
    fail the same way, so the job ends (farm.run_job)."""


class RenderServer:
    """A task thread's render child (tessera_farm.render_server), kept from chunk to chunk of
    one job: one per thread of this process (a Dask worker runs a task a thread). A child that
    fails, is stopped or belongs to another job (or thread count) is replaced."""
    by_thread: dict = {}

    def __init__(self, job: dict, threads: int, folder: str):
        self.key = (job["id"], threads)
        os.makedirs(folder, exist_ok=True)
        self.log_path = os.path.join(folder, f"{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:6]}.log")
        read_end, write_end = os.pipe()
        argv = [sys.executable, "-m", "tessera_farm.render_server", job["blend"], "-o", job["output"],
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
    def for_job(cls, job, threads, stopped, folder):
        """This thread's running child for the job, or a new one once it has opened the file (its
        output goes to a log in ``folder``); None if the task was stopped meanwhile. CannotStart
        if a new child cannot open the file."""
        if job.get("run") in STOPPED_RUNS:
            return None
        server = cls.current()
        if server is not None and (server.key != (job["id"], threads) or server.child.poll() is not None):
            server.close()
            server = None
        if server is None:
            server = cls(job, threads, folder)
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


# Runs whose renders were stopped (an interrupted job): no task of theirs starts a child again.
STOPPED_RUNS: set = set()


def stop_render_children(job_id: str, run: str) -> int:
    """Stop this process's render children of job ``job_id`` at once (SIGTERM to all of them,
    then waiting for all: each removes the file it was writing) and start none for ``run``
    again; how many there were. Called in each worker (Client.run) when the job is interrupted,
    so that the frames on disk are final before the job's report counts them."""
    STOPPED_RUNS.add(run)
    servers = [server for server in list(RenderServer.by_thread.values()) if server.key[0] == job_id]
    for server in servers:
        try:
            os.kill(server.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + STOP_GRACE_SECONDS
    for server in servers:
        try:
            server.child.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            stop_process(server.pid, server.child)
    return len(servers)


def close_render_children() -> int:
    """End this process's render children (at a job's end: the farm's own, and each Dask
    worker's through Client.run); how many there were."""
    servers = list(RenderServer.by_thread.values())
    for server in servers:
        server.close()
    return len(servers)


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
        elif not alive(pid):
            return
        time.sleep(0.05)
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        return
    if child is not None:
        child.wait()


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"   # a zombie has stopped
    except (OSError, IndexError):
        return False


def _tail(path: str, size: int = 4000) -> str:
    try:
        with open(path, "rb") as f:
            f.seek(max(0, os.path.getsize(path) - size))
            return f.read().decode(errors="replace")
    except OSError:
        return ""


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
