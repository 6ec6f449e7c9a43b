"""Where the engine's share of an F12 went: one record per view layer rendered.

``bpy.ops.render.render()`` is what headless users time, and most of it is not
``tessera.render``: Blender builds and evaluates the render depsgraph before it
calls the engine, the engine checks the memory budget, exports the scene,
renders and copies the frame into Blender's result. The engine fills a
``RenderTimings`` as it goes (``perf_counter`` seconds, so that a caller in the
same process can place the engine's start and end among its own clocks, e.g.
a ``render_pre`` handler's) and keeps the last render's records in ``LAST``;
the split is also the render's final status line and one console line.
Each phase also has its CPU time on the engine's thread: the export and the
result write run there alone, so that figure holds on a loaded machine (the
core's worker threads have their own counters in its report).
"""
from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field

# The engine's phases, in the order they run.
PHASES = ("memory budget", "export", "core render", "result write")


@dataclass
class RenderTimings:
    layer: str                                        # the view layer rendered
    started: float = 0.0                              # perf_counter at RenderEngine.render's entry
    finished: float = 0.0                             # ... and at its exit (0 while it runs)
    phases: dict = field(default_factory=dict)        # seconds per PHASES entry, summed over views
    phases_cpu: dict = field(default_factory=dict)    # the same in CPU seconds of the engine's thread
    export_steps: dict = field(default_factory=dict)  # export.Export.timings
    core_stages: dict = field(default_factory=dict)   # seconds per core report stage, summed over views
    core_counters: dict = field(default_factory=dict)  # the core report's counters (raster_cpu_ms, ...), summed
    completed: bool = False                           # False: failed or cancelled

    @contextmanager
    def phase(self, name: str):
        if name not in PHASES:
            raise ValueError(f"unknown render phase {name!r}: expected one of {PHASES}")
        start, start_cpu = time.perf_counter(), time.thread_time()
        try:
            yield
        finally:
            self.phases[name] = self.phases.get(name, 0.0) + (time.perf_counter() - start)
            self.phases_cpu[name] = self.phases_cpu.get(name, 0.0) + (time.thread_time() - start_cpu)

    def add_core_report(self, report) -> None:
        for stage in report.stages:
            if stage.ran:
                self.core_stages[stage.name] = self.core_stages.get(stage.name, 0.0) + stage.seconds
        for name, value in report.counters.items():
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                self.core_counters[name] = self.core_counters.get(name, 0) + value

    @property
    def seconds(self) -> float:
        """The engine's whole call, phases and the rest (reports, warnings, views)."""
        return max(0.0, self.finished - self.started) if self.finished else 0.0

    def summary(self) -> str:
        parts = [f"{name} {self.phases[name] * 1e3:.0f} ms" for name in PHASES if name in self.phases]
        return f"{self.seconds * 1e3:.0f} ms: " + ", ".join(parts)


# The records of the last render (one per view layer, in render order); a new
# render empties it when its first layer starts.
LAST: list = []


def start(layer: str, new_render: bool) -> RenderTimings:
    """A record for ``layer``. ``new_render``: the engine's first layer (Blender makes an engine
    per render and calls it once per view layer); a layer met again also starts a new render."""
    if new_render or any(r.layer == layer for r in LAST):
        LAST.clear()
    record = RenderTimings(layer=layer, started=time.perf_counter())
    LAST.append(record)
    return record


def last_render() -> tuple:
    """The last render's records: one ``RenderTimings`` per view layer."""
    return tuple(LAST)
