"""A rendered frame's record, as render_frames writes it to ``--report-file`` (a JSON line
each) and the farm collects it in ``frames.jsonl``: where the frame's wall-clock time went,
core's render report, the process's peak memory, with a process's first frame its start-up,
and the state of the files it wrote (``digests``) and read (``inputs``: frame_inputs), each
a file_state, which a resumed job checks with same_state. Needs bpy only for the engine's
timings (frame_times).
"""
from __future__ import annotations

import hashlib
import os
import socket
import time


def sha256_file(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _listing(path: str) -> str:
    """A folder (a disk cache) by each file's name, size and modification time."""
    h = hashlib.sha256()
    for root, dirs, files in os.walk(path):
        dirs.sort()
        for name in sorted(files):
            full = os.path.join(root, name)
            try:
                st = os.stat(full)
            except OSError:
                continue
            h.update(f"{os.path.relpath(full, path)}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def file_state(path: str, sha256=None):
    """{"bytes", "mtime_ns", "sha256"} of a file ({"listing"} of a folder), None if missing;
    ``sha256``: the digest when the caller has it."""
    try:
        st = os.stat(path)
        if os.path.isdir(path):
            return {"listing": _listing(path)}
        return {"bytes": st.st_size, "mtime_ns": st.st_mtime_ns, "sha256": sha256 or sha256_file(path)}
    except OSError:
        return None


def same_state(path: str, recorded, hashed: dict) -> bool:
    """Whether ``path`` is as its record says: missing if it was, else the same bytes (a file
    of the recorded size and time is taken as unchanged; one of another time is hashed).
    ``hashed``: path -> SHA-256, shared by the checks of one run so each file is read once."""
    try:
        st = os.stat(path)
    except OSError:
        return recorded is None
    if recorded is None:
        return False
    if "listing" in recorded:
        return os.path.isdir(path) and _listing(path) == recorded["listing"]
    if st.st_size != recorded.get("bytes"):
        return False
    if st.st_mtime_ns == recorded.get("mtime_ns"):
        return True
    try:
        if path not in hashed:
            hashed[path] = sha256_file(path)
    except OSError:
        return False
    return hashed[path] == recorded.get("sha256")


def frame_times(frame_change, render, write) -> dict:
    """Where a frame's wall-clock seconds went: the frame change (scene.frame_set), the render
    operator split by the engine's own timings (export, core render, result write) and
    Blender's share around them (depsgraph, set-up), and the file write."""
    from tessera_addon import timings  # noqa: PLC0415

    engine = {name: sum(t.phases.get(name, 0.0) for t in timings.LAST) for name in timings.PHASES}
    inside = sum(t.seconds for t in timings.LAST)
    return {"frame change": frame_change, **engine, "blender": max(0.0, render - inside), "file write": write}


def frame_record(done, process=None) -> dict:
    """A frame's line in the report file (JSON) from its render_frames.FrameDone: its files,
    seconds, time split and core's report; the first line of a process also has the
    process's start-up (``process``)."""
    import resource  # noqa: PLC0415 - POSIX only, as the farm is

    report = done.report.record() if hasattr(done.report, "record") else str(done.report)
    record = {"frame": done.number, "files": list(done.paths), "digests": done.digests, "inputs": done.inputs,
              "seconds": done.seconds, "times": done.times,
              "report": report, "pid": os.getpid(), "host": socket.gethostname(), "time": time.time(),
              "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    if process:
        record["process"] = process
    return record


def since_launch(now: float):
    """Seconds from the launcher's clock (TESSERA_LAUNCHED, time.time() when it started this
    process) to ``now`` (a perf_counter reading): the interpreter's start-up; None if unknown."""
    launched = os.environ.get("TESSERA_LAUNCHED")
    if not launched:
        return None
    return max(0.0, time.time() - (time.perf_counter() - now) - float(launched))
