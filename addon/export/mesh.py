"""Geometry: an evaluated Blender mesh -> NumPy arrays for ``tessera.Mesh``.

Everything is read with ``foreach_get`` into preallocated arrays, from the
data layers that Blender exposes as raw arrays (fast), never from the RNA
collections that go through a getter per element (slow):

==============================  =========================================  =======
what                            read from                                  1M tris
==============================  =========================================  =======
positions                       ``attributes['position']`` ("vector")     ~0.5 ms
corner -> vertex                ``attributes['.corner_vert']`` ("value")  ~0.6 ms
triangle -> face                ``loop_triangle_polygons`` ("value")      ~0.3 ms
corner normals                  ``corner_normals`` ("vector")             ~3 ms
UVs                             ``attributes[<uv layer>]`` ("vector")     ~1 ms
face material index             ``attributes['material_index']``          ~1 ms
==============================  =========================================  =======

whereas ``loop_triangles.foreach_get("loops")`` alone takes ~90 ms and
``uv_layers[..].data.foreach_get("uv")`` ~200 ms per million.

The corners of each loop triangle are therefore rebuilt in NumPy from the
triangle -> face map, exactly as Blender's tessellation makes them
(``blenkernel/intern/mesh_tessellate.cc``): faces' corners are contiguous and
in face order, face ``f`` owns triangles ``start(f) - 2f ...``; a triangle is
(0, 1, 2); a quad is (0, 1, 2) + (0, 2, 3), or (0, 1, 3) + (1, 2, 3) when the
two halves of the first split face away from each other (the same float32
test as Blender's ``is_quad_flip_v3_first_third_fast``). N-gons (polyfill) are
not re-derived: their triangles are read from ``loop_triangles`` (per triangle
when there are few, otherwise all at once). ``tests/addon/test_export.py``
checks the result against ``loop_triangles`` on random, concave and
non-planar quads and on n-gons.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .triangulation_cache import TRIANGULATIONS


@dataclass
class MeshArrays:
    """One evaluated mesh's geometry, shared by all its instances."""
    name: str
    positions: np.ndarray              # (V, 3) float32, object space
    triangles: np.ndarray              # (T, 3) int32 vertex indices
    normals: np.ndarray                # (T, 3, 3) float32 corner normals
    uvs: Optional[np.ndarray]          # (T, 3, 2) float32 or None
    slots: Optional[np.ndarray]        # (T,) int32 material slot per triangle, None = all slot 0
    n_slots: int                       # len(mesh.materials)
    uv_layer: Optional[str]            # the UV layer read, if any
    has_uv_layers: bool


def _float_attribute(mesh, name, width, count):
    out = np.empty(count * width, np.float32)
    mesh.attributes[name].data.foreach_get("vector", out)
    return out.reshape(count, width) if width > 1 else out


def read_positions(mesh) -> np.ndarray:
    n = len(mesh.vertices)
    out = np.empty(n * 3, np.float32)
    attr = mesh.attributes.get("position")
    if attr is not None and attr.data_type == "FLOAT_VECTOR" and attr.domain == "POINT":
        attr.data.foreach_get("vector", out)
    else:  # pragma: no cover - Blender < 3.5
        mesh.vertices.foreach_get("co", out)
    return out.reshape(n, 3)


def read_corner_verts(mesh) -> np.ndarray:
    n = len(mesh.loops)
    out = np.empty(n, np.int32)
    attr = mesh.attributes.get(".corner_vert")
    if attr is not None and attr.data_type == "INT" and attr.domain == "CORNER":
        attr.data.foreach_get("value", out)
    else:  # internal attribute name changed: the slow but public path
        mesh.loops.foreach_get("vertex_index", out)
    return out


def _quad_flips(positions, corner_verts, starts=None) -> np.ndarray:
    """Blender's is_quad_flip_v3_first_third_fast for the quads starting at corners ``starts``
    (all faces, when ``starts`` is None: a mesh of quads only).

    With v0..v3 the quad's corners, d1 = v1 - v0, d2 = v2 - v0, d3 = v3 - v0:
    flip when (d1 x d2) . (d3 x d2) > 0, i.e. when the two halves of the 0-2
    split face away from each other. Same float32 operations in the same order
    as Blender, so the decision is bit-identical; coordinates are gathered one
    axis at a time (contiguous 1-D takes are the fastest gathers)."""
    p = np.ascontiguousarray(positions.T)
    if starts is None:
        quads = corner_verts.reshape(-1, 4)
        corner = lambda k: quads[:, k]  # noqa: E731
    else:
        corner = lambda k: np.take(corner_verts, starts + k)  # noqa: E731
    i = corner(0)
    x0, y0, z0 = np.take(p[0], i), np.take(p[1], i), np.take(p[2], i)
    i = corner(1)
    ax, ay, az = np.take(p[0], i) - x0, np.take(p[1], i) - y0, np.take(p[2], i) - z0
    i = corner(2)
    bx, by, bz = np.take(p[0], i) - x0, np.take(p[1], i) - y0, np.take(p[2], i) - z0
    i = corner(3)
    cx, cy, cz = np.take(p[0], i) - x0, np.take(p[1], i) - y0, np.take(p[2], i) - z0
    del x0, y0, z0, i
    # NaN or huge coordinates give NaN or inf here, as in Blender: no split flip.
    with np.errstate(invalid="ignore", over="ignore"):
        dot = (ay * bz - az * by) * (cy * bz - cz * by)
        dot += (az * bx - ax * bz) * (cz * bx - cx * bz)
        dot += (ax * by - ay * bx) * (cx * by - cy * bx)
    return dot > 0


