"""``tessera.render``: the entry point, on top of every stage. NONE and MSAA are
one rasterization pass (pipeline.py); SSAA, FXAA and TAA build on passes
(aa.py, temporal.py)."""
from __future__ import annotations

from typing import Callable, Optional

from .aa import render_anti_aliased
from .frame import Frame
from .material_passes import add_material_passes
from .pipeline import render_pass
from .scene import RenderSettings, Scene


def render(scene: Scene, settings: Optional[RenderSettings] = None, *,
           progress: Optional[Callable[[float], None]] = None,
           cancel: Optional[Callable[[], bool]] = None,
           history=None) -> Frame:
    """Render ``scene`` with the anti-aliasing its settings ask for.

    ``progress(fraction)`` is called as tiles finish; ``cancel()`` is polled
    between stages and tile batches and raises RenderCancelled (no frame).
    ``history`` (a tessera.aa.TemporalHistory) carries TAA's history from one
    frame of an animation to the next."""
    settings = settings or RenderSettings()
    if not isinstance(settings, RenderSettings):
        raise ValueError(f"render: expected RenderSettings, got {type(settings).__name__}")
    frame = _render_one(scene, settings, progress, cancel, history)
    # Emission and Diffuse Color: rasterized again, with the same anti-aliasing and no TAA history
    return add_material_passes(frame, scene, settings, lambda s, st, c: _render_one(s, st, None, c, None), cancel)


def _render_one(scene, settings, progress, cancel, history) -> Frame:
    if settings.aa in ("NONE", "MSAA"):
        return render_pass(scene, settings, progress=progress, cancel=cancel)
    return render_anti_aliased(scene, settings, progress=progress, cancel=cancel, history=history)
