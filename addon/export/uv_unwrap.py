"""Missing UVs: xatlas unwraps, cached per mesh content; and the "Unwrap with xatlas" operator.

At render time (``corner_uvs``) a mesh whose material samples an image but
which has no UV layer is unwrapped with ``xatlas.parametrize`` on its
evaluated triangles. xatlas keeps the triangle order and returns, per output
vertex, the input vertex it came from (``vmapping``) and its UV in [0, 1];
``uvs[indices]`` is then the per-corner UV of each original triangle. The
user's mesh is never touched: the UVs live only in the exported
``tessera.Mesh`` and in a cache keyed on the mesh's name, vertex and triangle
counts and a BLAKE2 hash of its positions and triangles, so an unchanged mesh
is not unwrapped again (xatlas takes seconds on large meshes) and any edit,
modifier change or animation frame that moves a vertex gives a new key.

``unwrap_mesh_with_xatlas(mesh)`` writes the same unwrap into a UV layer named
"xatlas" (made active for editing and rendering) only when asked, through the
operator ``TESSERA_OT_unwrap_xatlas`` (``tessera.unwrap_xatlas``). A UV layer
is per corner while xatlas cuts charts per triangle: when a chart seam runs
through a quad or n-gon, that face's corners cannot hold both sides and the
operator reports how many faces were affected.
"""
from __future__ import annotations

import hashlib

import bpy
import numpy as np

from . import mesh as mesh_io
from .cache import LruCache

LAYER_NAME = "xatlas"


CACHE = LruCache(capacity=16)


def content_key(name: str, positions: np.ndarray, triangles: np.ndarray) -> tuple:
    h = hashlib.blake2b(digest_size=16)
    h.update(np.ascontiguousarray(positions, np.float32).data)
    h.update(np.ascontiguousarray(triangles, np.int32).data)
    return (name, len(positions), len(triangles), h.hexdigest())


def unwrap_triangles(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """(T, 3, 2) float32 per-corner UVs in [0, 1] from xatlas, triangle order kept."""
    import xatlas

    pos = np.ascontiguousarray(positions, np.float32)
    tri = np.ascontiguousarray(triangles, np.uint32)
    vmapping, indices, uvs = xatlas.parametrize(pos, tri)
    indices = np.asarray(indices, np.intp).reshape(-1, 3)
    if indices.shape != tri.shape or not np.array_equal(np.asarray(vmapping)[indices], tri):
        raise RuntimeError("xatlas returned triangles that do not match the input")
    out = np.asarray(uvs, np.float32)[indices]
    np.clip(out, 0.0, 1.0, out=out)
    return out


def corner_uvs(name: str, positions: np.ndarray, triangles: np.ndarray, cache: LruCache = CACHE):
    """(uvs, cached?) for a mesh without UVs."""
    key = content_key(name, positions, triangles)
    uvs = cache.get(key)
    if uvs is not None:
        return uvs, True
    uvs = unwrap_triangles(positions, triangles)
    cache.put(key, uvs)
    return uvs, False


def _unwrap(mesh) -> dict:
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
    tri_uv = unwrap_triangles(positions, triangles)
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
    return {"triangles": n_tri, "torn_faces": torn_faces}


def unwrap_mesh_with_xatlas(mesh) -> None:
    """Unwrap ``mesh`` (a bpy Mesh, original data) with xatlas into a UV layer named "xatlas".

    The layer is created (or overwritten) and made the active and the active
    render UV layer."""
    _unwrap(mesh)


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
            info = _unwrap(obj.data)
        except ImportError:
            self.report({"ERROR"}, "xatlas is not installed")
            return {"CANCELLED"}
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