_QUAD = np.array([[0, 1, 2], [0, 2, 3]], np.intp)


def _loops_from_blender(mesh, n_tri) -> np.ndarray:
    out = np.empty(n_tri * 3, np.int32)
    mesh.loop_triangles.foreach_get("loops", out)
    return out.reshape(n_tri, 3).astype(np.intp)


def triangle_corners(mesh, tri_face, corner_verts, positions) -> np.ndarray:
    """(T, 3) corner indices of the loop triangles, as Blender tessellates them."""
    n_tri, n_face, n_corner = len(tri_face), len(mesh.polygons), len(corner_verts)
    counts = np.bincount(tri_face, minlength=n_face)
    # Sanity: every face has >= 1 triangle and sizes add up to the corner count;
    # anything else means the layout assumption does not hold, so ask Blender.
    if len(counts) != n_face or n_tri + 2 * n_face != n_corner or (n_face and counts.min() < 1):
        return _loops_from_blender(mesh, n_tri)
    face_start = np.empty(n_face, np.intp)          # first corner of each face
    face_start[0] = 0
    np.cumsum(counts[:-1] + 2, out=face_start[1:])
    lo, hi = int(counts.min()), int(counts.max())
    if hi == 1:                                     # triangles only
        return face_start[:, None] + np.arange(3)
    first_tri = face_start - 2 * np.arange(n_face)  # first triangle of each face
    if lo == hi == 2:                               # quads only (e.g. subdivision surfaces)
        loops = (face_start[:, None, None] + _QUAD).reshape(n_tri, 3)
        flip = np.flatnonzero(_quad_flips(positions, corner_verts))
    else:
        base = np.take(face_start, tri_face)        # first corner of each triangle's face
        k = np.arange(n_tri) - np.take(first_tri, tri_face)  # triangle number within its face
        loops = np.empty((n_tri, 3), np.intp)
        loops[:, 0] = base
        np.add(base, k + 1, out=loops[:, 1])        # fan: (0, 1+k, 2+k)
        np.add(loops[:, 1], 1, out=loops[:, 2])
        del base, k
        quads = np.flatnonzero(counts == 2)
        flip = quads[_quad_flips(positions, corner_verts, face_start[quads])] if len(quads) else quads
    if len(flip):
        s, a = face_start[flip], first_tri[flip]
        loops[a, 2] = s + 3                         # (0, 1, 3)
        loops[a + 1, 0] = s + 1                     # (1, 2, 3)
    if hi > 2:                                      # n-gons: Blender's polyfill
        in_ngon = np.flatnonzero(counts[tri_face] > 2)
        if 20 * len(in_ngon) > n_tri:
            return _loops_from_blender(mesh, n_tri)
        tris = mesh.loop_triangles
        loops[in_ngon] = [tuple(tris[int(i)].loops) for i in in_ngon]
    return loops


def pick_uv_layer(mesh, wanted: Optional[str]):
    """The named UV layer if present, else the active render layer, else the active one."""
    layers = mesh.uv_layers
    if not len(layers):
        return None
    if wanted and wanted in layers:
        return layers[wanted]
    for layer in layers:
        if layer.active_render:
            return layer
    return layers.active or layers[0]


class Timings(dict):
    """Seconds per export step, accumulated over meshes."""

    def lap(self, step: str, t0: float) -> float:
        t = time.perf_counter()
        self[step] = self.get(step, 0.0) + (t - t0)
        return t


def _drop_non_finite(positions, triangles, loops, tri_face):
    """Triangles that use a vertex that is not a finite number, removed; such
    vertices (now unused) set to 0 so that core's validation passes. Returns
    the kept arrays and the count dropped (0 and the inputs when all are finite).
    ``loops`` None: the corners are in triangle order (see extract)."""
    if np.isfinite(positions).all():   # the common case, without a per-vertex mask
        return positions, triangles, loops, tri_face, 0
    finite = np.isfinite(positions).all(axis=1)
    keep = finite[triangles].all(axis=1)
    if loops is None:
        loops = np.arange(3 * len(triangles), dtype=np.intp).reshape(-1, 3)
    positions = np.where(finite[:, None], positions, np.float32(0))
    return positions, triangles[keep], loops[keep], tri_face[keep], int(len(keep) - keep.sum())


def _per_corner(corner_values, loops, n_tri: int, width: int) -> np.ndarray:
    """(T, 3, width) values of the triangles' corners from Blender's per-corner array.
    ``loops`` None (corners in triangle order): a view, no copy."""
    if loops is None:
        return corner_values.reshape(n_tri, 3, width)
    return np.take(corner_values.reshape(-1, width), loops.reshape(-1), axis=0).reshape(n_tri, 3, width)


