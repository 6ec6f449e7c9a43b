"""The pipeline: transform -> clip -> setup -> bin -> (raster -> shade -> resolve per tile).

Setup runs vectorized in NumPy; the per-pixel stages run in the C kernels,
multi-threaded over 64x64 tiles with the GIL released. Stages a scene does not
need are left out, and the report says which and why.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from . import _kernels
from . import limits as L
from .cryptomatte import CryptomatteSamples
from .motion import describe as describe_motion, motion_vectors
from .frame import Frame, RenderCancelled  # noqa: F401  (tessera.pipeline.Frame)
from .transform import assemble_corners
from .raster import bin_triangles, setup_screen_triangles, tile_grid
from .report import RenderReport
from .samples import sample_offsets
from .depth import surface_passes
from .passes import (CRYPTOMATTE_PASSES, DEPTH_PASSES, ID_PASSES, MATERIAL_PASSES, SAMPLE_TRIANGLE_PASSES,
                     TRIANGLE_ID_PASSES, asked, wants)
from .scene import PASSES, Camera, RenderSettings, Scene
from .shade import light_points, pack_lights, pack_materials
from .texture import pack_textures
from .workspace import WORKSPACE


# Longest stretch of tile work between two polls of the cancel callback.
BATCH_SECONDS = 0.03


def available_threads() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _bytes(n: float) -> str:
    for unit, size in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.2f} {unit}"
    return f"{int(n)} bytes"


# corners (~260 B), clip coordinates and setup temporaries (~400 B), records (~90 B)
BYTES_PER_TRIANGLE = 750


class MemoryBudgetError(ValueError):
    """A render refused before allocating: ``need`` and ``budget`` in bytes, and
    ``parts``, the estimate by what holds it ("frame buffers", "triangles",
    "textures"), so that a caller can say what dominates."""

    def __init__(self, message: str, need: int, budget: float, parts: dict):
        super().__init__(message)
        self.need, self.budget, self.parts = need, budget, dict(parts)


def _triangle_meshes(scene) -> np.ndarray:
    """Each triangle's mesh, in the order assemble_corners lays the meshes out."""
    return np.repeat(np.arange(len(scene.meshes), dtype=np.int32), [len(m.triangles) for m in scene.meshes])


def frame_memory(settings: RenderSettings) -> int:
    """Bytes of the frame's outputs and the tile workers' buffers: known from the
    settings alone, before a scene is built."""
    # SSAA renders a frame k x k times the size (aa_samples = k^2) before its resolve
    pixels = settings.width * settings.height * (settings.aa_samples if settings.aa == "SSAA" else 1)
    passes = settings.passes
    # each material pass's RGB, and the second rasterization's colour while it runs beside this frame
    material = 12 * len(asked(MATERIAL_PASSES, passes)) + 16 * wants(MATERIAL_PASSES, passes)
    per_pixel = (16 + 4 * wants(DEPTH_PASSES, passes) + 4 * ("distance" in passes) + 12 * ("position" in passes)
                 + 12 * ("normal" in passes) + 8 * ("uv" in passes) + 4 * settings.samples * ("coverage" in passes)
                 + 4 * wants(ID_PASSES, passes) + 4 * (wants(TRIANGLE_ID_PASSES, passes) and "mesh" in passes)
                 + 16 * ("vector" in passes) + 4 * settings.samples * wants(SAMPLE_TRIANGLE_PASSES, passes)
                 + 4 * ("mist" in passes) + material)
    threads = settings.threads or available_threads()
    return pixels * per_pixel + threads * L.TILE_SIZE ** 2 * settings.samples * 8


def memory_parts(scene: Scene, settings: RenderSettings) -> dict:
    """The peak estimate of :func:`estimate_memory`, by what holds it."""
    # the packed copy of every distinct texture's pyramid (a 1 x N pyramid is 2x its level 0, not 4/3)
    distinct = {id(m.texture): m.texture for m in scene.materials if m.texture is not None}
    return {"frame buffers": frame_memory(settings),
            "triangles": sum(len(m.triangles) for m in scene.meshes) * BYTES_PER_TRIANGLE,
            "textures": sum(level.nbytes for t in distinct.values() for level in t.levels)}


