"""One 3D view in Rendered mode: what the engine's ``view_update`` and
``view_draw`` do, in a plain class the tests can drive.

``update(depsgraph)`` (view_update, main thread) brings the exported scene up
to date and reads the settings; ``draw(engine, context, depsgraph)``
(view_draw, main thread, the only call made while the user navigates) reads
the view, asks the worker for a new image if anything changed, uploads the
newest finished step and draws it, and asks Blender for another redraw while
the worker has work left (``tag_redraw``), so every step shows. Nothing here
waits for a render: the worker (tessera.ProgressiveRenderer) renders on its
own thread from numpy snapshots and never touches bpy.

While the view keeps changing (two changes less than ``MOVING_SECONDS``
apart) each request starts with a coarse frame at 1/``viewport_navigation``
of the resolution; once the view rests, the full-resolution frame follows and
then ``viewport_samples`` jittered sub-frames accumulate (TAA).
"""
from __future__ import annotations

import dataclasses
import time
from typing import Optional

import tessera

from ..export.budget import budget_bytes
from ..settings import core_settings, scaled_scene
from .camera import ViewState, view_state
from .sync import ViewportSync

MOVING_SECONDS = 0.25


@dataclasses.dataclass(frozen=True)
class ViewSettings:
    """The viewport's settings from ``scene.tessera``, compared to see a change."""
    lighting: str
    shading: str
    texture_filter: str
    backface_culling: bool
    two_sided: bool
    ambient: float
    threads: int
    samples: int
    resolution_scale: float
    navigation_divisor: int
    memory_budget: float

    @classmethod
    def of(cls, props) -> "ViewSettings":
        return cls(props.lighting, props.shading, props.texture_filter, bool(props.backface_culling),
                   bool(props.two_sided), float(props.ambient), int(props.threads),
                   int(props.viewport_samples), float(props.viewport_resolution_scale),
                   int(props.viewport_navigation), float(props.memory_budget))


@dataclasses.dataclass(frozen=True)
class Request:
    """What the worker was last asked for, to tell whether a new view differs."""
    scene_generation: int
    settings: ViewSettings
    view: ViewState


class RegionView:
    """One region's image: its worker, what it last asked for, its GPU texture.
    A 3D view has one region, or four in quad view; each renders on its own."""

    def __init__(self):
        self.worker = tessera.ProgressiveRenderer()
        self.requested: Optional[Request] = None
        self.last_change = -1.0
        self.drawer = None
        self.drawn: Optional[tessera.ViewFrame] = None
        self.error: Optional[str] = None     # the view itself cannot be rendered (a singular matrix)

    def frame(self) -> Optional[tessera.ViewFrame]:
        """The newest finished step, or None (also while the view's border covers nothing)."""
        if self.requested is not None and self.requested.view.border == ():
            return None
        return self.worker.latest()

    def close(self) -> None:
        self.worker.close(timeout=0)
        if self.drawer is not None:
            self.drawer.free()
            self.drawer = None


# Regions kept per 3D view: quad view's four and one more; the least recently drawn goes first.
MAX_REGIONS = 5


