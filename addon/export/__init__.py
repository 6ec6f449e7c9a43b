"""Scene export: a Blender depsgraph -> ``tessera.Scene``.

``export_scene(depsgraph)`` walks ``depsgraph.object_instances`` once:

* every geometry instance (objects, collection instances, geometry-node and
  particle instances) with a copy of ``instance.matrix_world``; the evaluated
  mesh (modifiers applied) is exported once per evaluated data block and
  shared by all its instances (one ``tessera.Mesh`` per instance, same arrays,
  its own matrix and material mapping). Curves, surfaces, text and metaballs
  arrive as the MESH instances of their evaluated geometry. Mirroring
  matrices are left to core, which flips the winding when det < 0. Objects
  with camera visibility off, and degenerate (zero-scale) instances, are
  skipped.
* lights (light.py: the watt conversion and its derivation),
* the camera, render size, render border (camera.py),
* the world -> ambient and background (world.py),
* materials (material.py: Principled mapping; textures.py: images, sequence
  and movie frames; texture_cache.py: what is kept between renders),
* missing UVs -> xatlas in a child process, cached; a box projection if it fails
  (uv_unwrap.py),
* the triangulation of quads and n-gons, kept between renders while the mesh's
  positions and faces stay equal (triangulation_cache.py).

Holdouts: an instance whose object (or, for an instance, its instancer) is a
holdout in the view layer (a holdout collection, or Object > Visibility >
Holdout) is drawn with a holdout material: it hides what is behind it and is
written as transparent black, as in Cycles and Eevee.

Not rendered, each with one warning naming the objects or the setting: point
clouds, volumes, hair curves and grease pencil objects; the faces of
volume-only materials (a Volume shader, no Surface: left out, never drawn
as a black box); motion blur (the
frame is one instant); depth of field (camera.py). A vertex that is not a
finite number drops the triangles that use it (one warning with the count and
the object), where the rest of the mesh still renders, as Blender's engines do.

Geometry is read with ``foreach_get`` into NumPy with no loop per vertex or
triangle (mesh.py). Anything that makes a render impossible (no camera, a
mesh core rejects) raises ``ValueError`` naming the object; anything
recoverable becomes a warning in ``Export.warnings``.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

import tessera

from . import camera as _camera
from . import material as _material
from . import mesh as _mesh
from . import texture_cache as _texture_cache
from . import uv_unwrap as _uv
from . import world as _world
from .instances import EVALUATION_STEP, VOLUME_ONLY, MaterialTable, Geometry, walk_instances
from .triangulation_cache import TRIANGULATIONS
from .uv_unwrap import TESSERA_OT_unwrap_xatlas, unwrap_mesh_with_xatlas

__all__ = ["Export", "export_scene", "unwrap_mesh_with_xatlas", "TESSERA_OT_unwrap_xatlas", "clear_caches"]

class Log:
    """Warnings and notes, each message once, in order."""

    def __init__(self):
        self.warnings: list = []
        self.notes: list = []
        self._seen: set = set()

    def warn(self, msg: str):
        if ("w", msg) not in self._seen:
            self._seen.add(("w", msg))
            self.warnings.append(msg)

    def note(self, msg: str):
        if ("n", msg) not in self._seen:
            self._seen.add(("n", msg))
            self.notes.append(msg)


@dataclass
class Export:
    scene: tessera.Scene          # meshes, materials, lights, camera, ambient
    width: int                    # final pixels: resolution_x * resolution_percentage / 100
    height: int
    background: tuple             # premultiplied linear RGBA: world colour with alpha 1, or (0,0,0,0) if transparent
    region: Optional[tuple]       # render border as (x0, y0, x1, y1) pixels, half-open, y up; None without border
    warnings: list = field(default_factory=list)   # user-facing problems
    notes: list = field(default_factory=list)      # informational
    seconds: float = 0.0                           # time taken
    object_pass_index: dict = field(default_factory=dict)   # Mesh.key -> its object's pass_index
    material_pass_index: list = field(default_factory=list)  # per scene material: its pass_index
    # the names Cycles' Cryptomatte hashes: Mesh.key -> its object's name (an instance's: the
    # instanced object's); per scene material, its Blender name (None: the default, a holdout)
    object_names: dict = field(default_factory=dict)
    material_names: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)    # seconds per step (see bench/export.py)


def clear_caches():
    """Forget cached textures, xatlas unwraps and triangulations."""
    _texture_cache.TEXTURES.clear()
    _uv.CACHE.clear()
    TRIANGULATIONS.clear()


def _uv_pass_requested(depsgraph) -> bool:
    layer = getattr(depsgraph, "view_layer_eval", None) or getattr(depsgraph, "view_layer", None)
    return bool(getattr(layer, "use_pass_uv", False))


def build_meshes(geometries: dict, all_uvs: bool, log, tm, unwrap: Optional[dict] = None,
                 cache: Optional[dict] = None):
    """([tessera.Mesh], triangle count): one mesh per use of each geometry.

    ``cache`` (geometry key -> (arrays, base tessera.Mesh)), kept by the
    caller between exports, skips reading and validating a geometry again:
    the caller drops the entries whose geometry changed."""
    meshes: list = []
    n_triangles = 0
    for key, g in geometries.items():
        cache_key = (key, g.mesh.name_full, g.need_uv or all_uvs, frozenset(g.uv_maps))
        cached = None if cache is None else cache.get(cache_key)
        if cached is None:
            arrays = _extract(g, all_uvs, log, tm, unwrap)
            base = None
        else:
            arrays, base = cached
        t = time.perf_counter()
        if arrays is None:
            continue
        made, base = _instances(g, arrays, log, base)
        if cache is not None and base is not None:
            cache[cache_key] = (arrays, base)
        n_triangles += len(arrays.triangles) * len(made)
        meshes.extend(made)
        tm.lap("tessera.Mesh", t)
    return meshes, n_triangles


def export_scene(depsgraph, *, uvs: Optional[bool] = None, cancel: Optional[Callable[[], bool]] = None,
                 status: Optional[Callable[[str], None]] = None, textures: bool = True) -> Export:
    """Translate an evaluated depsgraph into a tessera scene.

    ``uvs``: export UV layers for every mesh (True), only for meshes whose
    materials sample an image (False), or also when the view layer's UV pass
    is enabled (None, the default). ``cancel()`` is polled during an xatlas
    unwrap (True raises tessera.RenderCancelled), ``status(text)`` hears its
    progress. ``textures=False`` (a passes-only render) reads no image: a textured
    material keeps its socket's plain colour and asks for no UVs."""
    t0 = time.perf_counter()
    tm = _mesh.Timings()
    log = Log()
    scene = getattr(depsgraph, "scene_eval", None) or depsgraph.scene
    render = scene.render
    width, height = _camera.render_size(render)
    if width < 1 or height < 1:
        raise ValueError(f"scene '{scene.name}': render size {width}x{height} has no pixels")
    region = _camera.render_region(render, width, height)
    camera = _camera.export_camera(depsgraph, scene, width, height, log)
    radiance = _world.world_radiance(scene.world, log)
    background = (0.0, 0.0, 0.0, 0.0) if render.film_transparent else (*(float(c) for c in radiance), 1.0)
    all_uvs = _uv_pass_requested(depsgraph) if uvs is None else bool(uvs)
    if render.use_motion_blur:
        log.warn("motion blur is not rendered (Render Properties > Motion Blur is on): the frame shows one instant")
    t = tm.lap("camera, world", t0)

    _texture_cache.TEXTURES.drop_removed_images()
    table = MaterialTable(_material.MaterialConverter(log, frame=scene.frame_current, textures=textures))
    geometries, lights = walk_instances(depsgraph, table, log, tm)
    t = tm.lap("instances, lights, materials", t)
    tm["instances, lights, materials"] -= tm.get(EVALUATION_STEP, 0.0)
    unwrap = {"time_limit": _uv.time_limit_of(depsgraph.scene), "cancel": cancel, "progress": status}
    meshes, n_triangles = build_meshes(geometries, all_uvs, log, tm, unwrap)
    materials, converter = table.materials, table.converter

    t = time.perf_counter()
    try:
        tscene = tessera.Scene(meshes, materials, lights, camera, ambient=radiance, name=scene.name)
    except ValueError as e:
        raise ValueError(f"scene '{scene.name}': {e}") from None
    t = tm.lap("tessera.Scene", t)
    log.note(f"{len(meshes)} mesh instances of {sum(1 for g in geometries.values() if g.uses)} meshes, "
             f"{n_triangles} triangles, {len(lights)} lights, {len(materials)} materials; "
             f"textures: {converter.textures_read} read, {converter.textures_cached} from cache"
             + (f", {converter.textures_skipped} left unread (passes only)" if converter.textures_skipped else ""))
    object_pass_index = {k: v for g in geometries.values() for k, v in g.pass_index.items()}
    return Export(scene=tscene, width=width, height=height, background=background, region=region,
                  object_pass_index=object_pass_index, material_pass_index=list(table.pass_indices),
                  object_names={k: v for g in geometries.values() for k, v in g.object_names.items()},
                  material_names=list(table.names),
                  warnings=log.warnings, notes=log.notes, seconds=time.perf_counter() - t0, timings=dict(tm))


