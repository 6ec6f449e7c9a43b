"""Unwraps kept across renders (in memory) and across sessions (on disk), both bounded in bytes.

``MemoryStore``: least recently used first out once the values pass
``max_bytes`` (a value larger than the bound is not kept).

``DiskStore``: one file per key, ``<key>.tuv``, in a folder found when first
needed. A file is a 32-byte header (magic ``TSUV``, format version, triangle
count, BLAKE2b-128 of the payload) and the (T, 3, 2) float32 little-endian
UVs. It is written under a temporary name and renamed into place
(``os.replace``), so a reader sees a whole file or none. A file that does not
check out (wrong size, magic, version, count or digest, values outside
[0, 1]) is ignored, deleted and its reason returned so the caller can say so
and write it again. After each write the oldest files (by modification time,
which a read refreshes) go until the folder holds at most ``max_bytes``, and
temporary files abandoned for an hour are deleted.

This module does not import bpy.
"""
from __future__ import annotations

import hashlib
import os
import struct
import tempfile
import threading
import time
from collections import OrderedDict
from typing import Callable, Optional

import numpy as np

FORMAT = 1
MAGIC = b"TSUV"
HEADER = struct.Struct("<4sIQ16s")      # magic, format, triangle count, payload digest
SUFFIX = ".tuv"
STALE_SECONDS = 3600                    # a temporary file older than this was abandoned


def _nbytes(value) -> int:
    uvs = value[0] if isinstance(value, tuple) else value
    return int(getattr(uvs, "nbytes", 0))


class MemoryStore:
    """Used from Blender's render thread and from the operator on the main thread, hence the lock."""

    def __init__(self, max_bytes: int):
        self.max_bytes = max_bytes
        self._items: OrderedDict = OrderedDict()
        self.bytes = 0
        self._lock = threading.RLock()

    def get(self, key):
        with self._lock:
            value = self._items.get(key)
            if value is not None:
                self._items.move_to_end(key)
            return value

    def put(self, key, value):
        with self._lock:
            self.pop(key)
            size = _nbytes(value)
            if size > self.max_bytes:
                return
            self._items[key] = value
            self.bytes += size
            while self.bytes > self.max_bytes:
                _, old = self._items.popitem(last=False)
                self.bytes -= _nbytes(old)

    def pop(self, key):
        with self._lock:
            value = self._items.pop(key, None)
            if value is not None:
                self.bytes -= _nbytes(value)
            return value

    def clear(self):
        with self._lock:
            self._items.clear()
            self.bytes = 0

    def __len__(self):
        return len(self._items)


def _remove(path: str) -> bool:
    try:
        os.remove(path)
    except OSError:
        return False
    return True


def _digest(payload: bytes) -> bytes:
    return hashlib.blake2b(payload, digest_size=16).digest()


def encode(uvs: np.ndarray) -> bytes:
    payload = np.ascontiguousarray(uvs, "<f4").tobytes()
    return HEADER.pack(MAGIC, FORMAT, len(uvs), _digest(payload)) + payload


def decode(data: bytes, n_triangles: int) -> np.ndarray:
    """The UVs in ``data``; ValueError saying what is wrong otherwise."""
    if len(data) < HEADER.size:
        raise ValueError(f"{len(data)} bytes, shorter than its header")
    magic, version, count, digest = HEADER.unpack_from(data)
    if magic != MAGIC or version != FORMAT:
        raise ValueError(f"not a format {FORMAT} UV cache file")
    if count != n_triangles:
        raise ValueError(f"{count} triangles instead of {n_triangles}")
    payload = data[HEADER.size:]
    if len(payload) != n_triangles * 24:
        raise ValueError(f"{len(payload)} bytes of UVs instead of {n_triangles * 24} (cut short)")
    if _digest(payload) != digest:
        raise ValueError("its checksum does not match")
    uvs = np.frombuffer(payload, "<f4").astype(np.float32).reshape(n_triangles, 3, 2)
    if not (np.isfinite(uvs).all() and uvs.min(initial=0) >= 0 and uvs.max(initial=0) <= 1):
        raise ValueError("UVs outside [0, 1]")
    return uvs


class DiskStore:
    def __init__(self, folder: Callable[[], Optional[str]], max_bytes: int):
        self._folder_fn = folder
        self.max_bytes = max_bytes

    def folder(self) -> Optional[str]:
        return self._folder_fn()

    def _path(self, key: str) -> Optional[str]:
        folder = self.folder()
        return None if folder is None else os.path.join(folder, key + SUFFIX)

    def load(self, key: str, n_triangles: int):
        """(uvs or None, problem or None): problem names a damaged file, which is deleted."""
        path = self._path(key)
        if path is None:
            return None, None
        try:
            with open(path, "rb") as f:
                data = f.read()
        except FileNotFoundError:
            return None, None
        except OSError as e:
            return None, f"UV cache file {path} cannot be read ({e}): ignored"
        try:
            uvs = decode(data, n_triangles)
        except ValueError as e:
            _remove(path)
            return None, f"UV cache file {path} is damaged ({e}): ignored, unwrapped again"
        try:
            os.utime(path)                 # recently used: pruned last
        except OSError:
            pass
        return uvs, None

    def store(self, key: str, uvs: np.ndarray) -> Optional[str]:
        """Writes ``uvs`` atomically; returns a problem, if any, to report as a note."""
        path = self._path(key)
        if path is None:
            return None
        data = encode(uvs)
        if len(data) > self.max_bytes:
            return None
        folder = os.path.dirname(path)
        tmp = None
        try:
            fd, tmp = tempfile.mkstemp(prefix=key + ".", suffix=".tmp", dir=folder)
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.replace(tmp, path)
            tmp = None
        except OSError as e:
            return f"UV cache file {path} cannot be written ({e})"
        finally:
            if tmp is not None:
                _remove(tmp)
        self.prune(folder)
        return None

    def prune(self, folder: str) -> None:
        files = []
        try:
            with os.scandir(folder) as it:
                for entry in it:
                    if entry.name.endswith(SUFFIX) and entry.is_file():
                        st = entry.stat()
                        files.append((st.st_mtime_ns, st.st_size, entry.path))
                    elif entry.name.endswith(".tmp") and entry.stat().st_mtime < time.time() - STALE_SECONDS:
                        _remove(entry.path)       # left by a process that died while writing
        except OSError:
            return
        total = sum(size for _, size, _ in files)
        for _, size, path in sorted(files):
            if total <= self.max_bytes:
                break
            if _remove(path):
                total -= size
