"""Every array a kernel call is handed, copied so that it ends at an inaccessible page.

A kernel that reads or writes past the end of any buffer it was given then faults
at once, wherever the allocator happened to put the array, instead of reading a
neighbour's memory silently and crashing only on some heap layouts (as a read of
a one-row stand-in at a triangle's row did: two viewport renderers, each with its
own copy of a scene, faulted on every run; one renderer never did).

``install()`` wraps the real ``tessera._kernels`` in every tessera module that
imported it: each call gets guarded copies of its array arguments (and of the
arrays in a dict argument), and what the kernel wrote is copied back into the
caller's arrays, so results are the kernel's own. Over-reads smaller than the
64-byte alignment slack go unseen; those are AddressSanitizer's
(scripts/asan_stress.sh)."""
from __future__ import annotations

import ctypes
import mmap
import sys

import numpy as np

_libc = ctypes.CDLL(None, use_errno=True)
_libc.mprotect.argtypes = (ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int)
PROT_NONE = 0
ALIGN = 64          # the kernels' vector loads want no more than this


def guarded_copy(array: np.ndarray) -> np.ndarray:
    """A copy of ``array`` whose last byte (within ALIGN) is followed by a page nobody may touch."""
    array = np.ascontiguousarray(array)
    span = -(-max(array.nbytes, 1) // ALIGN) * ALIGN
    pages = -(-span // mmap.PAGESIZE) + 1
    region = mmap.mmap(-1, pages * mmap.PAGESIZE)
    base = ctypes.addressof(ctypes.c_char.from_buffer(region))
    guard = base + (pages - 1) * mmap.PAGESIZE
    if _libc.mprotect(guard, mmap.PAGESIZE, PROT_NONE) != 0:
        raise OSError(ctypes.get_errno(), "mprotect of the guard page failed")
    start = (pages - 1) * mmap.PAGESIZE - span
    out = np.frombuffer(region, np.uint8, count=array.nbytes, offset=start).view(array.dtype).reshape(array.shape)
    out[...] = array
    out.flags.writeable = array.flags.writeable
    return out      # it holds the mapping: unmapped when the last view of it goes


class _Call:
    """One kernel call's guarded arguments and the arrays to copy its writes back into."""

    def __init__(self):
        self.copies = []

    def guard(self, value):
        if isinstance(value, np.ndarray):
            copy = guarded_copy(value)
            self.copies.append((value, copy))
            return copy
        if isinstance(value, dict):
            return {k: self.guard(v) for k, v in value.items()}
        return value

    def write_back(self):
        for original, copy in self.copies:
            if original.flags.writeable:
                original[...] = copy


class GuardedKernels:
    """tessera._kernels with every call's arrays guarded (see the module doc)."""

    def __init__(self, real):
        self._real = real
        self.calls = 0

    def __getattr__(self, name):
        attr = getattr(self._real, name)
        if not callable(attr):
            return attr

        def guarded(*args, **kwargs):
            call = _Call()
            try:
                result = attr(*(call.guard(a) for a in args), **{k: call.guard(v) for k, v in kwargs.items()})
            finally:
                call.write_back()
            self.calls += 1
            return result
        return guarded


def install() -> GuardedKernels:
    """Replace ``_kernels`` in every imported tessera module by one GuardedKernels."""
    import tessera  # noqa: F401, PLC0415 - its modules are the ones patched
    real = sys.modules["tessera._kernels"]
    proxy = GuardedKernels(real)
    for name, module in list(sys.modules.items()):
        if (name == "tessera" or name.startswith("tessera.")) and getattr(module, "_kernels", None) is real:
            module._kernels = proxy
    return proxy
