"""Tessera's peak resident memory, measured in a child process that does nothing else."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import tessera

from .scenes import BACKGROUND, sphere_arrays, sphere_scene

TARGET_PEAK_BYTES = 2**30


def _status_bytes(name: str) -> int:
    """A /proc/self/status field (VmRSS, VmHWM) in bytes: this process's own memory since its exec."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(name + ":"):
                return int(line.split()[1]) * 1024
    raise RuntimeError(f"/proc/self/status has no {name}")


def memory_child(npz: str) -> None:
    """Runs in a child: build the 1M sphere from saved arrays, render 3840x2160 MSAA 4, print peak RSS."""
    data = np.load(npz)
    p, t, n = data["p"], data["t"], data["n"]
    W, H = 3840, 2160
    scene = sphere_scene(p, t, n, W, H)
    settings = tessera.RenderSettings(W, H, aa="MSAA", aa_samples=4, background=BACKGROUND)
    del data, p, n
    before = _status_bytes("VmRSS")
    before_peak = _status_bytes("VmHWM")
    start = time.perf_counter()
    frame = tessera.render(scene, settings)
    seconds = time.perf_counter() - start
    peak = _status_bytes("VmHWM")
    # ru_maxrss is not used: Linux carries the forking parent's high-water mark
    # across exec into the child's ru_maxrss (here: the whole benchmark's RSS).
    print(json.dumps(dict(peak=peak, before=before, before_peak=before_peak, seconds=seconds, triangles=len(t),
                          estimate=tessera.estimate_memory(scene, settings),
                          covered=int(frame.report.counters.get("shades", 0)))))


def measure_memory(entry: str, log=print) -> dict:
    """Peak RSS of ``entry --memory-child`` rendering the 1M sphere at 3840x2160 with 4x MSAA."""
    p, t, n = sphere_arrays(500)
    with tempfile.TemporaryDirectory(prefix="tessera-bench-") as tmp:
        npz = os.path.join(tmp, "sphere.npz")
        np.savez(npz, p=p, t=t, n=n)
        out = subprocess.run([sys.executable, entry, "--memory-child", npz],
                             capture_output=True, text=True, timeout=900)
    if out.returncode != 0:
        raise RuntimeError(f"memory child failed:\n{out.stdout}\n{out.stderr}")
    m = json.loads(out.stdout.strip().splitlines()[-1])
    log(f"  peak RSS, 3840x2160 MSAA 4, {m['triangles']} triangles: {m['peak'] / 2**20:.0f} MiB "
        f"(process before the render {m['before'] / 2**20:.0f} MiB; render {m['seconds']:.2f} s; "
        f"Tessera's own estimate {m['estimate'] / 2**20:.0f} MiB)  target <= 1 GiB "
        f"{'PASS' if m['peak'] <= TARGET_PEAK_BYTES else 'FAIL'}")
    return m