def _extract(g: Geometry, all_uvs: bool, log, tm=None, unwrap: Optional[dict] = None):
    names = {n for n in g.uv_maps if n}
    uv_name = None
    if len(names) == 1:
        uv_name = next(iter(names))
        if uv_name not in g.mesh.uv_layers:
            log.warn(f"mesh '{g.name}': UV map '{uv_name}' named by its material does not exist; "
                     "the active render UV map is used")
            uv_name = None
    elif len(names) > 1:
        log.warn(f"mesh '{g.name}': its materials name different UV maps {sorted(names)}; "
                 "the active render UV map is used for all")
    try:
        arrays = _mesh.extract(g.mesh, g.name, g.need_uv or all_uvs, uv_name, tm, warn=log.warn, cache_key=g.name)
    except (RuntimeError, KeyError, TypeError) as e:
        raise ValueError(f"object '{g.name}': its mesh data cannot be read ({e})") from None
    if arrays is not None and g.need_uv and arrays.uvs is None:
        t = time.perf_counter()
        positions, key_positions, mode = _uv.unwrap_inputs(g.mesh, g.rest, arrays.positions)
        result = _uv.unwrap(g.name, positions, arrays.triangles, key_positions, mode, **(unwrap or {}))
        arrays.uvs = result.uvs
        result.report(g.name, log)
        if tm is not None:
            tm.lap("xatlas", t)
    return arrays


