"""One rasterization pass: transform -> clip -> setup -> bin (prepare.py, NumPy) -> raster ->
resolve (the C kernels over 64x64 tiles, multi-threaded with the GIL released) -> post
(frame_passes.py). Every stage's choices are decisions in the report's plan (plan.py), and
every pass is allocated, switched on and finished from its row of passes.PASS_TABLE.
"""
from __future__ import annotations

import time
from typing import Callable, Optional

import numpy as np

from . import _kernels
from . import limits as L
from .budget import (BYTES_PER_TRIANGLE, MemoryBudgetError, available_threads, check_budget,  # noqa: F401
                     estimate_memory, frame_memory, memory_parts)
from .frame import Frame, RenderCancelled
from .frame_passes import KernelOutput, post_stage, triangle_meshes
from .passes import KERNEL_PASSES, SPECS, needed, pixel_ids
from .plan import Reason, Stage
from .prepare import Prepared, jittered, prepare  # noqa: F401  (tessera.pipeline.prepare, .jittered)
from .report import RenderReport  # noqa: F401  (tessera.pipeline.RenderReport)
from .samples import sample_offsets
from .scene import RenderSettings, Scene
from .workspace import WORKSPACE

# Longest stretch of tile work between two polls of the cancel callback.
BATCH_SECONDS = 0.03


def kernel_buffers(p: Prepared, sample_xy: np.ndarray, id_of_triangle: np.ndarray, outputs: dict) -> dict:
    """render_tiles' buffers by name, the names of kernels/render_buffers.h, whose
    element types, sizes and writability the kernel checks. An empty scene
    passes one-element stand-ins the kernel never reads. ``outputs``: the kernel's
    passes (out_<name>) and stats."""
    tris, corners, resolve = p.tris, p.corners, p.resolve
    some = len(corners) > 0

    def per_corner(array, size, dtype=np.float32):
        return array if some else np.zeros(size, dtype)

    return dict(
        ip=p.ip, fp=p.fp, sample_xy=sample_xy,
        tri_xy=tris.xy, tri_screen=tris.screen, tri_bbox=tris.bbox, tri_depth=tris.depth,
        tri_inv_w=tris.inv_w, tri_piece=tris.piece,
        tri_piece_bary=tris.piece_bary if len(tris.piece_bary) else np.zeros(9), tri_orig=tris.orig,
        tile_offsets=p.bins.tile_offsets, tile_triangles=p.bins.tile_triangles,
        corner_position=per_corner(corners.position, 9), corner_normal=per_corner(corners.normal, 9),
        corner_uv=per_corner(corners.uv, 6),
        corner_color=corners.color if corners.has_colors else np.zeros(1, np.float32),
        corner_light=resolve.corner_light, face_light=resolve.face_light,
        face_normal=per_corner(corners.face_normal, 3), material=per_corner(corners.material, 1, np.int32),
        facing=per_corner(resolve.facing, 1), mesh=id_of_triangle,
        materials=resolve.materials, lights=resolve.lights,
        texels=resolve.texels, level_table=resolve.level_table, texture_table=resolve.texture_table,
        **outputs)


def allocate_kernel_passes(settings: RenderSettings) -> dict:
    """The kernel's passes the render needs, by name, from the workspace (a buffer is only
    handed out again once no Frame holds it). The kernel writes every pixel of the region,
    background included, so they need no clearing unless a region leaves pixels to the
    background (a clear is one more pass over every output byte)."""
    W, H = settings.width, settings.height
    whole = settings.region is None or tuple(settings.region) == (0, 0, W, H)
    wanted = needed(settings.passes)
    out = {}
    for name in KERNEL_PASSES:
        spec = SPECS[name]
        if name not in wanted:
            continue
        out[name] = WORKSPACE.empty(f"frame {name}", spec.shape(H, W, settings.samples), spec.dtype)
        if not whole:
            out[name][:] = settings.background if spec.clear is None else spec.clear
    return out


