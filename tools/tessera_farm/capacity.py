"""How many local Dask workers this machine holds (``tessera render --frames --workers N``).

A worker is a Dask process and its render child (bpy with the .blend open): more workers
than cores only add processes that wait for a core, and more than the memory holds end in
swapping or the kernel's OOM killer, long after the start. So local workers are capped at
one a core, and at what MemAvailable (``/proc/meminfo``) holds of one worker's measured
size: a render child is started with the job's file and settings, its peak RSS read once
it has opened the file, plus the RSS of this process (which has imported what a Dask worker
imports). The renders' frame buffers come on top, so only MEMORY_SHARE of MemAvailable is
planned for. This module never imports bpy.
"""
from __future__ import annotations

import importlib
import tempfile

from .child import RenderServer, close_render_children
from .task import cpus

MEMORY_SHARE = 0.75
GIB = 2 ** 30


def _proc_bytes(path: str, field: str):
    """``field`` of a /proc file of ``name: N kB`` lines, in bytes; None where it does not say."""
    try:
        with open(path) as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def mem_available():
    """MemAvailable in bytes, None where /proc/meminfo does not say."""
    return _proc_bytes("/proc/meminfo", "MemAvailable")


def process_memory(pid="self", field: str = "VmRSS") -> int:
    """A process's ``field`` of /proc/PID/status (VmRSS now, VmHWM its peak) in bytes; 0 if gone."""
    return _proc_bytes(f"/proc/{pid}/status", field) or 0


def measure_worker(job: dict, threads: int) -> int:
    """The bytes of one worker: a render child started with the job's file and settings (its
    peak once the file is open) and a Dask worker process (this process's RSS, distributed
    imported). child.CannotStart if the child cannot open the file."""
    importlib.import_module("distributed")      # a Dask worker has it loaded: measured with it
    with tempfile.TemporaryDirectory(prefix="tessera-measure-") as folder:
        try:
            server = RenderServer.for_job(job, threads, lambda: None, folder)
            child = process_memory(server.pid, "VmHWM")
        finally:
            close_render_children()     # a Ctrl-C while it starts leaves no child either
    return child + process_memory()


def local_workers(asked: int, cores: int, available, per_worker: int) -> tuple:
    """(workers to start, why fewer than ``asked`` or None): at most ``cores``, and at most
    what MEMORY_SHARE of ``available`` bytes holds at ``per_worker`` bytes (at least one)."""
    n, why = asked, []
    if n > cores:
        n = cores
        why.append(f"this machine has {cores} core{'s' if cores > 1 else ''} (one worker a core at most)")
    if available is not None and per_worker > 0:
        fits = max(1, int(available * MEMORY_SHARE // per_worker))
        if n > fits:
            n = fits
            why.append(f"{available / GIB:.1f} GiB of memory available (MemAvailable) holds {fits} worker"
                       f"{'s' if fits > 1 else ''} of {per_worker / GIB:.2f} GiB (a render child with the file "
                       f"open and its Dask worker, measured) at {MEMORY_SHARE:.0%} of it")
    return n, ("; ".join(why) or None)


def fit(asked: int, job: dict, warn) -> int:
    """The local workers to start for ``asked``; ``warn(text)`` says why when fewer."""
    n, why = local_workers(asked, cpus(), None, 0)
    if n > 1:
        available = mem_available()
        per_worker = measure_worker(job, max(1, cpus() // n)) if available is not None else 0
        n, why = local_workers(asked, cpus(), available, per_worker)
    if why:
        warn(f"--workers {asked} asked, {n} started: {why}")
    return n