def estimate_memory(scene: Scene, settings: RenderSettings) -> int:
    """Bytes the render will hold at its peak, estimated before anything is allocated."""
    return sum(memory_parts(scene, settings).values())


def check_budget(parts: dict, budget: float, setting: str = "RenderSettings.memory_budget") -> None:
    """Raise MemoryBudgetError if ``parts`` (bytes by what holds them) exceed ``budget``;
    the message names the largest part and ``setting``, where the budget is raised."""
    need = int(sum(parts.values()))
    if need <= budget:
        return
    top = max(parts, key=parts.get)
    raise MemoryBudgetError(
        f"render: needs about {_bytes(need)}, over the memory budget of {_bytes(budget)} ({setting}); "
        f"most of it is {top} ({_bytes(parts[top])}); reduce the resolution, samples, passes or texture "
        "sizes, or raise the budget", need, budget, parts)


def _frame_params(scene, settings, origin, n_lights, has_textures, has_colors, threads):
    ip = np.zeros(L.INT_PARAMS, np.int32)
    fp = np.zeros(L.FLOAT_PARAMS, np.float32)
    tiles_x, tiles_y = tile_grid(settings.width, settings.height)
    ip[L.P_WIDTH], ip[L.P_HEIGHT], ip[L.P_SAMPLES] = settings.width, settings.height, settings.samples
    ip[L.P_TILES_X], ip[L.P_TILES_Y] = tiles_x, tiles_y
    ip[L.P_LIGHTING] = L.LIGHTING_CODES[settings.lighting]
    ip[L.P_SHADING] = L.SHADING_CODES[settings.shading]
    ip[L.P_N_LIGHTS], ip[L.P_N_MATERIALS], ip[L.P_THREADS] = n_lights, len(scene.materials), threads
    ip[L.P_HAS_TEXTURES], ip[L.P_HAS_COLORS] = has_textures, has_colors
    ip[L.P_TWO_SIDED] = settings.two_sided
    ip[L.P_ORTHOGRAPHIC] = scene.camera.orthographic
    ip[L.P_PASS_DEPTH] = wants(DEPTH_PASSES, settings.passes)
    ip[L.P_PASS_NORMAL] = "normal" in settings.passes
    ip[L.P_PASS_UV] = "uv" in settings.passes
    ip[L.P_PASS_COVERAGE] = "coverage" in settings.passes
    ip[L.P_PASS_MESH_INDEX] = wants(ID_PASSES, settings.passes)
    ip[L.P_PASS_SAMPLE_TRIANGLE] = wants(SAMPLE_TRIANGLE_PASSES, settings.passes)
    ip[L.P_SKIP_UNUSED] = settings.skip_unused
    ip[L.P_REGION_X0:L.P_REGION_Y1 + 1] = settings.region or (0, 0, settings.width, settings.height)
    fp[L.F_AMBIENT:L.F_AMBIENT + 3] = scene.ambient
    fp[L.F_EYE:L.F_EYE + 3] = scene.camera.position - origin
    fp[L.F_FORWARD:L.F_FORWARD + 3] = scene.camera.forward
    fp[L.F_BACKGROUND:L.F_BACKGROUND + 4] = settings.background
    row = scene.camera.view[2].copy()
    row[3] += row[:3] @ origin  # positions reach the kernel relative to origin
    fp[L.F_VIEW_ROW_Z:L.F_VIEW_ROW_Z + 4] = row
    fp[L.F_LOD_BIAS] = settings.lod_bias
    return ip, fp


@dataclass
class Prepared:
    """Everything the per-pixel stage reads, built by the vectorized setup."""
    scene: Scene
    settings: RenderSettings
    report: RenderReport
    origin: np.ndarray
    threads: int
    corners: object
    tris: object
    tile_offsets: np.ndarray
    tile_triangles: np.ndarray
    textures: list
    texture_index: dict
    materials: np.ndarray
    lights: np.ndarray
    ip: np.ndarray
    fp: np.ndarray
    facing: np.ndarray
    corner_light: np.ndarray
    face_light: np.ndarray
    texels: np.ndarray
    level_table: np.ndarray
    texture_table: np.ndarray


