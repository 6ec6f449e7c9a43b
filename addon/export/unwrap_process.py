"""xatlas in a child process: a crash, a stall or a cancel costs only the unwrap.

``run_unwrap`` writes the triangles to a temporary folder, starts
``unwrap_worker.py`` with the Python running Blender (``sys.executable``:
Blender's bundled Python inside Blender, the venv's Python for bpy as a
module), and polls it every ``POLL_SECONDS``: ``cancel()`` returning True
kills the child and raises ``tessera.RenderCancelled``; past ``time_limit``
seconds the child is killed and ``UnwrapTimedOut`` raised; ``progress(text)``
hears the elapsed seconds. The child is given the folders the parent finds
numpy and xatlas in (``importlib.util.find_spec``; xatlas is never imported
here), and dies with its parent on Linux. The child's output is read only
once it has exited with status 0 and renamed its result into place.

This module does not import bpy.
"""
from __future__ import annotations

import functools
import importlib.metadata
import importlib.util
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from typing import Callable, Optional

import numpy as np

import tessera

from . import unwrap_worker

WORKER = os.path.join(os.path.dirname(os.path.abspath(__file__)), "unwrap_worker.py")
POLL_SECONDS = 0.05


class XatlasMissing(ImportError):
    """xatlas cannot be found (or imported by the child)."""


class UnwrapFailed(RuntimeError):
    """The child crashed, failed or returned unusable UVs; the message says how."""


class UnwrapTimedOut(UnwrapFailed):
    """The child ran past the time limit and was killed."""


def _folder_of(name: str) -> Optional[str]:
    spec = importlib.util.find_spec(name)
    if spec is None:
        return None
    if spec.submodule_search_locations:                  # a package: the folder holding it
        return os.path.dirname(os.path.abspath(list(spec.submodule_search_locations)[0]))
    if spec.origin and os.path.isfile(spec.origin):      # a single-file extension module
        return os.path.dirname(os.path.abspath(spec.origin))
    return None


def xatlas_available() -> bool:
    return importlib.util.find_spec("xatlas") is not None


@functools.lru_cache(maxsize=1)
def xatlas_version() -> str:
    """xatlas's version, for cache keys: its distribution's, else its binary's size and time."""
    try:
        return importlib.metadata.version("xatlas")
    except importlib.metadata.PackageNotFoundError:
        spec = importlib.util.find_spec("xatlas")
        if spec is None or not spec.origin or not os.path.isfile(spec.origin):
            return "unknown"
        st = os.stat(spec.origin)
        return f"binary {st.st_size}-{st.st_mtime_ns}"


def _child_environment() -> dict:
    folders = []
    for name in ("numpy", "xatlas"):
        folder = _folder_of(name)
        if folder is None and name == "xatlas":
            raise XatlasMissing("xatlas is not installed")
        if folder is not None and folder not in folders:
            folders.append(folder)
    # in the parent's sys.path order, so the child resolves both modules as the parent does
    order = {os.path.abspath(p or os.curdir): i for i, p in reversed(list(enumerate(sys.path)))}
    folders.sort(key=lambda f: order.get(f, len(order)))
    env = dict(os.environ)
    env["TESSERA_UNWRAP_PATH"] = os.pathsep.join(folders)
    env["TESSERA_UNWRAP_PARENT"] = str(os.getpid())
    return env


def _last_line(path: str) -> str:
    try:
        with open(path, "rb") as f:
            f.seek(max(0, os.path.getsize(path) - 4096))
            lines = [line.strip() for line in f.read().decode("utf-8", "replace").splitlines() if line.strip()]
    except OSError:
        return ""
    return lines[-1][:300] if lines else ""


def _result(folder: str, returncode: int, n_triangles: int) -> np.ndarray:
    reason = _last_line(os.path.join(folder, "log.txt"))
    if returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f"signal {-returncode}"
        raise UnwrapFailed(f"xatlas crashed ({name})")
    if returncode == unwrap_worker.NO_XATLAS:
        raise XatlasMissing(reason or "xatlas cannot be imported")
    if returncode != 0:
        raise UnwrapFailed(reason or f"the unwrap process exited with status {returncode}")
    try:
        uvs = np.load(os.path.join(folder, "uvs.npy"), allow_pickle=False)
    except (OSError, ValueError) as e:
        raise UnwrapFailed(f"the unwrap process left no readable result ({e})") from None
    if uvs.shape != (n_triangles, 3, 2) or uvs.dtype != np.float32 or not np.isfinite(uvs).all():
        raise UnwrapFailed(f"the unwrap process returned UVs of shape {uvs.shape} for {n_triangles} triangles")
    return uvs


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait()


def run_unwrap(positions: np.ndarray, triangles: np.ndarray, name: str, *, time_limit: float,
               cancel: Optional[Callable[[], bool]] = None,
               progress: Optional[Callable[[str], None]] = None) -> np.ndarray:
    """(T, 3, 2) float32 per-corner UVs in [0, 1] of ``triangles`` from xatlas, in a child process.

    Raises XatlasMissing, UnwrapFailed (UnwrapTimedOut past ``time_limit``
    seconds) or tessera.RenderCancelled; never leaves the child running. A full
    or read-only temporary folder is an UnwrapFailed too (the box projection
    then stands in), never an OSError that fails the render."""
    try:
        return _run_unwrap(positions, triangles, name, time_limit=time_limit, cancel=cancel, progress=progress)
    except OSError as e:
        raise UnwrapFailed(f"its temporary files cannot be written or read ({e})") from None


def _run_unwrap(positions, triangles, name, *, time_limit, cancel, progress):
    env = _child_environment()
    if not sys.executable or not os.path.isfile(sys.executable):
        raise UnwrapFailed(f"no Python to run it in (sys.executable is {sys.executable!r})")
    folder = tempfile.mkdtemp(prefix="tessera-unwrap-")
    try:
        np.save(os.path.join(folder, "positions.npy"), np.ascontiguousarray(positions, np.float32))
        np.save(os.path.join(folder, "triangles.npy"), np.ascontiguousarray(triangles, np.uint32))
        with open(os.path.join(folder, "log.txt"), "wb") as log:
            try:
                proc = subprocess.Popen([sys.executable, "-s", "-P", WORKER, folder], env=env,
                                        stdin=subprocess.DEVNULL, stdout=log, stderr=log)
            except OSError as e:
                raise UnwrapFailed(f"the unwrap process cannot start ({e})") from None
        start = time.monotonic()
        shown = -1
        try:
            while proc.poll() is None:
                elapsed = time.monotonic() - start
                if cancel is not None and cancel():
                    _stop(proc)
                    raise tessera.RenderCancelled()
                if elapsed > time_limit:
                    _stop(proc)
                    raise UnwrapTimedOut(f"xatlas took longer than the time limit of {time_limit:g} s")
                if progress is not None and int(elapsed) != shown:
                    shown = int(elapsed)
                    progress(f"Tessera | unwrapping '{name}' with xatlas ({shown} s)")
                time.sleep(POLL_SECONDS)
        finally:
            _stop(proc)          # also on KeyboardInterrupt or a raising callback
        return _result(folder, proc.returncode, len(triangles))
    finally:
        shutil.rmtree(folder, ignore_errors=True)