def _repair_normals(normals, positions, triangles):
    """Corner normals that are not finite (Blender averages them from faces that
    had a NaN vertex) replaced by their triangle's face normal, or +z."""
    bad = ~np.isfinite(normals).all(axis=2)
    rows = np.nonzero(bad.any(axis=1))[0]
    if not len(rows):
        return normals
    p = positions[triangles[rows]].astype(np.float64)
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(length > 1e-30, n / np.where(length > 1e-30, length, 1), (0.0, 0.0, 1.0)).astype(np.float32)
    fixed = normals[rows]
    fixed[bad[rows]] = np.repeat(n[:, None], 3, axis=1)[bad[rows]]
    normals[rows] = fixed
    return normals


def extract(mesh, name: str, need_uv: bool, uv_name: Optional[str] = None,
            timings: Optional[Timings] = None, warn=None, cache_key=None) -> Optional[MeshArrays]:
    """Arrays of an evaluated mesh; None when it has no faces (or none left).
    ``warn(message)`` is told of triangles dropped for non-finite vertices.
    ``cache_key``: the triangulation of quads and n-gons is kept between renders
    under this key (triangulation_cache.py); None builds it every time."""
    tm = timings if timings is not None else Timings()
    t = time.perf_counter()
    if not len(mesh.polygons) or not len(mesh.vertices):
        return None
    mesh.calc_loop_triangles()
    n_tri = len(mesh.loop_triangles)
    if not n_tri:
        return None
    positions = read_positions(mesh)
    corner_verts = read_corner_verts(mesh)
    tri_face = np.empty(n_tri, np.int32)
    mesh.loop_triangle_polygons.foreach_get("value", tri_face)
    t = tm.lap("read topology", t)
    if len(corner_verts) == 3 * n_tri and np.array_equal(tri_face, np.arange(n_tri, dtype=np.int32)):
        # Triangles only (one triangle a face, three corners a triangle): triangle t is
        # corners 3t, 3t+1, 3t+2 in order, so every per-corner array is already per
        # triangle corner (no gather, no copy).
        loops = None
        triangles = corner_verts.reshape(n_tri, 3)
    else:
        build = lambda: triangle_corners(mesh, tri_face, corner_verts, positions)  # noqa: E731
        loops = build() if cache_key is None else TRIANGULATIONS.loops(cache_key, positions, corner_verts,
                                                                         tri_face, build)
        triangles = np.take(corner_verts, loops.reshape(-1)).reshape(n_tri, 3)
    positions, triangles, loops, tri_face, dropped = _drop_non_finite(positions, triangles, loops, tri_face)
    if dropped:
        if warn is not None:
            warn(f"mesh '{name}': {dropped} of {n_tri} triangles use vertices that are not finite numbers "
                 "(NaN or infinite coordinates) and are not rendered")
        n_tri = len(triangles)
        if not n_tri:
            return None
    t = tm.lap("triangulate", t)

    n_corner = len(corner_verts)
    corner_normals = np.empty(n_corner * 3, np.float32)
    mesh.corner_normals.foreach_get("vector", corner_normals)
    t = tm.lap("normals: read", t)
    normals = _per_corner(corner_normals, loops, n_tri, 3)
    if dropped:
        normals = _repair_normals(normals, positions, triangles)
    t = tm.lap("normals: per corner", t)

    uvs, layer_name = None, None
    if need_uv:
        layer = pick_uv_layer(mesh, uv_name)
        if layer is not None:
            layer_name = layer.name
            uvs = _per_corner(_float_attribute(mesh, layer_name, 2, n_corner), loops, n_tri, 2)
        t = tm.lap("uvs", t)

    n_slots = len(mesh.materials)
    slots = None
    if n_slots > 1:
        attr = mesh.attributes.get("material_index")
        if attr is not None and attr.domain == "FACE":
            face_slots = np.empty(len(mesh.polygons), np.int32)
            attr.data.foreach_get("value", face_slots)
            # Out-of-range indices render with the last slot (Blender clamps the same way).
            np.clip(face_slots, 0, n_slots - 1, out=face_slots)
            slots = np.take(face_slots, tri_face)
    tm.lap("material slots", t)
    return MeshArrays(name=name, positions=positions, triangles=triangles, normals=normals, uvs=uvs,
                      slots=slots, n_slots=n_slots, uv_layer=layer_name,
                      has_uv_layers=bool(len(mesh.uv_layers)))


def slot_materials(obj, mesh) -> tuple:
    """The Blender material rendered for each slot of ``mesh`` on ``obj``.

    Mirrors BKE_object_material_get_eval: the evaluated data's materials define
    the slots; a slot linked to the object with a material set overrides it."""
    n = len(mesh.materials)
    if n == 0:
        return (None,)
    slots = obj.material_slots
    n_obj = len(slots)
    result = []
    for i in range(n):
        material = None
        if i < n_obj:
            slot = slots[i]
            if slot.link == "OBJECT":
                material = slot.material
        if material is None:
            material = mesh.materials[i]
        result.append(material)
    return tuple(result)
