"""A rendered frame's record, as render_frames writes it to ``--report-file`` (a JSON line
each) and the farm collects it in ``frames.jsonl``: where the frame's wall-clock time went,
core's render report, the process's peak memory, and with a process's first frame its
start-up. Needs bpy only for the engine's timings (frame_times).
"""
from __future__ import annotations

import dataclasses
import os
import socket
import time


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

    report = dataclasses.asdict(done.report) if dataclasses.is_dataclass(done.report) else str(done.report)
    record = {"frame": done.number, "files": list(done.paths), "seconds": done.seconds, "times": done.times,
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
