"""Missing UVs: an xatlas unwrap in a child process, cached by topology and rest positions; the operator.

Unwrap
------
A mesh whose material samples an image but which has no UV layer is unwrapped
with ``xatlas.parametrize`` on its evaluated triangles, in a child process
(``unwrap_process.py``): a crash inside xatlas (it segfaults on some meshes),
a stall or Esc costs only the unwrap, never Blender. The render polls it: Esc
cancels the render, the status line shows "unwrapping 'Suzanne' with xatlas
(12 s)", and past ``scene.tessera.unwrap_time_limit`` seconds (Render
Properties > Textures > Unwrap Time Limit, default 60) the child is killed.
xatlas keeps the triangle order and returns per-corner UVs in [0, 1]. The
user's mesh is never touched: the UVs live only in the exported
``tessera.Mesh``.

Fallback: box projection
------------------------
When xatlas is missing, crashes, fails or runs out of time, the render goes on
with a warning and a box projection (``box_projection``): each triangle is
projected along the axis its normal is closest to, onto the other two axes,
seen from outside (+X: (y, z); -X: (-y, z); +Y: (-x, z); -Y: (x, z);
+Z: (x, y); -Z: (x, -y)), offset by the bounding box's minimum and divided by
its largest side, so the UVs lie in [0, 1] with the texture's aspect kept.
Deterministic: the same mesh always gets the same UVs.

Which positions, which key
--------------------------
Deforming a mesh must not change its UVs, so the unwrap and its key follow the
mesh's rest state, not the frame:

* the key hashes the evaluated triangles (the topology) and the vertex
  positions of the *original* Mesh datablock (``obj.original.data``; shape
  keys, armatures and other deformations do not change it), with the xatlas
  version and ``uv_store.FORMAT``;
* when the evaluated mesh has the original's vertices and face corners
  (deform-only modifiers, shape keys), xatlas gets the original positions:
  the result does not depend on which frame renders first;
* otherwise (Subdivision and other modifiers that change the topology)
  xatlas gets the evaluated positions of the first frame unwrapped, and the
  key keeps that unwrap for the whole animation;
* meshes with no original Mesh (curves, text, generated geometry) are keyed
  by their evaluated positions.

Results are kept in memory (``CACHE``, at most ``MEMORY_BYTES``) and on disk
(``DISK``, at most ``DISK_BYTES``, oldest dropped) in the extension's user
folder (``bpy.utils.extension_path_user(<add-on>, path="uv_cache")``), or,
when the add-on does not run as an extension, in
``$XDG_CACHE_HOME/tessera/uv_cache`` (``~/.cache/tessera/uv_cache``). A
damaged cache file is ignored with a note and written again. A failed unwrap
is remembered, with its box projection, for the rest of the session (memory
only): later frames do not wait for it again; a time-out is retried once the
limit is raised, a missing xatlas once it is installed.

Operator
--------
``unwrap_mesh_with_xatlas(mesh)`` writes the same unwrap into a UV layer named
"xatlas" (made active for editing and rendering) only when asked, through the
operator ``TESSERA_OT_unwrap_xatlas`` (``tessera.unwrap_xatlas``), also in the
child process and through the cache. A UV layer is per corner while xatlas
cuts charts per triangle: when a chart seam runs through a quad or n-gon, that
face's corners cannot hold both sides and the operator reports how many faces
were affected.
"""
from __future__ import annotations

import hashlib
import os
import time
from dataclasses import dataclass, field
from typing import Callable, NamedTuple, Optional

import bpy
import numpy as np

from . import mesh as mesh_io
from .unwrap_process import UnwrapFailed, UnwrapTimedOut, XatlasMissing, run_unwrap, xatlas_available, xatlas_version
from .uv_store import FORMAT, DiskStore, MemoryStore

LAYER_NAME = "xatlas"
DEFAULT_TIME_LIMIT = 60.0
MEMORY_BYTES = 256 * 2**20
DISK_BYTES = 512 * 2**20
LIMIT_SETTING = "Render Properties > Textures > Unwrap Time Limit"


def cache_folder() -> Optional[str]:
    """The on-disk cache's folder (created), None if it cannot be made."""
    addon_root = (__package__ or "").rpartition(".addon")[0]     # bl_ext.<repo>.tessera
    try:
        return bpy.utils.extension_path_user(addon_root, path="uv_cache", create=True)
    except (ValueError, AttributeError, OSError):
        pass
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    folder = os.path.join(base, "tessera", "uv_cache")
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError:
        return None
    return folder


CACHE = MemoryStore(MEMORY_BYTES)
DISK = DiskStore(cache_folder, DISK_BYTES)


class Failure(NamedTuple):
    kind: str            # "missing", "timeout" or "failed"
    reason: str
    time_limit: float

    @property
    def hint(self) -> str:
        return f" ({LIMIT_SETTING} gives xatlas longer)" if self.kind == "timeout" else ""

    def worth_retrying(self, time_limit: float) -> bool:
        return ((self.kind == "timeout" and time_limit > self.time_limit)
                or (self.kind == "missing" and xatlas_available()))


