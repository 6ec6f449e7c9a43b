"""The xatlas unwrap, run as a child process by ``uv_unwrap.run_unwrap``.

    python -s -P unwrap_worker.py DIR

reads ``DIR/positions.npy`` ((V, 3) float32) and ``DIR/triangles.npy``
((T, 3) uint32), calls ``xatlas.parametrize`` and writes ``DIR/uvs.npy``
((T, 3, 2) float32 per-corner UVs in [0, 1], triangle order kept) under a
temporary name first, renamed into place only once complete: a child that
dies half-way leaves no ``uvs.npy``. It imports only numpy and xatlas (never
bpy or tessera), found in the folders listed in ``TESSERA_UNWRAP_PATH`` (the
ones the parent found them in), so that a segfault inside xatlas costs only
this process.

Exit status: 0 with ``uvs.npy`` written; 3 when xatlas cannot be imported;
2 for any other failure; the reason is the last line on stderr.
``TESSERA_UNWRAP_SELFTEST=segv`` makes the process raise SIGSEGV on itself
before unwrapping (the add-on's tests use it to check that a real dying
child costs only the unwrap).
"""
import os
import signal
import sys

NO_XATLAS = 3
FAILED = 2


def _die_with_parent():
    # Linux: the kernel kills this child when the process that started it goes,
    # so a killed Blender never leaves xatlas running.
    try:
        import ctypes
        ctypes.CDLL(None).prctl(1, signal.SIGKILL)       # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    parent = os.environ.get("TESSERA_UNWRAP_PARENT")
    if parent and os.getppid() != int(parent):           # the parent went before prctl
        os._exit(FAILED)


def _unwrap(folder):
    import numpy as np
    positions = np.load(os.path.join(folder, "positions.npy"), allow_pickle=False)
    triangles = np.load(os.path.join(folder, "triangles.npy"), allow_pickle=False)
    try:
        import xatlas
    except ImportError as e:
        print(f"xatlas cannot be imported: {e}", file=sys.stderr)
        return NO_XATLAS
    if os.environ.get("TESSERA_UNWRAP_SELFTEST") == "segv":
        os.kill(os.getpid(), signal.SIGSEGV)
    vmapping, indices, uvs = xatlas.parametrize(np.ascontiguousarray(positions, np.float32),
                                                np.ascontiguousarray(triangles, np.uint32))
    indices = np.asarray(indices, np.intp).reshape(-1, 3)
    if indices.shape != triangles.shape or not np.array_equal(np.asarray(vmapping)[indices], triangles):
        print("xatlas returned triangles that do not match the input", file=sys.stderr)
        return FAILED
    out = np.asarray(uvs, np.float32)[indices]
    if not np.isfinite(out).all():
        print("xatlas returned non-finite UVs", file=sys.stderr)
        return FAILED
    np.clip(out, 0.0, 1.0, out=out)
    part = os.path.join(folder, "uvs.part.npy")
    np.save(part, out)
    os.replace(part, os.path.join(folder, "uvs.npy"))
    return 0


def main(argv):
    _die_with_parent()
    sys.path[:0] = [p for p in os.environ.get("TESSERA_UNWRAP_PATH", "").split(os.pathsep) if p]
    if len(argv) != 2:
        print("usage: unwrap_worker.py DIR", file=sys.stderr)
        return FAILED
    try:
        return _unwrap(argv[1])
    except Exception as e:  # noqa: BLE001 - the reason goes to the parent as text
        print(f"{type(e).__name__}: {e}", file=sys.stderr)
        return FAILED


if __name__ == "__main__":
    sys.exit(main(sys.argv))
