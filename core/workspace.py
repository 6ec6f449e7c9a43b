"""Scratch arrays kept from one render to the next.

A fresh NumPy array of tens of megabytes is a fresh mmap: every page faults
and is zeroed on first touch, and two threads faulting at once contend for the
process's memory map. Measured on the 1M-triangle sphere's corner assembly:
45 ms on fresh arrays against 29 ms on reused ones with one thread, and 94 ms
against 23 ms with two. So the pipeline's per-triangle scratch (corners, setup
records, tile bins) comes from here.

An array is handed out again only when nothing but the pool refers to it (a
caller still holding a Prepared, or a view of it, keeps its arrays), so
reuse never overwrites data someone can still see. Arrays not asked for in
the last KEEP_RENDERS renders are released, so the pool holds about one
frame's scratch, not the largest scene ever rendered.
"""
from __future__ import annotations

import os
import sys
import threading

import numpy as np

KEEP_RENDERS = 2


class Workspace:
    def __init__(self):
        self._pool = {}          # (tag, dtype) -> list of [bytes, last render used, offset]
        self._render = 0
        self._lock = threading.Lock()

    def next_render(self) -> None:
        """Start a render: release what the last KEEP_RENDERS renders did not use."""
        with self._lock:
            self._render += 1
            for key in list(self._pool):
                kept = [e for e in self._pool[key] if e[1] >= self._render - KEEP_RENDERS]
                if kept:
                    self._pool[key] = kept
                else:
                    del self._pool[key]

    def empty(self, tag: str, shape, dtype) -> np.ndarray:
        """An uninitialised C-contiguous array of ``shape``: a view of a pooled
        buffer at least that large that nobody else holds, or a new one."""
        shape = (shape,) if np.ndim(shape) == 0 else tuple(int(s) for s in shape)
        dtype = np.dtype(dtype)
        size = int(np.prod(shape, dtype=np.int64))
        key = (tag, dtype.str)
        nbytes = size * dtype.itemsize
        with self._lock:
            entries = self._pool.setdefault(key, [])
            for entry in entries:
                base = entry[0]
                # free: referred to by the entry and this loop alone. A buffer
                # over twice the size asked for is left to age out, so that
                # one huge render does not pin its buffers for good.
                fits = entry[2] + nbytes <= base.size <= 2 * (entry[2] + nbytes) + (1 << 16)
                if fits and sys.getrefcount(base) == _FREE_REFS:
                    entry[1] = self._render
                    return _view(base, entry[2], size, shape, dtype)
            # Buffers of one size start at the same offset in their pages, so
            # a loop reading row t of several of them hits the same cache sets
            # (measured: the tile kernel 55 % slower). Each buffer starts at its
            # own multiple of 64 bytes past a page boundary.
            colour = 64 * (sum(map(ord, tag)) % 64)
            base = np.empty(colour + 4096 + max(nbytes, 1), np.uint8)
            colour += (-base.ctypes.data) % 4096    # from a page boundary, wherever malloc put it
            entries.append([base, self._render, colour])
            return _view(base, colour, size, shape, dtype)

    def zeros_read_only(self, tag: str, shape, dtype) -> np.ndarray:
        """A read-only array of zeros. Its buffer is zeroed once, when it is
        made, and shared by every caller even while others hold it (nobody can
        write it), so zeros a render only reads (the UVs of meshes without any)
        cost no memset per render: after the first large frees, malloc serves a
        calloc of tens of megabytes from its heap and zeroes it (measured: 1 to
        7 ms for 24 MB)."""
        shape = (shape,) if np.ndim(shape) == 0 else tuple(int(s) for s in shape)
        dtype = np.dtype(dtype)
        size = int(np.prod(shape, dtype=np.int64))
        nbytes = size * dtype.itemsize
        with self._lock:
            entries = self._pool.setdefault(("zeros " + tag, dtype.str), [])
            for entry in entries:
                if entry[2] + nbytes <= entry[0].size <= 2 * (entry[2] + nbytes) + (1 << 16):
                    entry[1] = self._render
                    break
            else:
                base = np.zeros(64 + max(nbytes, 1), np.uint8)
                entry = [base, self._render, (-base.ctypes.data) % 64]
                entries.append(entry)
            out = _view(entry[0], entry[2], size, shape, dtype)
        out.flags.writeable = False
        return out

    def zeros(self, tag: str, shape, dtype) -> np.ndarray:
        out = self.empty(tag, shape, dtype)
        out.fill(0)
        return out

    def held_bytes(self) -> int:
        with self._lock:
            return sum(e[0].nbytes for entries in self._pool.values() for e in entries)

    def clear(self) -> None:
        with self._lock:
            self._pool.clear()

    def _after_fork_in_child(self) -> None:
        # A thread that held the lock when another one forked is not in the
        # child, and the lock would stay taken there for good.
        self._lock = threading.Lock()


def _free_refs() -> int:
    """sys.getrefcount of a buffer nobody else holds, seen as Workspace.empty
    sees it (an interpreter may or may not count the call's own argument)."""
    entries = [[np.empty(1, np.uint8), 0, 0]]
    for entry in entries:
        base = entry[0]
        return sys.getrefcount(base)


_FREE_REFS = _free_refs()


def _view(base, offset, size, shape, dtype):
    return base[offset:offset + size * dtype.itemsize].view(dtype).reshape(shape)


WORKSPACE = Workspace()
os.register_at_fork(after_in_child=WORKSPACE._after_fork_in_child)
