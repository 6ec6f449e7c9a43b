"""A mesh's triangulation (each loop triangle's three corners), kept between renders.

Every F12 builds a new render depsgraph, so the evaluated mesh is a new one each
time even when nothing changed, and rebuilding the triangulation of quads and
n-gons (mesh.triangle_corners: the quad split test, the fans, Blender's polyfill)
costs about 35-50 ms of CPU per million triangles. It is a function of the
positions, the corner -> vertex map and the triangle -> face map alone, so an
entry is used only when all three are equal to the ones it was built from
(compared in about 2 ms per million triangles): the key (the instance's name)
only says which entry to compare with, and can never give a wrong answer.
Entries hold a copy of the positions and the export's own (read-only) maps, one per
key, the least recently used first out past ``MEMORY_BYTES``; the cache is
emptied when a file is loaded. Triangles-only meshes need no triangulation and
are never stored.

This module does not import bpy.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .uv_store import MemoryStore

MEMORY_BYTES = 256 * 2**20


class _Entry:
    __slots__ = ("positions", "corner_verts", "tri_face", "loops", "nbytes")

    def __init__(self, positions, corner_verts, tri_face, loops):
        # The positions go on into the scene: a copy. The others stay inside the
        # export, which only reads them: kept as they are, and made read-only so
        # that a write would fail loudly rather than corrupt the entry.
        self.positions, self.corner_verts, self.tri_face, self.loops = positions.copy(), corner_verts, tri_face, loops
        for a in (corner_verts, tri_face, loops):
            a.flags.writeable = False
        self.nbytes = sum(a.nbytes for a in (self.positions, self.corner_verts, self.tri_face, self.loops))

    def built_from(self, positions, corner_verts, tri_face) -> bool:
        # NaN positions never compare equal: such a mesh is rebuilt, which is always right.
        return (np.array_equal(self.tri_face, tri_face) and np.array_equal(self.corner_verts, corner_verts)
                and np.array_equal(self.positions, positions))


class TriangulationCache:
    def __init__(self, max_bytes: int = MEMORY_BYTES):
        self._store = MemoryStore(max_bytes)
        self.hits = 0
        self.misses = 0

    @property
    def bytes(self) -> int:
        return self._store.bytes

    def loops(self, key, positions, corner_verts, tri_face, build: Callable[[], np.ndarray]) -> np.ndarray:
        """The (T, 3) corners of the triangles: the stored ones when built from equal
        inputs, else ``build()``'s, stored for the next render (read-only either way)."""
        entry = self._store.get(key)
        if entry is not None and entry.built_from(positions, corner_verts, tri_face):
            self.hits += 1
            return entry.loops
        self.misses += 1
        entry = _Entry(positions, corner_verts, tri_face, build())
        self._store.put(key, entry)
        return entry.loops

    def clear(self):
        self._store.clear()


TRIANGULATIONS = TriangulationCache()
