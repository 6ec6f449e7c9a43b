"""The memory budget: what a render will hold at its peak, estimated before anything is
allocated, and the refusal that names what dominates."""
from __future__ import annotations

import os

from . import limits as L
from .passes import frame_bytes_per_pixel
from .scene import RenderSettings, Scene

# corners (~260 B), clip coordinates and setup temporaries (~400 B), records (~90 B)
BYTES_PER_TRIANGLE = 750


def available_threads() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _bytes(n: float) -> str:
    for unit, size in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.2f} {unit}"
    return f"{int(n)} bytes"


class MemoryBudgetError(ValueError):
    """A render refused before allocating: ``need`` and ``budget`` in bytes, and
    ``parts``, the estimate by what holds it ("frame buffers", "triangles",
    "textures"), so that a caller can say what dominates."""

    def __init__(self, message: str, need: int, budget: float, parts: dict):
        super().__init__(message)
        self.need, self.budget, self.parts = need, budget, dict(parts)


def frame_memory(settings: RenderSettings) -> int:
    """Bytes of the frame's passes (passes.frame_bytes_per_pixel) and the tile workers'
    buffers: known from the settings alone, before a scene is built."""
    # SSAA renders a frame k x k times the size (aa_samples = k^2) before its resolve
    pixels = settings.width * settings.height * (settings.aa_samples if settings.aa == "SSAA" else 1)
    threads = settings.threads or available_threads()
    return (pixels * frame_bytes_per_pixel(settings.passes, settings.samples)
            + threads * L.TILE_SIZE ** 2 * settings.samples * 8)


def memory_parts(scene: Scene, settings: RenderSettings) -> dict:
    """The peak estimate of :func:`estimate_memory`, by what holds it."""
    # the packed copy of every distinct texture's pyramid (a 1 x N pyramid is 2x its level 0, not 4/3)
    distinct = {id(m.texture): m.texture for m in scene.materials if m.texture is not None}
    return {"frame buffers": frame_memory(settings),
            "triangles": sum(len(m.triangles) for m in scene.meshes) * BYTES_PER_TRIANGLE,
            "textures": sum(level.nbytes for t in distinct.values() for level in t.levels)}


def estimate_memory(scene: Scene, settings: RenderSettings) -> int:
    """Bytes the render will hold at its peak, estimated before anything is allocated."""
    return sum(memory_parts(scene, settings).values())


def check_budget(parts: dict, budget: float, setting: str = "RenderSettings.memory_budget") -> None:
    """Raise MemoryBudgetError if ``parts`` (bytes by what holds them) exceed ``budget``;
    the message names the largest part and ``setting``, where the budget is raised."""
    need = int(sum(parts.values()))
    if need <= budget:
        return
    top = max(parts, key=parts.get)
    raise MemoryBudgetError(
        f"render: needs about {_bytes(need)}, over the memory budget of {_bytes(budget)} ({setting}); "
        f"most of it is {top} ({_bytes(parts[top])}); reduce the resolution, samples, passes or texture "
        "sizes, or raise the budget", need, budget, parts)