class ViewportSession:
    def __init__(self, drawer_factory=None):
        self.sync = ViewportSync()
        self.settings: Optional[ViewSettings] = None
        self.error: Optional[str] = None
        self._memory_budget = None
        self._drawer_factory = drawer_factory
        self.regions: dict = {}       # region key -> RegionView, least recently drawn first

    def region(self, key=None) -> RegionView:
        """The RegionView of region ``key`` (``region.as_pointer()``; None for a lone view), made on first use."""
        view = self.regions.pop(key, None) or RegionView()
        self.regions[key] = view
        while len(self.regions) > MAX_REGIONS:
            self.regions.pop(next(iter(self.regions))).close()
        return view

    @property
    def worker(self) -> tessera.ProgressiveRenderer:
        """The lone view's worker (region None)."""
        return self.region(None).worker

    # -- view_update --------------------------------------------------------------------
    def update(self, depsgraph) -> None:
        """Sync the scene; an error (a mesh core rejects) is kept for draw() to show."""
        scene = depsgraph.scene
        try:
            self.sync.update(depsgraph)
            self.read_settings(scene)
            self.error = None
        except (ValueError, MemoryError) as e:
            self.error = str(e)

    def read_settings(self, scene) -> None:
        """``scene.tessera``'s viewport settings. Also read at every draw: setting an
        add-on's property from Python tags no depsgraph update, so view_update may not hear of it."""
        settings = ViewSettings.of(scene.tessera)
        if settings != self.settings:
            self.settings = settings
            self._memory_budget = budget_bytes(scene.tessera)

    # -- view_draw ----------------------------------------------------------------------
    def divisor(self, pixel_size: int) -> float:
        return max(1, int(pixel_size)) / max(0.01, self.settings.resolution_scale)

    def request_view(self, view: ViewState, now: Optional[float] = None, region=None) -> bool:
        """Ask region ``region``'s worker for ``view`` unless it is what it was last asked for; True if asked."""
        if self.sync.scene is None or self.settings is None or self.error is not None:
            return False
        rv = self.region(region)
        want = Request(self.sync.generation, self.settings, view)
        if want == rv.requested:
            return False
        now = time.monotonic() if now is None else now
        moving = rv.requested is not None and now - rv.last_change < MOVING_SECONDS
        if view.border == ():
            rv.requested, rv.last_change = want, now
            return False        # a border that covers no pixel: nothing to render
        s = self.settings
        scene = scaled_scene(self.sync.scene, s.ambient)
        scene.camera = view.camera()      # raises ValueError for a view core cannot take
        width, height = view.size
        settings = core_settings(s, width, height, self.sync.background, view.render_region(),
                                 self._memory_budget, aa="NONE")
        rv.requested, rv.last_change = want, now
        rv.worker.request(scene, settings, samples=s.samples,
                          preview_divisor=s.navigation_divisor if moving else 1)
        return True

    def frame(self, region=None) -> Optional[tessera.ViewFrame]:
        return self.region(region).frame()

    def status(self, region=None) -> str:
        rv = self.region(region)
        error = self.error or rv.error
        if error is not None:
            return f"Tessera: {error}"
        worker = rv.worker
        failed = worker.error()
        if failed is not None:
            return f"Tessera: {failed[1]}"
        f = worker.latest()
        if f is None:
            return "Tessera: rendering"
        what = "preview" if not f.samples else f"{f.samples}/{self.settings.samples} samples"
        return f"Tessera: {f.size[0]}x{f.size[1]} {what}, {f.seconds * 1e3:.0f} ms"

    def draw(self, engine, context, depsgraph) -> None:
        """view_draw: request the view if it changed, draw the newest frame, ask for redraws while busy."""
        if self.sync.scene is None and self.error is None:
            self.update(depsgraph)
        scene = depsgraph.scene
        key = context.region.as_pointer()
        view = None
        if self.sync.scene is not None:
            self.read_settings(scene)
            view = view_state(context.region, context.region_data, context.space_data, scene, depsgraph,
                              self.divisor(engine.get_preview_pixel_size(scene)))
        rv = self.region(key)
        if view is not None:
            try:
                self.request_view(view, region=key)
                rv.error = None
            except ValueError as e:       # a view core cannot take (a singular matrix)
                rv.error = str(e)
        # busy is asked before the frame is taken: a step finished in between is
        # then still drawn by the redraw this tags (asked after, it would be lost)
        busy = rv.worker.busy()
        frame = rv.frame()
        if frame is not None and view is not None:
            self._draw_frame(engine, scene, rv, frame, view)
        if busy:
            engine.tag_redraw()
        engine.update_stats("", self.status(key))

    def _draw_frame(self, engine, scene, rv: RegionView, frame: tessera.ViewFrame, view: ViewState) -> None:
        if rv.drawer is None:
            factory = self._drawer_factory
            if factory is None:
                from .draw import FrameDrawer  # noqa: PLC0415 - gpu is imported only to draw
                factory = FrameDrawer
            rv.drawer = factory()
        if frame is not rv.drawn:
            rv.drawer.update(frame.color, frame.peak)
            rv.drawn = frame
        x, y, w, h = draw_rect(frame, view)
        rv.drawer.draw(scene, x, y, w, h, bind=engine.bind_display_space_shader,
                       unbind=engine.unbind_display_space_shader)

    def close(self) -> None:
        for rv in self.regions.values():
            rv.close()
        self.regions.clear()


def draw_rect(frame: tessera.ViewFrame, view: ViewState) -> tuple:
    """Where ``frame``'s pixels go in the region (x, y, width, height), y up:
    its region of its size, scaled to the region's size (a coarse or an older
    frame is stretched over the same place)."""
    (rw, rh), (fw, fh) = view.region_size, frame.size
    x0, y0, x1, y1 = frame.region
    sx, sy = rw / fw, rh / fh
    return x0 * sx, y0 * sy, (x1 - x0) * sx, (y1 - y0) * sy
