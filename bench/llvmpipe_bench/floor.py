"""The floor: the least time a frame's work can take on this machine, by a stated model.

Model (a lower bound for a CPU rasterizer that shades once per pixel and
triangle, as both renderers here do):

    floor = (pixel ops + triangle ops) / (LANES * VECTOR_OPS_PER_CYCLE) / (clock * cores)
          + (frame bytes + scene bytes) / memory bandwidth

- pixel ops: shade_ops(lights) lane operations per shade (Tessera's
  ``shades`` counter: one per covered pixel and triangle, the extra ones at
  MSAA edges included) plus SAMPLE_OPS per sample written
  (``samples_written``: every such sample had its coverage and depth
  computed). An operation is one lane of one instruction (an FMA counts
  once); the Blinn-Phong pixel of bench/llvmpipe.py needs, once per shade
  (PIXEL_OPS): perspective-correct interpolation of position and normal (1/w
  plane, reciprocal with a Newton step, six attribute planes: 23),
  normalizing n (10), the two-sided flip (2), the view vector (13), the
  ambient term (3); and per point light (LIGHT_OPS): the light vector with
  1/r^2 (17), the half vector and its normalization (14), n.l and n.h with
  their clamps (5), (n.h)^p as exp(p log x) by polynomials (21), adding
  diffuse and specular (10). Untextured materials only (the floors are
  stated for (b) and (c)). SAMPLE_OPS: three edge increments, two mask
  ANDs, depth interpolation, compare and select (8).
- triangle ops: TRIANGLE_OPS per triangle (projection of three corners 18,
  viewport 12, snapping 6, three edge equations 15, area and its reciprocal
  5, bounding box 8, depth and 1/w planes 10, culling and clip tests 6,
  binning 4) plus VERTEX_OPS per vertex (4x4 position 16, 3x3 normal 9, its
  normalization 10), spread over the triangles.
- LANES = 8 float32 lanes (AVX2), VECTOR_OPS_PER_CYCLE = 2 (two 256-bit FP
  pipes a core), every core busy, no stall: compute can only be slower.
- frame bytes: the RGBA float32 frame written once (16 B a pixel); scene
  bytes: the vertex attributes and indices read once; both at the store
  bandwidth measured here (NumPy filling 256 MiB on every core, best of 5).
  Depth and sample buffers stay in cache in a tiled renderer and are not
  counted.

Cycles come from the clock /proc/cpuinfo reports ("cpu MHz", averaged over
the cores). A pixel's floor in cycles is (pixel ops / shades) / 16 plus the
frame write's cycles per pixel; a triangle's is its ops / 16 plus its bytes'
cycles. Tessera's measured cycles per pixel are its raster and shade CPU
time (the report's raster_cpu_ms + shade_cpu_ms, summed over threads) times
the clock over the shades; per triangle, the front end's wall time
(transform, clip, setup, bin) times the threads times the clock over the
triangles. The fraction reached is floor / Tessera's whole render time.
"""
from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass

import numpy as np

from tessera.limits import LANES   # the kernels' lane width (limits.h)
VECTOR_OPS_PER_CYCLE = 2
PIXEL_OPS = 23 + 10 + 2 + 13 + 3        # per shade, whatever the lights; see the docstring's list
LIGHT_OPS = 17 + 14 + 5 + 21 + 10       # per shade and point light
SAMPLE_OPS = 8
TRIANGLE_OPS = 18 + 12 + 6 + 15 + 5 + 8 + 10 + 6 + 4
VERTEX_OPS = 16 + 9 + 10
FRAME_BYTES_PER_PIXEL = 16
TARGET_FRACTION = 0.30


def clock_hz(cpuinfo: str = "/proc/cpuinfo") -> float:
    """The cores' mean clock as the kernel reports it."""
    with open(cpuinfo) as f:
        mhz = [float(line.split(":", 1)[1]) for line in f if line.lower().startswith("cpu mhz")]
    if not mhz:
        raise RuntimeError(f"{cpuinfo} has no 'cpu MHz' line: the floor cannot be stated in cycles")
    return 1e6 * sum(mhz) / len(mhz)