@dataclass
class Unwrapped:
    uvs: np.ndarray                    # (T, 3, 2) float32 in [0, 1]
    source: str                        # "memory", "disk", "xatlas", "fallback" or "box (viewport)"
    seconds: float = 0.0
    failure: Optional[Failure] = None  # why the fallback was used
    earlier: bool = False              # the failure is remembered from an earlier render
    notes: list = field(default_factory=list)

    def report(self, name: str, log) -> None:
        for note in self.notes:
            log.note(note)
        if self.source == "fallback":
            when = "earlier in this session " if self.earlier else ""
            log.warn(f"mesh '{name}' has an image texture but no UVs, and {when}{self.failure.reason}: "
                     f"it is textured with a box projection instead{self.failure.hint}")
            return
        if self.source == "box (viewport)":
            log.note(f"mesh '{name}' has an image texture but no UVs: the viewport shows a box projection "
                     "until a render (F12) or Tessera's Unwrap unwraps it with xatlas")
            return
        how = {"memory": "cached", "disk": "cached on disk"}.get(self.source, f"{self.seconds:.2f} s")
        log.note(f"mesh '{name}' had no UVs: unwrapped with xatlas ({how})")


def box_projection(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(T, 3, 2) float32 UVs in [0, 1]: each triangle projected along its dominant normal axis."""
    p = np.nan_to_num(np.asarray(positions, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    corners = p[np.asarray(triangles, np.intp)]                        # (T, 3, 3)
    lo = corners.reshape(-1, 3).min(axis=0) if len(corners) else np.zeros(3)
    span = float(np.ptp(corners.reshape(-1, 3), axis=0).max()) if len(corners) else 0.0
    q = (corners - lo) / (span if span > 0 else 1.0)                   # in [0, 1] per axis
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    axis = np.abs(normal).argmax(axis=1)
    positive = normal[np.arange(len(normal)), axis] >= 0
    x, y, z = q[..., 0], q[..., 1], q[..., 2]
    u = np.select([axis[:, None] == 0, axis[:, None] == 1], [y, x], x)
    v = np.where(axis[:, None] == 2, y, z)
    # seen from outside: mirror u on +Y and -X faces, v on -Z faces
    flip_u = ((axis == 0) & ~positive) | ((axis == 1) & positive)
    u = np.where(flip_u[:, None], 1.0 - u, u)
    v = np.where(((axis == 2) & ~positive)[:, None], 1.0 - v, v)
    return np.clip(np.stack([u, v], axis=-1), 0.0, 1.0).astype(np.float32)


def unwrap_key(triangles: np.ndarray, key_positions: np.ndarray, mode: str) -> str:
    topology = hashlib.blake2b(np.ascontiguousarray(triangles, np.int32).data, digest_size=16).hexdigest()
    rest = hashlib.blake2b(np.ascontiguousarray(key_positions, np.float32).data, digest_size=16).hexdigest()
    h = hashlib.blake2b(digest_size=20)
    h.update(f"{FORMAT} xatlas {xatlas_version()} {mode} {len(triangles)} {len(key_positions)} "
             f"{topology} {rest}".encode())
    return h.hexdigest()


def unwrap(name: str, positions: np.ndarray, triangles: np.ndarray, key_positions: np.ndarray,
           mode: str = "rest", *, time_limit: float = DEFAULT_TIME_LIMIT,
           cancel: Optional[Callable[[], bool]] = None,
           progress: Optional[Callable[[str], None]] = None, run_xatlas: bool = True) -> Unwrapped:
    """UVs for ``triangles``: cached, else from xatlas on ``positions``, else the box projection.

    ``key_positions`` (the rest positions) and ``mode`` ("rest" or
    "evaluated": which positions xatlas sees) enter the key with the
    triangles. Raises tessera.RenderCancelled when ``cancel()`` says so.
    ``run_xatlas=False`` (the viewport, on Blender's UI thread): a cached
    unwrap or, without one, the box projection, remembered nowhere, so that a
    render still unwraps."""
    key = unwrap_key(triangles, key_positions, mode)
    hit = CACHE.get(key)
    if hit is not None:
        uvs, failure = hit
        if failure is None:
            return Unwrapped(uvs, "memory")
        if not failure.worth_retrying(time_limit):
            return Unwrapped(uvs, "fallback", failure=failure, earlier=True)
    notes = []
    uvs, problem = DISK.load(key, len(triangles))
    if problem:
        notes.append(problem)
    if uvs is not None:
        CACHE.put(key, (uvs, None))
        return Unwrapped(uvs, "disk", notes=notes)
    if not run_xatlas:
        return Unwrapped(box_projection(positions, triangles), "box (viewport)", notes=notes)
    t = time.perf_counter()
    try:
        uvs = run_unwrap(positions, triangles, name, time_limit=time_limit, cancel=cancel, progress=progress)
    except XatlasMissing as e:
        failure = Failure("missing", "xatlas is not installed" if "not installed" in str(e)
                          else f"xatlas cannot be loaded ({e})", time_limit)
    except UnwrapTimedOut:
        failure = Failure("timeout", f"the xatlas unwrap took longer than the time limit of {time_limit:g} s",
                          time_limit)
    except UnwrapFailed as e:
        failure = Failure("failed", f"the xatlas unwrap failed: {e}", time_limit)
    else:
        CACHE.put(key, (uvs, None))
        problem = DISK.store(key, uvs)
        if problem:
            notes.append(problem)
        return Unwrapped(uvs, "xatlas", seconds=time.perf_counter() - t, notes=notes)
    fallback = box_projection(positions, triangles)
    CACHE.put(key, (fallback, failure))
    return Unwrapped(fallback, "fallback", failure=failure, notes=notes)


def rest_mesh(obj):
    """The original Mesh datablock behind an evaluated object, if it has one."""
    original = getattr(obj, "original", None)
    data = getattr(original, "data", None)
    return data if isinstance(data, bpy.types.Mesh) else None


def unwrap_inputs(mesh, rest, positions: np.ndarray):
    """(positions for xatlas, positions for the key, mode) of an evaluated mesh and its original."""
    if rest is None:
        return positions, positions, "evaluated"
    rest_positions = mesh_io.read_positions(rest)
    if (len(rest_positions) == len(positions) and len(rest.loops) == len(mesh.loops)
            and np.array_equal(mesh_io.read_corner_verts(rest), mesh_io.read_corner_verts(mesh))):
        return rest_positions, rest_positions, "rest"
    return positions, rest_positions, "evaluated"


def time_limit_of(scene) -> float:
    return float(getattr(getattr(scene, "tessera", None), "unwrap_time_limit", DEFAULT_TIME_LIMIT))


def _unwrap(mesh, time_limit: float = DEFAULT_TIME_LIMIT) -> dict:
    if not len(mesh.polygons):
        raise ValueError(f"mesh '{mesh.name}' has no faces to unwrap")
    mesh.calc_loop_triangles()
    positions = mesh_io.read_positions(mesh)
    corner_verts = mesh_io.read_corner_verts(mesh)
    n_tri = len(mesh.loop_triangles)
    tri_face = np.empty(n_tri, np.int32)
    mesh.loop_triangle_polygons.foreach_get("value", tri_face)
    loops = mesh_io.triangle_corners(mesh, tri_face, corner_verts, positions)
    triangles = corner_verts[loops]
    result = unwrap(mesh.name, positions, triangles, positions, "rest", time_limit=time_limit)
    if result.source == "fallback":
        raise RuntimeError(f"mesh '{mesh.name}': {result.failure.reason}; no UV layer written{result.failure.hint}")
    tri_uv = result.uvs
    corner_uv = np.zeros((len(corner_verts), 2), np.float32)
    corner_uv[loops.reshape(-1)] = tri_uv.reshape(-1, 2)
    torn = np.abs(corner_uv[loops] - tri_uv).max(axis=(1, 2)) > 1e-6
    torn_faces = int(len(np.unique(tri_face[torn])))
    layer = mesh.uv_layers.get(LAYER_NAME)
    if layer is None:
        layer = mesh.uv_layers.new(name=LAYER_NAME, do_init=False)
        if layer is None:
            raise ValueError(f"mesh '{mesh.name}' cannot take another UV layer (Blender allows 8)")
    mesh.attributes[layer.name].data.foreach_set("vector", corner_uv.reshape(-1))
    mesh.uv_layers.active = layer
    layer.active_render = True
    mesh.update()
    return {"triangles": n_tri, "torn_faces": torn_faces, "notes": result.notes}


def unwrap_mesh_with_xatlas(mesh, time_limit: float = DEFAULT_TIME_LIMIT) -> None:
    """Unwrap ``mesh`` (a bpy Mesh, original data) with xatlas into a UV layer named "xatlas".

    The layer is created (or overwritten) and made the active and the active
    render UV layer. RuntimeError (with the reason) when xatlas is missing,
    crashes, fails or runs past ``time_limit`` seconds."""
    _unwrap(mesh, time_limit)


class TESSERA_OT_unwrap_xatlas(bpy.types.Operator):
    """Unwrap the active mesh with xatlas into a new UV layer named "xatlas\""""
    bl_idname = "tessera.unwrap_xatlas"
    bl_label = "Unwrap with xatlas"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "MESH"

    def execute(self, context):
        obj = context.active_object
        editing = obj.mode == "EDIT"
        if editing:
            bpy.ops.object.mode_set(mode="OBJECT")
        try:
            info = _unwrap(obj.data, time_limit_of(context.scene))
        except (ValueError, RuntimeError) as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        finally:
            if editing:
                bpy.ops.object.mode_set(mode="EDIT")
        msg = f"'{obj.data.name}': {info['triangles']} triangles unwrapped into UV layer '{LAYER_NAME}'"
        if info["torn_faces"]:
            msg += (f"; {info['torn_faces']} faces are cut by a chart seam and may look stretched "
                    "(triangulate them for exact UVs)")
        self.report({"INFO"}, msg)
        return {"FINISHED"}
