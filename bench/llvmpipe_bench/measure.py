"""Timing both renderers on one case: warm-ups, interleaved runs, medians, PSNR and the machine's load."""
from __future__ import annotations

import os
import statistics
import tempfile
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

import tessera
from tessera.texture import linear_to_srgb

from .scenes import Case

STAGES = ("transform", "clip", "setup", "bin", "raster+shade")
FRONT_END = ("transform", "clip", "setup", "bin")


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """PSNR of the display-encoded (sRGB) RGB images, peak 1."""
    x = linear_to_srgb(a[..., :3])
    y = linear_to_srgb(b[..., :3])
    mse = float(np.mean((x - y) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(1.0 / mse)


def load() -> float:
    return os.getloadavg()[0]


_CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def cpu_snapshot():
    """(wall s, busy CPU s of the whole machine incl. steal, CPU s of this process and its children)."""
    with open("/proc/stat") as f:
        fields = [int(x) for x in f.readline().split()[1:]]
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)
    t = os.times()
    return (time.perf_counter(), (sum(fields[:8]) - idle) / _CLK_TCK,
            t.user + t.system + t.children_user + t.children_system)


def others_cores(before, own_extra_s: float = 0.0) -> float:
    """Cores' worth of CPU that others (not this benchmark) used since ``before``: the load it shared.
    ``own_extra_s``: CPU seconds of this benchmark's live children (os.times counts only reaped ones)."""
    after = cpu_snapshot()
    wall = after[0] - before[0]
    own = (after[2] - before[2]) + own_extra_s
    return max(0.0, ((after[1] - before[1]) - own) / wall) if wall > 0 else 0.0


def median_ms(xs) -> float:
    return statistics.median(xs) * 1e3


@dataclass
class Result:
    case: Case
    tessera_ms: float
    gl_ms: Optional[float]
    gl_read_ms: Optional[float]
    psnr: Optional[float]
    stages_ms: dict
    other_ms: float
    runs: int
    load: tuple
    counters: dict = field(default_factory=dict)    # Tessera's report counters of the last run
    others: float = 0.0

    @property
    def ratio(self):
        return self.tessera_ms / self.gl_ms if self.gl_ms else None

    @property
    def front_end_ms(self) -> float:
        return sum(self.stages_ms[s] or 0.0 for s in FRONT_END)


def measure(case: Case, gl, runs: int, log=print, fmt=None) -> Result:
    """Warm up both, then ``runs`` interleaved runs of each (Tessera with case.threads, 0 = all cores;
    llvmpipe with its own default, all cores); medians."""
    load_before = load()
    cpu_before = cpu_snapshot()
    settings = case.settings()
    gs = gl.prepare(case)
    frame = tessera.render(case.scene, settings)        # warm-up
    image = gs.render()[0].copy()
    t_times, g_times, g_reads, stage_runs, other = [], [], [], {s: [] for s in STAGES}, []
    ran = set()
    for _ in range(runs):
        start = time.perf_counter()
        frame = tessera.render(case.scene, settings)
        t_times.append(time.perf_counter() - start)
        for s in STAGES:
            stage_runs[s].append(frame.report.seconds(s))
            if frame.report.ran(s):
                ran.add(s)
        other.append(t_times[-1] - sum(stage_runs[s][-1] for s in STAGES))
        image, total, read = gs.render()
        g_times.append(total)
        g_reads.append(read)
    quality = psnr(frame.color, image)
    gs.release()
    r = Result(case, median_ms(t_times), median_ms(g_times), median_ms(g_reads), quality,
               {s: median_ms(v) if s in ran else None for s, v in stage_runs.items()}, median_ms(other), runs,
               (load_before, load()), dict(frame.report.counters), others_cores(cpu_before))
    if fmt is not None:
        log(fmt(r))
    return r


@dataclass
class ThreadResult:
    """One case with one thread on each side and with two, interleaved in one loop."""
    case: Case
    tessera_ms: dict     # {threads: median ms}
    gl_ms: dict
    psnr_one: float      # Tessera threads=1 against the one-thread llvmpipe child
    gl_child_cpu: float  # the child's CPU time per frame over its wall time: 1.0 means one busy thread
    runs: int
    load: tuple
    others: float

    def ratio(self, threads: int) -> float:
        return self.tessera_ms[threads] / self.gl_ms[threads]

    def speedup(self, side: str) -> float:
        ms = self.tessera_ms if side == "tessera" else self.gl_ms
        return ms[1] / ms[2]


def measure_threads(case: Case, gl, child, runs: int) -> ThreadResult:
    """Tessera threads=1 and threads=2, llvmpipe LP_NUM_THREADS=1 (the child) and the parent's
    two-thread context, one frame of each per round; one warm-up frame each first."""
    load_before = load()
    cpu_before = cpu_snapshot()
    child.prepare(case)                  # builds and warms up the child's copy
    gs = gl.prepare(case)
    gs.render()
    s1, s2 = case.settings(threads=1), case.settings(threads=2)
    tessera.render(case.scene, s1)
    t = {1: [], 2: []}
    g = {1: [], 2: []}
    child_cpu, child_wall = 0.0, 0.0
    frame_one = None
    for _ in range(runs):
        for threads, s in ((1, s1), (2, s2)):
            start = time.perf_counter()
            frame = tessera.render(case.scene, s)
            t[threads].append(time.perf_counter() - start)
            if threads == 1:
                frame_one = frame
        total, _, cpu = child.render()
        g[1].append(total)
        child_cpu, child_wall = child_cpu + cpu, child_wall + total
        g[2].append(gs.render()[1])
    gs.release()
    with tempfile.TemporaryDirectory(prefix="tessera-bench-") as tmp:
        quality = psnr(frame_one.color, child.image(os.path.join(tmp, "one.npy")))
    child.ask(release=True)
    return ThreadResult(case, {k: median_ms(v) for k, v in t.items()}, {k: median_ms(v) for k, v in g.items()},
                        quality, child_cpu / child_wall, runs, (load_before, load()),
                        others_cores(cpu_before, own_extra_s=child_cpu))


def local_exponents(xs, ys) -> list:
    """Slopes between consecutive points on log-log."""
    lx, ly = np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float))
    return [float(v) for v in np.diff(ly) / np.diff(lx)]


def fit_exponent(xs, ys) -> float:
    slope, _ = np.polyfit(np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float)), 1)
    return float(slope)