def store_bandwidth(mib: int = 256, repeats: int = 5, threads: int = 0) -> float:
    """Bytes per second a NumPy fill reaches on ``threads`` threads (0 = every core) writing one buffer
    split in equal parts; best of ``repeats``. NumPy's fill releases the GIL, so the threads run at once."""
    threads = threads or os.cpu_count() or 1
    buf = np.empty(mib * 2**20 // 4, np.float32)
    parts = np.array_split(buf, threads)
    for p in parts:
        p.fill(0.0)                       # fault the pages in first
    best = float("inf")
    for _ in range(repeats):
        workers = [threading.Thread(target=p.fill, args=(1.0,)) for p in parts]
        start = time.perf_counter()
        for w in workers:
            w.start()
        for w in workers:
            w.join()
        best = min(best, time.perf_counter() - start)
    return buf.nbytes / best


@dataclass
class Machine:
    clock_hz: float
    bandwidth: float   # bytes / s
    cores: int

    @classmethod
    def measure(cls) -> "Machine":
        return cls(clock_hz(), store_bandwidth(), os.cpu_count() or 1)


@dataclass
class Floor:
    label: str
    floor_ms: float
    tessera_ms: float
    cycles_per_pixel: float          # the floor's, per shade
    cycles_per_triangle: float
    tessera_cycles_per_pixel: float
    tessera_cycles_per_triangle: float

    @property
    def fraction(self) -> float:
        return self.floor_ms / self.tessera_ms

    @property
    def ok(self) -> bool:
        return self.fraction >= TARGET_FRACTION

    def line(self) -> str:
        return (f"{self.label}: floor {self.floor_ms:.1f} ms = {self.cycles_per_pixel:.1f} cycles a pixel "
                f"(per shade) and {self.cycles_per_triangle:.1f} a triangle; Tessera {self.tessera_ms:.1f} ms, "
                f"{self.tessera_cycles_per_pixel:.0f} cycles a pixel (raster+shade CPU) and "
                f"{self.tessera_cycles_per_triangle:.0f} a triangle (front end); floor/Tessera "
                f"{100 * self.fraction:.1f} %")


def shade_ops(lights: int) -> int:
    return PIXEL_OPS + lights * LIGHT_OPS


def floor_of(result, machine: Machine, threads: int) -> Floor:
    """The floor of a measured case (its shades and samples from Tessera's report) against Tessera's time."""
    case, c = result.case, result.counters
    if any(m.texture is not None for m in case.scene.materials):
        raise ValueError(f"{case.label}: the floor model counts untextured shading only")
    shades, samples = int(c["shades"]), int(c["samples_written"])
    tris = case.triangles
    vertices = sum(len(d.mesh.positions) for d in case.draws)
    per_cycle = LANES * VECTOR_OPS_PER_CYCLE
    pixel_cycles = (shade_ops(len(case.scene.lights)) * shades + SAMPLE_OPS * samples) / per_cycle
    tri_cycles = (TRIANGLE_OPS * tris + VERTEX_OPS * vertices) / per_cycle
    frame_bytes = FRAME_BYTES_PER_PIXEL * case.width * case.height
    hz, bw = machine.clock_hz, machine.bandwidth
    floor_s = (pixel_cycles + tri_cycles) / (hz * machine.cores) + (frame_bytes + case.scene_bytes) / bw
    # memory time in cycles of one core, charged to what caused it
    cpp = pixel_cycles / shades + frame_bytes / bw * hz * machine.cores / shades
    cpt = tri_cycles / tris + case.scene_bytes / bw * hz * machine.cores / tris
    raster_shade_s = (c["raster_cpu_ms"] + c["shade_cpu_ms"]) * 1e-3
    return Floor(case.label, floor_s * 1e3, result.tessera_ms, cpp, cpt, raster_shade_s * hz / shades,
                 result.front_end_ms * 1e-3 * threads * hz / tris)