def _instances(g: Geometry, arrays, log, base=None) -> tuple:
    """(one tessera.Mesh per use, the validated base mesh): the base is
    validated by core once (or given, from a cache), the others share its arrays."""
    out = []
    by_lut: dict = {}
    n_tri = len(arrays.triangles)
    for matrix, lut, name, key in g.uses:
        if not np.isfinite(matrix).all() or abs(np.linalg.det(matrix[:3, :3])) < 1e-300:
            log.note(f"object '{name}' has a degenerate transform (zero scale): skipped")
            continue
        mi = by_lut.get(lut)
        if mi is None:
            if arrays.slots is None:
                mi = np.full(n_tri, lut[0], np.int32)
            else:
                mi = np.asarray(lut, np.int32)[arrays.slots]  # slots are clamped to the slot count
            by_lut[lut] = mi
        if VOLUME_ONLY in lut:
            # faces of a volume-only slot left out: a mesh of its own, never the shared base
            kept = mi != VOLUME_ONLY
            if kept.any():
                out.append(_mesh_of(arrays, name, matrix, key, mi, kept))
            continue
        if base is None:
            base = _mesh_of(arrays, name, matrix, key, mi)
            out.append(base)
            continue
        m = copy.copy(base)   # no second validation of the shared arrays
        m.name, m.matrix, m.material_indices, m.key = name, matrix, mi, key
        out.append(m)
    return out, base


def _mesh_of(arrays, name, matrix, key, material_indices, faces=slice(None)):
    """A validated tessera.Mesh of ``arrays``' ``faces``."""
    try:
        return tessera.Mesh(arrays.positions, arrays.triangles[faces], name=name, normals=arrays.normals[faces],
                            uvs=None if arrays.uvs is None else arrays.uvs[faces],
                            material_indices=material_indices[faces], matrix=matrix, key=key)
    except ValueError as e:
        raise ValueError(f"object '{name}': {e}") from None
