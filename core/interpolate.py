"""Attributes for interpolation: every mesh's corners in world space.

All meshes are flattened into one list of triangles with per-corner world
positions, normals, UVs and colours; the kernel interpolates these with
perspective-correct weights (kernels/interpolate.c). ``perspective_weights``
is the same formula in NumPy, used by the reference renderer.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernels


@dataclass
class Corners:
    position: np.ndarray     # (T, 9) float32 world positions relative to the camera, 3 corners
    normal: np.ndarray       # (T, 9) float32 unit world normals
    uv: np.ndarray           # (T, 6) float32
    color: np.ndarray        # (T, 9) float32; (0, 9) when no mesh has colours
    face_normal: np.ndarray  # (T, 3) float32 unit geometric normals
    facing: np.ndarray       # (T,) float32: +1 where the face normal points at the viewer, else -1
    material: np.ndarray     # (T,) int32 index into the scene's materials
    clip_vertices: np.ndarray  # (V, 4) float64 clip coordinates of every mesh's vertices
    corner_vertex: np.ndarray  # (T, 3) int32 each corner's row in clip_vertices
    has_uv: bool
    has_colors: bool
    computed_normals: int    # triangles whose normals were averaged from faces
    repaired_normals: int    # corners whose given normal was zero-length

    def __len__(self):
        return len(self.material)


_F32_MAX = float(np.finfo(np.float32).max)


def _check_range(mesh, world: np.ndarray, clip: np.ndarray) -> None:
    """Refuse finite inputs whose transform is not finite where the kernels work.

    Positions reach the kernels as float32, relative to the camera; a finite
    position times a finite matrix (or seen from a camera far enough away) can
    leave float32's range, or even float64's, and would arrive as inf and
    interpolate to NaN. min/max propagate NaN, so one pass each finds it."""
    if not len(world):
        return
    if not (-_F32_MAX <= world.min() and world.max() <= _F32_MAX):
        bad = int(np.argmax(~(np.abs(world) <= _F32_MAX).all(axis=1)))
        raise ValueError(
            f"mesh '{mesh.name}': vertex {bad} lies at {world[bad].tolist()} from the camera after the mesh "
            f"matrix, beyond float32's range (3.4e38) that rendering works in; scale the matrix down or "
            f"bring the camera closer")
    if not (np.isfinite(clip.min()) and np.isfinite(clip.max())):
        bad = int(np.argmax(~np.isfinite(clip).all(axis=1)))
        raise ValueError(f"mesh '{mesh.name}': vertex {bad} has clip coordinates {clip[bad].tolist()}: "
                         "the camera's projection overflows on it")


def _unit_normals(given: np.ndarray, inverse: np.ndarray, face_n: np.ndarray):
    """Given normals (T, 3, 3) through the inverse transpose, normalized; zero
    ones replaced by their face's normal (face_n, (T, 3)). Returns (normals, zero count).

    Only directions matter, so the inverse is first scaled by a power of two
    (exact: it changes no bit of the result) to a largest entry in [1, 2):
    a mesh matrix that scales by 1e-30 no longer overflows float32 here, nor
    one that scales by 1e30 underflows. Lengths that float32 squares cannot
    hold (beyond 2^60 or below 2^-60: the squares overflow or lose their
    digits) are measured again in float64, so any finite non-zero normal keeps
    its direction; only an exactly zero one falls back to the face normal."""
    inverse = np.ldexp(inverse, 1 - int(np.frexp(np.abs(inverse).max())[1]))
    corner_n = _rows_times(given, inverse.astype(np.float32))
    with np.errstate(over="ignore"):       # such lengths are measured again below
        length = np.linalg.norm(corner_n, axis=-1, keepdims=True)
    odd = ~((length > 2.0 ** -60) & (length < 2.0 ** 60))[..., 0]
    if not odd.any():
        corner_n /= length
        return corner_n, 0
    exact = _rows_times(given[odd].astype(np.float64), inverse)
    exact_length = np.linalg.norm(exact, axis=-1, keepdims=True)
    zero = exact_length[..., 0] == 0
    corner_n[~odd] /= length[~odd]
    corner_n[odd] = np.where(zero[:, None], face_n[np.nonzero(odd)[0]],
                             exact / np.where(zero[:, None], 1.0, exact_length))
    return corner_n, int(zero.sum())


def _rows_times(rows: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """rows @ matrix for many short rows. einsum, not @: a (N, 3) by (3, 4)
    product through BLAS took 190 ms for half a million rows here, einsum 14 ms."""
    return np.einsum("...i,ij->...j", rows, matrix)


def assemble_corners(scene, mvp: np.ndarray, origin: np.ndarray, camera=None) -> Corners:
    """Corners of every mesh, positions relative to ``origin``; ``mvp`` maps those to clip space."""
    camera = camera or scene.camera
    eye = tuple(float(v) for v in camera.position - origin)
    forward = tuple(float(v) for v in camera.forward)
    pos, nrm, uv, col, fn, mat, clip, corner_vertex, facing = [], [], [], [], [], [], [], [], []
    vertex_offset = 0
    has_uv = any(m.uvs is not None for m in scene.meshes)
    has_colors = any(m.colors is not None for m in scene.meshes)
    computed = repaired = 0
    for mesh in scene.meshes:
        tris = mesh.triangles
        order = slice(None)
        m = mesh.matrix
        if np.linalg.slogdet(m[:3, :3])[0] < 0:   # the sign only: det itself can overflow
            # A mirroring transform turns counter-clockwise faces clockwise;
            # reorder the corners so front faces stay front faces.
            order = [0, 2, 1]
            tris = tris[:, order]
        with np.errstate(over="ignore", invalid="ignore"):   # checked by _check_range below
            world = _rows_times(mesh.positions.astype(np.float64), m[:3, :3].T) + (m[:3, 3] - origin)
            clip_m = _rows_times(world, mvp[:, :3].T) + mvp[:, 3]
        _check_range(mesh, world, clip_m)
        # Corner positions, face normals and averaged vertex normals in one C
        # pass (kernels/transform.c); the clip coordinates below keep float64.
        world = np.ascontiguousarray(world)
        tris = np.ascontiguousarray(tris, dtype=np.int32)
        corner_pos = np.empty((len(tris), 3, 3), np.float32)
        face_n = np.empty((len(tris), 3), np.float32)
        averaged = mesh.normals is None
        corner_n = np.empty((len(tris), 3, 3), np.float32) if averaged else np.empty(0, np.float32)
        faces_viewer = np.empty(len(tris), np.float32)
        _kernels.assemble_mesh(world, tris, corner_pos, face_n, corner_n, averaged, faces_viewer,
                               eye, forward, camera.orthographic)
        facing.append(faces_viewer)
        if averaged:
            computed += len(tris)
        else:
            # normals transform with the inverse transpose (row vectors: n @ M^-1)
            corner_n, zero = _unit_normals(mesh.normals[:, order], np.linalg.inv(m[:3, :3]), face_n)
            repaired += zero
        pos.append(corner_pos.reshape(-1, 9))
        nrm.append(corner_n.reshape(-1, 9))
        uv.append((mesh.uvs[:, order] if mesh.uvs is not None else np.zeros((len(tris), 3, 2), np.float32)).reshape(-1, 6))
        if has_colors:   # without any colours the kernel never reads them
            col.append((mesh.colors[:, order] if mesh.colors is not None
                        else np.ones((len(tris), 3, 3), np.float32)).reshape(-1, 9))
        fn.append(face_n)
        mat.append(mesh.material_indices)
        clip.append(clip_m)
        corner_vertex.append(tris + vertex_offset)
        vertex_offset += len(world)
    if not pos:
        empty = lambda k: np.zeros((0, k), np.float32)  # noqa: E731
        return Corners(empty(9), empty(9), empty(6), empty(9), empty(3), np.zeros(0, np.float32), np.zeros(0, np.int32),
                       np.zeros((0, 4)), np.zeros((0, 3), np.int32), has_uv, has_colors, 0, 0)
    def f32(parts):
        if not parts:
            return np.zeros((0, 9), np.float32)
        joined = parts[0] if len(parts) == 1 else np.concatenate(parts)
        return np.ascontiguousarray(joined, dtype=np.float32)

    return Corners(
        position=f32(pos), normal=f32(nrm), uv=f32(uv), color=f32(col), face_normal=f32(fn),
        facing=np.ascontiguousarray(facing[0] if len(facing) == 1 else np.concatenate(facing)),
        material=np.ascontiguousarray(np.concatenate(mat), dtype=np.int32),
        clip_vertices=np.ascontiguousarray(clip[0] if len(clip) == 1 else np.concatenate(clip)),
        corner_vertex=np.ascontiguousarray(np.concatenate(corner_vertex), dtype=np.int32), has_uv=has_uv, has_colors=has_colors,
        computed_normals=computed, repaired_normals=repaired)


def perspective_weights(lam: np.ndarray, inv_w: np.ndarray) -> np.ndarray:
    """Screen barycentrics (.., 3) and per-vertex 1/w (.., 3) to 3D weights (.., 3)."""
    s = lam * inv_w
    return s / s.sum(axis=-1, keepdims=True)