def jittered(camera: Camera, dx: float, dy: float, width: int, height: int) -> Camera:
    """The camera with its image shifted by (dx, dy) pixels (y up): a translation
    in NDC applied after the projection, so every sample moves by the same
    sub-pixel offset (SSAA ground truth and TAA sub-frames)."""
    shift = np.eye(4)
    shift[0, 3], shift[1, 3] = 2.0 * dx / width, 2.0 * dy / height
    return Camera(camera.view, shift @ camera.projection, name=camera.name)


def prepare(scene: Scene, settings: RenderSettings, cancel: Optional[Callable[[], bool]] = None,
            jitter: tuple = (0.0, 0.0)) -> Prepared:
    """Validate the budget, then transform, clip, set up and bin (NumPy), and pack
    materials, lights and textures for the kernel. ``cancel`` is polled between stages;
    ``jitter`` shifts the image by a sub-pixel offset."""
    def check_cancel():
        if cancel is not None and cancel():
            raise RenderCancelled("render cancelled")

    if not isinstance(scene, Scene):
        raise ValueError(f"render: expected a Scene, got {type(scene).__name__}")
    if not isinstance(settings, RenderSettings):
        raise ValueError(f"render: expected RenderSettings, got {type(settings).__name__}")
    report = RenderReport()
    WORKSPACE.next_render()
    check_budget(memory_parts(scene, settings), settings.memory_budget)
    threads = min(settings.threads or available_threads(), L.MAX_THREADS)
    W, H = settings.width, settings.height
    camera = scene.camera if jitter == (0.0, 0.0) else jittered(scene.camera, *jitter, W, H)
    # Everything the kernel sees is relative to the camera: float32 then keeps
    # its precision where the image is, even for worlds far from the origin.
    origin = camera.position
    view_rel = camera.view.copy()
    view_rel[:3, 3] += view_rel[:3, :3] @ origin
    mvp = camera.projection @ view_rel
    with report.stage("transform") as st:
        corners = assemble_corners(scene, mvp, origin, camera, threads)
        st.detail = f"{len(corners)} triangles"
        if corners.computed_normals:
            st.detail += f", vertex normals averaged from faces for {corners.computed_normals}"
        if corners.repaired_normals:
            report.warnings.append(f"{corners.repaired_normals} zero-length normals replaced by face normals")
    check_cancel()
    with report.stage("setup") as st:
        tris, cuts, crossing = setup_screen_triangles(corners.clip_vertices, corners.corner_vertex, W, H,
                                                     settings.backface_culling, settings.region, threads)
        st.detail = (f"{len(tris)} on screen, {tris.degenerate} zero-area after snapping, "
                     f"{tris.culled} back faces culled, {tris.offscreen} off screen")
    if crossing:
        report.mark("clip", f"{cuts} times a triangle crossed a plane: {crossing} triangles clipped in "
                            "homogeneous space (time within setup)")
    else:
        report.skip("clip", "no triangle crosses the near/far planes or the guard band")
    check_cancel()
    with report.stage("bin") as st:
        tile_offsets, tile_triangles = bin_triangles(tris, W, H, threads)
        st.detail = f"{int(tile_offsets[-1])} triangle-tile pairs over {len(tile_offsets) - 1} tiles"

    if len(scene.materials) == 1:
        used_materials = {0} if len(tris) else set()
    else:
        used = np.bincount(corners.material[tris.orig], minlength=len(scene.materials))
        used_materials = {int(i) for i in np.nonzero(used)[0]}
    textured = [scene.materials[i] for i in sorted(used_materials) if scene.materials[i].texture is not None]
    if textured and not settings.color:
        report.skip("texture", f"passes only: {len(textured)} textured materials left unsampled")
        textured = []
    textures = list({id(m.texture): m.texture for m in textured}.values())
    texture_index = {id(t): i for i, t in enumerate(textures)}
    if textures:
        with report.stage("texture", f"{len(textures)} textures, mip pyramids packed"):
            texels, level_table, texture_table = pack_textures(textures)
    else:
        if not settings.color and not report.skipped("texture"):
            report.skip("texture", "passes only: no texture sampled")
        elif not report.skipped("texture"):
            report.skip("texture", "no visible material has a texture: no sampling, no UV derivatives")
        texels, level_table, texture_table = pack_textures([])
    filters = {m.filter or settings.texture_filter for m in textured}
    mip_filters = {"TRILINEAR", "ANISOTROPIC"}
    if textures and not (filters & mip_filters) and settings.skip_unused:
        report.skip("uv derivatives", f"texture filter {sorted(filters)} needs no mip level")
    elif textures:
        report.mark("uv derivatives", "analytic screen derivatives for trilinear mip selection (in raster+shade)")

    materials = pack_materials(scene.materials, texture_index, settings.texture_filter, settings.skip_unused)
    lit = settings.lighting == "BLINN_PHONG" and settings.color
    n_lights = len(scene.lights) if lit else 0
    lights = pack_lights(scene.lights, origin)
    has_colors = corners.has_colors and settings.color
    ip, fp = _frame_params(scene, settings, origin, n_lights, bool(textures), has_colors, threads)
    ip[L.P_NEED_UV_DERIVATIVES] = bool(textures) and (bool(filters & mip_filters) or not settings.skip_unused)

    if not settings.color:
        # the kernel's unlit path: one multiply-add per pixel, the least it can write into Combined
        ip[L.P_LIGHTING] = L.LIGHTING_CODES["UNLIT"]
        report.mark("passes only", "data passes " + (", ".join(settings.passes) or "(none)")
                    + "; colour work left out (see the skipped lines)")
        report.skip("lighting", "passes only: no light loop, Combined is flat base colour + emission")
        if corners.has_colors:
            report.skip("vertex colours", "passes only: not interpolated")
    elif not lit:
        report.skip("lighting", "UNLIT: base colour + emission only")
    elif not scene.lights:
        report.skip("light loop", "no lights: ambient and emission only")
    if lit and scene.lights:
        no_spec = [scene.materials[i].name for i in sorted(used_materials)
                   if not (scene.materials[i].ks > 0).any()]
        if no_spec and settings.skip_unused:
            report.skip("specular", f"k_s = 0 for materials {no_spec}")

    facing = corners.facing if settings.two_sided else np.ones(len(corners), np.float32)
    corner_light = np.zeros((1, 18), np.float32)
    face_light = np.zeros((1, 6), np.float32)
    if lit and scene.lights and settings.shading != "PHONG":
        with report.stage("vertex lighting" if settings.shading == "GOURAUD" else "face lighting") as st:
            shin = materials[corners.material, L.MAT_SHININESS].copy()
            shin[materials[corners.material, L.MAT_HAS_SPECULAR] == 0] = -1
            if settings.shading == "GOURAUD":
                n = corners.normal.reshape(-1, 3, 3) * facing[:, None, None]
                corner_light = light_points(_kernels, ip, fp, lights, corners.position.reshape(-1, 3),
                                            n.reshape(-1, 3), np.repeat(shin, 3)).reshape(-1, 18)
                st.detail = f"Blinn-Phong at {3 * len(corners)} corners"
            else:
                # summed in float64: three float32 corners add exactly there, so the
                # centroid (and the face's colour) does not depend on the corners' order,
                # as a float32 mean does in its last bit
                centroid = corners.position.reshape(-1, 3, 3).sum(axis=1, dtype=np.float64) / 3
                face_light = light_points(_kernels, ip, fp, lights, centroid,
                                          corners.face_normal * facing[:, None], shin)
                st.detail = f"Blinn-Phong at {len(corners)} face centroids"

    return Prepared(scene, settings, report, origin, threads, corners, tris, tile_offsets, tile_triangles,
                    textures, texture_index, materials, lights, ip, fp, facing, corner_light, face_light,
                    texels, level_table, texture_table)


