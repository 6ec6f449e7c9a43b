"""Procedural meshes for the demo scene, tests and benchmarks."""
from __future__ import annotations

import numpy as np


def uv_sphere(segments: int = 32, rings: int = 16, radius: float = 1.0):
    """Closed UV sphere: (positions, triangles, per-corner uvs). Poles are single vertices,
    so the mesh is watertight (every edge shared by exactly two triangles)."""
    if segments < 3 or rings < 2:
        raise ValueError("uv_sphere: need segments >= 3 and rings >= 2")
    theta = np.linspace(0, np.pi, rings + 1)[1:-1]                 # ring latitudes, poles excluded
    phi = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    ring_pts = np.stack([st * np.cos(phi), st * np.sin(phi), np.broadcast_to(ct, (rings - 1, segments))], axis=-1)
    positions = np.concatenate([[[0, 0, 1]], ring_pts.reshape(-1, 3), [[0, 0, -1]]]) * radius
    top, bottom = 0, len(positions) - 1
    ring = lambda r, s: 1 + r * segments + (s % segments)  # noqa: E731
    tris = []
    for s in range(segments):
        tris.append((top, ring(0, s), ring(0, s + 1)))
        tris.append((bottom, ring(rings - 2, s + 1), ring(rings - 2, s)))
    for r in range(rings - 2):
        for s in range(segments):
            a, b, c, d = ring(r, s), ring(r + 1, s), ring(r + 1, s + 1), ring(r, s + 1)
            tris.append((a, b, c))
            tris.append((a, c, d))
    triangles = np.array(tris, dtype=np.int32)
    p = positions[triangles]
    u = (np.arctan2(p[..., 1], p[..., 0]) / (2 * np.pi)) % 1.0
    v = 1 - np.arccos(np.clip(p[..., 2] / radius, -1, 1)) / np.pi
    return positions.astype(np.float32), triangles, np.stack([u, v], axis=-1).astype(np.float32)


def grid_plane(size: float = 1.0, divisions: int = 1, uv_repeat: float = 1.0):
    """Square plane in z = 0, facing +z: (positions, triangles, per-corner uvs)."""
    n = divisions + 1
    t = np.linspace(-size / 2, size / 2, n)
    x, y = np.meshgrid(t, t)
    positions = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    triangles = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    uv = (positions[:, :2] / size + 0.5) * uv_repeat
    return positions.astype(np.float32), triangles.astype(np.int32), uv[triangles].astype(np.float32)


def cube(size: float = 1.0):
    """Closed cube with outward counter-clockwise faces: (positions, triangles)."""
    h = size / 2
    positions = np.array([[x, y, z] for z in (-h, h) for y in (-h, h) for x in (-h, h)], np.float32)
    faces = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    tris = [(a, b, c) for a, b, c, d in faces] + [(a, c, d) for a, b, c, d in faces]
    return positions, np.array(tris, np.int32)


def checker(size: int = 256, squares: int = 8, a=(0.9, 0.9, 0.9), b=(0.1, 0.1, 0.12)) -> np.ndarray:
    """Linear RGB checkerboard, (size, size, 3) float32."""
    i = (np.arange(size) * squares // size)
    mask = (i[:, None] + i[None, :]) % 2 == 0
    return np.where(mask[..., None], np.asarray(a, np.float32), np.asarray(b, np.float32))
