"""The vectorized front end of one rasterization pass, stage by stage, each with its typed
result: transform (Transformed), clip and setup (ScreenSetup), bin (Bins), then what the
resolve reads (ResolveInputs: textures, materials, lights, per-vertex or per-face light).
Every choice a stage makes is a decision in the report's plan (plan.py)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from . import _kernels
from . import limits as L
from .budget import available_threads, check_budget, memory_parts
from .frame import RenderCancelled
from .passes import kernel_flags
from .plan import Reason, Stage
from .raster import ScreenTriangles, bin_triangles, setup_screen_triangles, tile_grid
from .report import RenderReport
from .scene import Camera, RenderSettings, Scene
from .shade import light_points, pack_lights, pack_materials
from .texture import pack_textures
from .transform import Corners, assemble_corners
from .workspace import WORKSPACE

MIP_FILTERS = {"TRILINEAR", "ANISOTROPIC"}


@dataclass(frozen=True)
class Transformed:
    camera: Camera          # the pass's own, with its jitter
    origin: np.ndarray      # everything the kernel sees is relative to it (the camera's position)
    corners: Corners


@dataclass(frozen=True)
class ScreenSetup:
    tris: ScreenTriangles
    cuts: int               # planes crossed, over every triangle
    clipped: int            # triangles clipped in homogeneous space


@dataclass(frozen=True)
class Bins:
    tile_offsets: np.ndarray
    tile_triangles: np.ndarray


@dataclass(frozen=True)
class ResolveInputs:
    """What the per-pixel resolve reads besides the triangles: textures, records and precomputed light."""
    textures: list
    texture_index: dict
    texels: np.ndarray
    level_table: np.ndarray
    texture_table: np.ndarray
    need_uv_derivatives: bool
    materials: np.ndarray
    lights: np.ndarray
    n_lights: int
    has_colors: bool
    facing: np.ndarray
    corner_light: np.ndarray
    face_light: np.ndarray


@dataclass(frozen=True)
class Prepared:
    """Everything the per-pixel stages read, built by the vectorized front end."""
    scene: Scene
    settings: RenderSettings
    report: RenderReport
    threads: int
    transformed: Transformed
    screen: ScreenSetup
    bins: Bins
    resolve: ResolveInputs
    ip: np.ndarray
    fp: np.ndarray

    @property
    def corners(self) -> Corners:
        return self.transformed.corners

    @property
    def origin(self) -> np.ndarray:
        return self.transformed.origin

    @property
    def tris(self) -> ScreenTriangles:
        return self.screen.tris


def jittered(camera: Camera, dx: float, dy: float, width: int, height: int) -> Camera:
    """The camera with its image shifted by (dx, dy) pixels (y up): a translation
    in NDC applied after the projection, so every sample moves by the same
    sub-pixel offset (SSAA ground truth and TAA sub-frames)."""
    shift = np.eye(4)
    shift[0, 3], shift[1, 3] = 2.0 * dx / width, 2.0 * dy / height
    return Camera(camera.view, shift @ camera.projection, name=camera.name)


def pass_camera(scene: Scene, settings: RenderSettings, jitter: tuple) -> Camera:
    if tuple(jitter) == (0.0, 0.0):
        return scene.camera
    return jittered(scene.camera, *jitter, settings.width, settings.height)


def transform(scene, settings, report, camera, threads) -> Transformed:
    # Everything the kernel sees is relative to the camera: float32 then keeps
    # its precision where the image is, even for worlds far from the origin.
    origin = camera.position
    view_rel = camera.view.copy()
    view_rel[:3, 3] += view_rel[:3, :3] @ origin
    with report.timed("transform", Stage.TRANSFORM) as decision:
        corners = assemble_corners(scene, camera.projection @ view_rel, origin, camera, threads)
        decision.facts.update(triangles=len(corners), averaged_normals=corners.computed_normals)
        if corners.repaired_normals:
            report.warnings.append(f"{corners.repaired_normals} zero-length normals replaced by face normals")
    return Transformed(camera, origin, corners)


def setup(settings, report, transformed, threads) -> ScreenSetup:
    """Clipping (within setup: it runs on the triangles setup finds crossing a plane) and setup."""
    corners = transformed.corners
    with report.timed("setup", Stage.SETUP) as decision:
        tris, cuts, clipped = setup_screen_triangles(corners.clip_vertices, corners.corner_vertex, settings.width,
                                                     settings.height, settings.backface_culling, settings.region,
                                                     threads)
        decision.facts.update(on_screen=len(tris), degenerate=tris.degenerate, culled=tris.culled,
                              offscreen=tris.offscreen)
    if clipped:
        report.decide("clip", Stage.CLIP, Reason.TRIANGLES_CROSS, cuts=cuts, crossing=clipped)
    else:
        report.decide("clip", Stage.CLIP, Reason.NOTHING_CROSSES)
    return ScreenSetup(tris, cuts, clipped)


def bin_tiles(settings, report, screen, threads) -> Bins:
    with report.timed("bin", Stage.BIN) as decision:
        offsets, triangles = bin_triangles(screen.tris, settings.width, settings.height, threads)
        decision.facts.update(pairs=int(offsets[-1]), tiles=len(offsets) - 1)
    return Bins(offsets, triangles)


def _used_materials(scene, corners, tris) -> list:
    if len(scene.materials) == 1:
        return [0] if len(tris) else []
    return [int(i) for i in np.nonzero(np.bincount(corners.material[tris.orig], minlength=len(scene.materials)))[0]]


def _textures(scene, settings, report, used):
    """The distinct textures the visible materials sample, and their filters."""
    textured = [scene.materials[i] for i in used if scene.materials[i].texture is not None]
    if not settings.color:
        report.decide("texture", Stage.RESOLVE, Reason.PASSES_ONLY, textured=len(textured))
        return [], set()
    if not textured:
        report.decide("texture", Stage.RESOLVE, Reason.NO_VISIBLE_TEXTURE)
        return [], set()
    return list({id(m.texture): m.texture for m in textured}.values()), {m.filter or settings.texture_filter
                                                                         for m in textured}


def _lighting(scene, settings, report, used, corners, lit) -> None:
    if not settings.color:
        # the kernel's unlit path: one multiply-add per pixel, the least it can write into Combined
        report.decide("passes only", Stage.RESOLVE, Reason.REQUESTED, passes=tuple(settings.passes))
        report.decide("lighting", Stage.RESOLVE, Reason.PASSES_ONLY)
        if corners.has_colors:
            report.decide("vertex colours", Stage.RESOLVE, Reason.PASSES_ONLY)
    elif not lit:
        report.decide("lighting", Stage.RESOLVE, Reason.UNLIT)
    elif not scene.lights:
        report.decide("light loop", Stage.RESOLVE, Reason.NO_LIGHTS)
    if lit and scene.lights and settings.skip_unused:
        no_spec = [scene.materials[i].name for i in used if not (scene.materials[i].ks > 0).any()]
        if no_spec:
            report.decide("specular", Stage.RESOLVE, Reason.NO_SPECULAR, materials=no_spec)


def _light_at_points(settings, report, corners, materials, lights, ip, fp, facing):
    """Gouraud's per-corner or flat's per-face Blinn-Phong, before the per-pixel stages."""
    corner_light = np.zeros((1, 18), np.float32)
    face_light = np.zeros((1, 6), np.float32)
    step = "vertex lighting" if settings.shading == "GOURAUD" else "face lighting"
    with report.timed(step, Stage.SETUP, Reason.NEEDED) as decision:
        shin = materials[corners.material, L.MAT_SHININESS].copy()
        shin[materials[corners.material, L.MAT_HAS_SPECULAR] == 0] = -1
        if settings.shading == "GOURAUD":
            n = corners.normal.reshape(-1, 3, 3) * facing[:, None, None]
            corner_light = light_points(_kernels, ip, fp, lights, corners.position.reshape(-1, 3),
                                        n.reshape(-1, 3), np.repeat(shin, 3)).reshape(-1, 18)
            decision.facts["points"] = 3 * len(corners)
        else:
            # summed in float64: three float32 corners add exactly there, so the
            # centroid (and the face's colour) does not depend on the corners' order,
            # as a float32 mean does in its last bit
            centroid = corners.position.reshape(-1, 3, 3).sum(axis=1, dtype=np.float64) / 3
            face_light = light_points(_kernels, ip, fp, lights, centroid, corners.face_normal * facing[:, None], shin)
            decision.facts["points"] = len(corners)
    return corner_light, face_light


def _frame_params(scene, settings, origin, n_lights, has_textures, has_colors, need_uv_derivatives, threads):
    ip = np.zeros(L.INT_PARAMS, np.int32)
    fp = np.zeros(L.FLOAT_PARAMS, np.float32)
    tiles_x, tiles_y = tile_grid(settings.width, settings.height)
    ip[L.P_WIDTH], ip[L.P_HEIGHT], ip[L.P_SAMPLES] = settings.width, settings.height, settings.samples
    ip[L.P_TILES_X], ip[L.P_TILES_Y] = tiles_x, tiles_y
    # passes only: the kernel's unlit path
    ip[L.P_LIGHTING] = L.LIGHTING_CODES[settings.lighting if settings.color else "UNLIT"]
    ip[L.P_SHADING] = L.SHADING_CODES[settings.shading]
    ip[L.P_N_LIGHTS], ip[L.P_N_MATERIALS], ip[L.P_THREADS] = n_lights, len(scene.materials), threads
    ip[L.P_HAS_TEXTURES], ip[L.P_HAS_COLORS] = has_textures, has_colors
    ip[L.P_NEED_UV_DERIVATIVES] = need_uv_derivatives
    ip[L.P_TWO_SIDED] = settings.two_sided
    ip[L.P_ORTHOGRAPHIC] = scene.camera.orthographic
    for flag, on in kernel_flags(settings.passes).items():
        ip[getattr(L, flag)] = on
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


def prepare(scene: Scene, settings: RenderSettings, cancel: Optional[Callable[[], bool]] = None,
            jitter: tuple = (0.0, 0.0)) -> Prepared:
    """Check the budget, then transform, clip, set up and bin (NumPy), and pack materials,
    lights and textures for the kernel. ``cancel`` is polled between stages; ``jitter``
    shifts the image by a sub-pixel offset."""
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
    transformed = transform(scene, settings, report, pass_camera(scene, settings, jitter), threads)
    check_cancel()
    screen = setup(settings, report, transformed, threads)
    check_cancel()
    bins = bin_tiles(settings, report, screen, threads)
    resolve, ip, fp = resolve_inputs(scene, settings, report, transformed, screen, threads)
    return Prepared(scene, settings, report, threads, transformed, screen, bins, resolve, ip, fp)


def resolve_inputs(scene, settings, report, transformed, screen, threads):
    """The textures the visible materials sample, the material and light records, the frame's
    parameters and the light computed per corner (Gouraud) or per face (flat)."""
    corners, origin = transformed.corners, transformed.origin
    used = _used_materials(scene, corners, screen.tris)
    textures, filters = _textures(scene, settings, report, used)
    texture_index = {id(t): i for i, t in enumerate(textures)}
    if textures:
        with report.timed("texture", Stage.RESOLVE, Reason.NEEDED, textures=len(textures)):
            texels, level_table, texture_table = pack_textures(textures)
        if not (filters & MIP_FILTERS) and settings.skip_unused:
            report.decide("uv derivatives", Stage.RESOLVE, Reason.NO_MIP_FILTER, filters=sorted(filters))
        else:
            report.decide("uv derivatives", Stage.RESOLVE, Reason.NEEDED)
    else:
        texels, level_table, texture_table = pack_textures([])
    need_uv_derivatives = bool(textures) and (bool(filters & MIP_FILTERS) or not settings.skip_unused)

    materials = pack_materials(scene.materials, texture_index, settings.texture_filter, settings.skip_unused)
    lit = settings.lighting == "BLINN_PHONG" and settings.color
    n_lights = len(scene.lights) if lit else 0
    lights = pack_lights(scene.lights, origin)
    has_colors = corners.has_colors and settings.color
    ip, fp = _frame_params(scene, settings, origin, n_lights, bool(textures), has_colors, need_uv_derivatives,
                           threads)
    _lighting(scene, settings, report, used, corners, lit)

    facing = corners.facing if settings.two_sided else np.ones(len(corners), np.float32)
    corner_light, face_light = np.zeros((1, 18), np.float32), np.zeros((1, 6), np.float32)
    if lit and scene.lights and settings.shading != "PHONG":
        corner_light, face_light = _light_at_points(settings, report, corners, materials, lights, ip, fp, facing)
    return (ResolveInputs(textures, texture_index, texels, level_table, texture_table, need_uv_derivatives,
                          materials, lights, n_lights, has_colors, facing, corner_light, face_light), ip, fp)
