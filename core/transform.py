"""The transform stage: every mesh's corners in world space and clip space.

All meshes are flattened into one list of triangles with per-corner world
positions, normals, UVs and colours (kernels/transform.c does the per-vertex
work); later stages interpolate these per pixel (interpolate.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernels
from .workspace import WORKSPACE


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


def _normal_matrices(matrices: np.ndarray) -> np.ndarray:
    """The inverses of meshes' 3x3 matrices (M, 3, 3), which carry normals as row
    vectors (n' = n M^-1, the inverse transpose), each scaled by a power of two
    (exact: no direction changes) to a largest entry in [1, 2), so that a matrix
    scaling by 1e-30 or 1e30 neither overflows nor underflows the products in the
    kernel. One batched inverse for every mesh: a scene of many instances paid
    tens of microseconds a mesh for it."""
    inverse = np.linalg.inv(matrices)
    exponent = np.frexp(np.abs(inverse).max(axis=(1, 2)))[1]
    return np.ldexp(inverse, (1 - exponent)[:, None, None])


def assemble_corners(scene, mvp: np.ndarray, origin: np.ndarray, camera=None, threads: int = 1) -> Corners:
    """Corners of every mesh, positions relative to ``origin``; ``mvp`` maps those to clip space.

    The per-triangle arrays come from the workspace (reused frame to frame);
    each mesh writes its rows of them in place."""
    camera = camera or scene.camera
    eye = tuple(float(v) for v in camera.position - origin)
    forward = tuple(float(v) for v in camera.forward)
    T = sum(len(m.triangles) for m in scene.meshes)
    V = sum(len(m.positions) for m in scene.meshes)
    has_uv = any(m.uvs is not None for m in scene.meshes)
    has_colors = any(m.colors is not None for m in scene.meshes)
    if not scene.meshes:
        empty = lambda k: np.zeros((0, k), np.float32)  # noqa: E731
        return Corners(empty(9), empty(9), empty(6), empty(9), empty(3), np.zeros(0, np.float32),
                       np.zeros(0, np.int32), np.zeros((0, 4)), np.zeros((0, 3), np.int32), has_uv, has_colors, 0, 0)
    single = len(scene.meshes) == 1
    ws = WORKSPACE
    position = ws.empty("corner position", (T, 9), np.float32)
    normal = ws.empty("corner normal", (T, 9), np.float32)
    face_normal = ws.empty("face normal", (T, 3), np.float32)
    facing = ws.empty("facing", T, np.float32)
    clip = ws.empty("clip vertices", (V, 4), np.float64)
    # a lone mesh's own arrays serve as they are; several are gathered
    uv = corner_vertex = material = None
    if not has_uv:
        uv = ws.zeros_read_only("no uv", (T, 6), np.float32)
    color = ws.empty("corner color", (T, 9), np.float32) if has_colors else np.zeros((0, 9), np.float32)
    computed = repaired = 0
    t0 = v0 = 0
    # per-mesh matrix work batched over all meshes (a scene may hold thousands of instances)
    linear = np.stack([mesh.matrix[:3, :3] for mesh in scene.meshes])
    mirrors = np.linalg.slogdet(linear)[0] < 0      # the sign only: det itself can overflow
    with_normals = [i for i, mesh in enumerate(scene.meshes) if mesh.normals is not None]
    normal_matrices = dict(zip(with_normals, _normal_matrices(linear[with_normals]))) if with_normals else {}
    world_rows = ws.empty("world", (max(len(mesh.positions) for mesh in scene.meshes), 3), np.float64)
    for index, mesh in enumerate(scene.meshes):
        tris = mesh.triangles
        n, nv = len(tris), len(mesh.positions)
        rows, vrows = slice(t0, t0 + n), slice(v0, v0 + nv)
        order, order_c = slice(None), (0, 1, 2)
        m = mesh.matrix
        mirrored = mirrors[index]
        if mirrored:
            # A mirroring transform turns counter-clockwise faces clockwise;
            # reorder the corners so front faces stay front faces.
            order = order_c = [0, 2, 1]
            tris = tris[:, order]
        world = world_rows[:nv]
        clip_m = clip[vrows]
        to_world = m[:3].copy()
        to_world[:, 3] -= origin
        # overflow to inf is possible and is what _check_range looks for
        if _kernels.transform_vertices(np.ascontiguousarray(mesh.positions, dtype=np.float32),
                                       tuple(to_world.ravel()), tuple(mvp.ravel()), world, clip_m, threads):
            _check_range(mesh, world, clip_m)   # finds the first bad vertex and says what is wrong
        # Corner positions, face normals, facing and corner normals (given ones
        # through the inverse transpose, or averaged from the faces) in C
        # (kernels/transform.c), on all threads; the clip coordinates keep float64.
        tris = np.ascontiguousarray(tris, dtype=np.int32)
        averaged = mesh.normals is None
        given = np.zeros(1, np.float32) if averaged else np.ascontiguousarray(mesh.normals, dtype=np.float32)
        inverse = np.eye(3) if averaged else normal_matrices[index]
        repaired += _kernels.assemble_mesh(world, tris, position[rows], face_normal[rows], normal[rows], averaged,
                                           given, tuple(inverse.ravel()), tuple(order_c), facing[rows],
                                           eye, forward, camera.orthographic, threads)
        if averaged:
            computed += n
        if has_uv:
            if single and mesh.uvs is not None and not mirrored:
                uv = mesh.uvs.reshape(n, 6)
            else:
                if uv is None:
                    uv = ws.empty("corner uv", (T, 6), np.float32)
                uv[rows] = 0 if mesh.uvs is None else mesh.uvs[:, order].reshape(n, 6)
        if has_colors:   # without any colours the kernel never reads them
            color[rows] = 1 if mesh.colors is None else mesh.colors[:, order].reshape(n, 9)
        if single:
            corner_vertex, material = tris, mesh.material_indices
        else:
            if corner_vertex is None:
                corner_vertex = ws.empty("corner vertex", (T, 3), np.int32)
                material = ws.empty("material", T, np.int32)
            np.add(tris, v0, out=corner_vertex[rows])
            material[rows] = mesh.material_indices
        t0, v0 = t0 + n, v0 + nv
    return Corners(
        position=position, normal=normal, uv=np.ascontiguousarray(uv, dtype=np.float32), color=color,
        face_normal=face_normal, facing=facing, material=np.ascontiguousarray(material, dtype=np.int32),
        clip_vertices=clip, corner_vertex=np.ascontiguousarray(corner_vertex, dtype=np.int32),
        has_uv=has_uv, has_colors=has_colors, computed_normals=computed, repaired_normals=repaired)