def id_table(scene: Scene, p: Prepared, held: str) -> np.ndarray:
    """The id the kernel writes into pixel_id for each triangle: itself, or its mesh."""
    if "pixel_id" not in needed(p.settings.passes) or not len(p.corners):
        return np.zeros(1, np.int32)
    return np.arange(len(p.corners), dtype=np.int32) if held == "triangle" else triangle_meshes(scene)


def _run_tiles(buffers, ntiles, threads, progress, cancel):
    if cancel is None and progress is None:
        _kernels.render_tiles(buffers, 0, ntiles)
        return
    # Tiles in batches between polls, sized to take about BATCH_SECONDS each: a few
    # tiles a call would wake the pool's workers a hundred times a frame and leave one
    # idle at every batch's end; the first batch measures how long a tile takes.
    begin, batch = 0, max(threads * 2, 1)
    while begin < ntiles:
        if cancel is not None and cancel():
            raise RenderCancelled("render cancelled")
        end = min(begin + batch, ntiles)
        t0 = time.perf_counter()
        _kernels.render_tiles(buffers, begin, end)
        per_tile = (time.perf_counter() - t0) / (end - begin)
        batch = int(min(max(BATCH_SECONDS / max(per_tile, 1e-9), threads * 2, 1), 4 * batch))
        begin = end
        if progress is not None:
            progress(begin / ntiles)


def raster_and_resolve(p: Prepared, progress=None, cancel=None) -> KernelOutput:
    """The kernel over every tile: rasterization, shading and the per-pixel resolve."""
    settings, report = p.settings, p.report
    held = pixel_ids(settings.passes)
    ids = id_table(p.scene, p, held)
    kernel_passes = allocate_kernel_passes(settings)
    stats = np.zeros(L.STATS_COUNT, np.int64)
    outputs = {f"out_{name}": kernel_passes.get(name, np.zeros(1, SPECS[name].dtype)) for name in KERNEL_PASSES}
    buffers = kernel_buffers(p, sample_offsets(settings.samples), ids, dict(outputs, stats=stats))
    with report.timed("raster+shade", Stage.RASTER) as decision:
        _run_tiles(buffers, len(p.bins.tile_offsets) - 1, p.threads, progress, cancel)
        decision.facts.update(threads=p.threads, samples=settings.samples, shades=int(stats[L.S_SHADES]),
                              covered=int(stats[L.S_PIXELS_SHADED]))
    variant, build = _kernels.lane_variant(buffers["ip"], buffers["materials"])
    report.decide("shading variant", Stage.RESOLVE, Reason.ALWAYS,
                  variant=None if variant is None else variant.removeprefix("LANES_").lower(), build=build,
                  lane_pixels=int(stats[L.S_LANE_PIXELS]), covered=int(stats[L.S_PIXELS_SHADED]))
    pool = _kernels.pool_counts()
    report.decide("threads", Stage.RASTER, Reason.ALWAYS, threads=p.threads, pooled=bool(pool["pooled"]),
                  workers=pool.get("workers"))
    if settings.samples == 1:
        report.decide("per-sample buffers", Stage.RASTER, Reason.ONE_SAMPLE)
    return KernelOutput(kernel_passes, ids, held, stats)


def render_pass(scene: Scene, settings: RenderSettings, *,
                progress: Optional[Callable[[float], None]] = None,
                cancel: Optional[Callable[[], bool]] = None,
                jitter: tuple = (0.0, 0.0)) -> Frame:
    """One rasterization pass: NONE or MSAA, optionally with a sub-pixel jitter."""
    p = prepare(scene, settings, cancel, jitter)
    out = raster_and_resolve(p, progress, cancel)
    passes, cryptomatte = post_stage(p, out, jitter)
    stats = out.stats
    p.report.counters.update(
        triangles=len(p.corners), screen_triangles=len(p.tris),
        samples_tested=int(stats[L.S_SAMPLES_TESTED]), samples_written=int(stats[L.S_SAMPLES_WRITTEN]),
        shades=int(stats[L.S_SHADES]),
        raster_cpu_ms=round(stats[L.S_RASTER_NS] / 1e6, 2), shade_cpu_ms=round(stats[L.S_SHADE_NS] / 1e6, 2))
    return Frame(out.buffers["color"], p.report, passes, cryptomatte)