def kernel_buffers(p: Prepared, sample_xy: np.ndarray, mesh_of_triangle: np.ndarray, outputs: dict) -> dict:
    """render_tiles' buffers by name, the names of kernels/render_buffers.h, whose
    element types, sizes and writability the kernel checks. An empty scene
    passes one-element stand-ins the kernel never reads."""
    tris, corners = p.tris, p.corners
    some = len(corners) > 0

    def per_corner(array, size, dtype=np.float32):
        return array if some else np.zeros(size, dtype)

    return dict(
        ip=p.ip, fp=p.fp, sample_xy=sample_xy,
        tri_xy=tris.xy, tri_screen=tris.screen, tri_bbox=tris.bbox, tri_depth=tris.depth,
        tri_inv_w=tris.inv_w, tri_piece=tris.piece,
        tri_piece_bary=tris.piece_bary if len(tris.piece_bary) else np.zeros(9), tri_orig=tris.orig,
        tile_offsets=p.tile_offsets, tile_triangles=p.tile_triangles,
        corner_position=per_corner(corners.position, 9), corner_normal=per_corner(corners.normal, 9),
        corner_uv=per_corner(corners.uv, 6),
        corner_color=corners.color if corners.has_colors else np.zeros(1, np.float32),
        corner_light=p.corner_light, face_light=p.face_light,
        face_normal=per_corner(corners.face_normal, 3), material=per_corner(corners.material, 1, np.int32),
        facing=per_corner(p.facing, 1), mesh=mesh_of_triangle,
        materials=p.materials, lights=p.lights,
        texels=p.texels, level_table=p.level_table, texture_table=p.texture_table,
        **outputs)



def shading_variant_detail(buffers: dict, stats: np.ndarray) -> str:
    """Which compiled shading variant ran, and how many covered pixels it shaded (the report line)."""
    name, build = _kernels.lane_variant(buffers["ip"], buffers["materials"])
    covered = int(stats[L.S_PIXELS_SHADED])
    if name is None:
        return "lanes off (TESSERA_LANES=0): every pixel on the general path (double)"
    in_lanes = int(stats[L.S_LANE_PIXELS])
    share = 100.0 * in_lanes / covered if covered else 100.0
    return (f"{name.removeprefix('LANES_').lower()} in 8 float32 lanes ({build} build): {share:.1f} % of "
            f"{covered} covered pixels; the rest (anti-aliased edges, slivers, large uvs) on the general path (double)")


def threads_detail(threads: int) -> str:
    """How the frame's threads were had (the report line)."""
    pool = _kernels.pool_counts()
    if not pool["pooled"]:
        return f"{threads} per frame, started per call (TESSERA_POOL=0)"
    return f"{threads} per frame: the calling one and pooled workers ({pool['workers']} kept between frames)"


def render_pass(scene: Scene, settings: RenderSettings, *,
                progress: Optional[Callable[[float], None]] = None,
                cancel: Optional[Callable[[], bool]] = None,
                jitter: tuple = (0.0, 0.0)) -> Frame:
    """One rasterization pass: NONE or MSAA, optionally with a sub-pixel jitter."""
    p = prepare(scene, settings, cancel, jitter)
    report, corners, tris, threads = p.report, p.corners, p.tris, p.threads
    W, H = settings.width, settings.height
    tile_offsets, tile_triangles = p.tile_offsets, p.tile_triangles
    # The kernel writes every pixel of the region, background included, so the
    # outputs need no clearing unless a region leaves pixels to the background
    # (a clear is one more pass over every output byte). They come from the
    # workspace: a buffer is only handed out again once no Frame holds it.
    whole = settings.region is None or tuple(settings.region) == (0, 0, W, H)
    passes = settings.passes

    wanted = set(passes) | ({"depth"} if wants(DEPTH_PASSES, passes) else set()) | (
        {"mesh_index"} if wants(ID_PASSES, passes) else set()) | (
        {"sample_triangle"} if wants(SAMPLE_TRIANGLE_PASSES, passes) else set())

    def output(name, shape, dtype, clear):
        if name != "color" and name not in wanted:
            return np.zeros(1, dtype)
        out = WORKSPACE.empty(f"frame {name}", shape, dtype)
        if not whole:
            out[:] = clear
        return out

    color = output("color", (H, W, 4), np.float32, settings.background)
    depth = output("depth", (H, W), np.float32, np.inf)
    normal = output("normal", (H, W, 3), np.float32, 0)
    uv = output("uv", (H, W, 2), np.float32, 0)
    coverage = output("coverage", (H, W, settings.samples), np.int32, 0)
    mesh_index = output("mesh_index", (H, W), np.int32, L.MESH_NONE)
    sample_triangle = output("sample_triangle", (H, W, settings.samples), np.int32, L.TRIANGLE_NONE)
    # the kernel's id lut: each triangle's mesh, or for the triangle pass the triangle
    # itself (the map is the identity)
    ids_by_mesh = wants(ID_PASSES, passes) and len(corners) > 0
    mesh_of_triangle = _triangle_meshes(scene) if ids_by_mesh else np.zeros(1, np.int32)
    kernel_ids = (np.arange(len(corners), dtype=np.int32) if wants(TRIANGLE_ID_PASSES, passes) and len(corners)
                  else mesh_of_triangle)
    stats = np.zeros(L.STATS_COUNT, np.int64)
    buffers = kernel_buffers(p, sample_offsets(settings.samples), kernel_ids,
                             dict(out_color=color, out_depth=depth, out_normal=normal, out_uv=uv,
                                  out_coverage=coverage, out_pixel_id=mesh_index,
                                  out_sample_triangle=sample_triangle, stats=stats))
    ntiles = len(tile_offsets) - 1
    with report.stage("raster+shade") as st:
        if cancel is None and progress is None:
            _kernels.render_tiles(buffers, 0, ntiles)
        else:
            # Tiles in batches between polls, sized to take about BATCH_SECONDS
            # each: a few tiles a call would wake the pool's workers a hundred
            # times a frame and leave one idle at every batch's end; the first
            # batch measures how long a tile takes.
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
        st.detail = (f"{threads} threads, {settings.samples} sample(s)/pixel, "
                     f"{stats[L.S_SHADES]} shades for {stats[L.S_PIXELS_SHADED]} covered pixels")
    report.mark("shading variant", shading_variant_detail(buffers, stats))
    report.mark("threads", threads_detail(threads))
    if settings.samples == 1:
        report.skip("per-sample buffers", "anti-aliasing off: one sample per pixel, shaded in place")
    for name in PASSES:
        if name not in settings.passes:
            report.skip(f"{name} pass", "not requested")
    triangle = mesh = vector = None
    if wants(TRIANGLE_ID_PASSES, passes):
        triangle = mesh_index
        if {"mesh", "mesh_index"} & set(passes):
            mesh = np.where(triangle >= 0, mesh_of_triangle[np.maximum(triangle, 0)], L.MESH_NONE).astype(np.int32)
    elif {"mesh", "mesh_index"} & set(passes):
        mesh = mesh_index
    camera = scene.camera if tuple(jitter) == (0.0, 0.0) else jittered(scene.camera, *jitter, W, H)
    distance, position, mist = surface_passes(report, passes, depth, sample_triangle, corners.position, camera,
                                              p.origin, settings.region, scene.mist)
    if "vector" in passes:
        with report.stage("vector pass", describe_motion(scene)):
            vector = motion_vectors(scene, triangle, jitter)
    cryptomatte, crypto_types = None, asked(CRYPTOMATTE_PASSES, passes)
    if crypto_types:
        cryptomatte = CryptomatteSamples(
            sample_triangle, mesh_of_triangle if ids_by_mesh else _triangle_meshes(scene),
            corners.material if len(corners) else np.zeros(0, np.int32),
            tuple(m.name for m in scene.meshes), tuple(m.name for m in scene.materials),
            crypto_types, settings.cryptomatte_levels)
        report.mark("cryptomatte", f"{', '.join(crypto_types)}: each sample's visible triangle "
                                   f"({settings.samples} per pixel), ranked into {settings.cryptomatte_levels} "
                                   "levels when the layers are read")
    report.counters.update(
        triangles=len(corners), screen_triangles=len(tris),
        samples_tested=int(stats[L.S_SAMPLES_TESTED]), samples_written=int(stats[L.S_SAMPLES_WRITTEN]),
        shades=int(stats[L.S_SHADES]),
        raster_cpu_ms=round(stats[L.S_RASTER_NS] / 1e6, 2), shade_cpu_ms=round(stats[L.S_SHADE_NS] / 1e6, 2))
    return Frame(color=color,
                 depth=depth if "depth" in settings.passes else None,
                 normal=normal if "normal" in settings.passes else None,
                 uv=uv if "uv" in settings.passes else None,
                 report=report,
                 coverage=coverage if "coverage" in settings.passes else None,
                 mesh_index=mesh if "mesh_index" in settings.passes else None,
                 distance=distance, triangle=triangle if "triangle" in passes else None,
                 mesh=mesh if "mesh" in settings.passes else None, vector=vector, cryptomatte=cryptomatte,
                 position=position, mist=mist)
