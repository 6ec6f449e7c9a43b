"""Progressive rendering for an interactive view: one worker thread that always
renders the newest request, a coarse frame first and then jittered sub-frames
accumulated into the full-resolution frame until nothing is left to add.

A request is a snapshot (a ``Scene`` whose arrays nobody changes afterwards and
the ``RenderSettings`` of the full-resolution frame); the caller keeps making
new ones and never waits. A newer request replaces a pending one (the stale one
is dropped unrendered) and cancels the one being rendered at its next cancel
point, so the worker's work is always for the latest view.

The steps of a request:
1. with ``preview_divisor`` d > 1, one frame at 1/d of the resolution, no AA
   (shown scaled up while the view moves);
2. ``samples`` = 1: one full-resolution frame, no AA;
   ``samples`` = N > 1: N Halton-jittered sub-frames at full resolution, each
   step showing the mean of those so far. After the N-th it is TAA's frame of N
   sub-frames, bit for bit the frame ``tessera.render`` gives with ``aa="TAA"``,
   ``aa_samples=N`` (same jitter sequence, same mip bias, same sum).
"""
from __future__ import annotations

import dataclasses
import threading
import time
from typing import Callable, Optional

import numpy as np

from . import pipeline
from .frame import RenderCancelled
from .samples import halton_jitter
from .scene import RenderSettings, Scene
from .temporal import subframe_settings


@dataclasses.dataclass(frozen=True)
class ViewFrame:
    """One finished step of a request."""
    color: np.ndarray       # (h, w, 4) float32 premultiplied RGBA, top row first: the region's pixels only
    region: tuple           # (x0, y0, x1, y1) of ``color`` in the step's frame, y up, half-open
    size: tuple             # (width, height) of the step's frame: the full one, or 1/d of it
    generation: int         # the request's number (request() returns it)
    samples: int            # sub-frames in ``color``: 0 for the coarse preview
    final: bool             # nothing more will be added to this request
    seconds: float          # from the request to this step's end
    report: object = None   # the step's RenderReport
    peak: float = 0.0       # the largest value in ``color`` (NaN if there were one): lets a display skip its clamp

    @property
    def full_resolution(self) -> bool:
        return self.samples > 0


@dataclasses.dataclass(frozen=True)
class _Request:
    scene: Scene
    settings: RenderSettings
    samples: int
    preview_divisor: int
    generation: int
    submitted: float


def preview_size(width: int, height: int, divisor: int) -> tuple:
    """The coarse frame's size: each side divided, rounded up (at least 1 pixel)."""
    return max(1, -(-width // divisor)), max(1, -(-height // divisor))


def _scaled_region(region, width, height, divisor):
    """The region in the coarse frame's pixels: each coarse pixel spans width/w
    full-resolution ones (not quite ``divisor`` where a side does not divide), so
    the region is scaled by that and rounded outwards."""
    if region is None:
        return None
    x0, y0, x1, y1 = region
    w, h = preview_size(width, height, divisor)
    cx0, cy0 = min(x0 * w // width, w - 1), min(y0 * h // height, h - 1)
    return (cx0, cy0, max(min(-(-x1 * w // width), w), cx0 + 1), max(min(-(-y1 * h // height), h), cy0 + 1))


def _crop(color: np.ndarray, region) -> np.ndarray:
    if region is None:
        return color
    x0, y0, x1, y1 = region
    H = color.shape[0]
    return np.ascontiguousarray(color[H - y1:H - y0, x0:x1])


class ProgressiveRenderer:
    """The worker. ``on_frame(frame)``, if given, is called on the worker thread
    after each step (keep it short and thread-safe: it must not touch the
    caller's UI toolkit); ``latest()`` gives the newest finished step."""

    def __init__(self, on_frame: Optional[Callable[[ViewFrame], None]] = None, name: str = "tessera-view"):
        self._on_frame = on_frame
        self._lock = threading.Condition()
        self._pending: Optional[_Request] = None
        self._current: Optional[_Request] = None
        self._latest: Optional[ViewFrame] = None
        self._error: Optional[tuple] = None
        self._closing = False
        self._generation = 0
        self.dropped = 0          # requests replaced before they started
        self.cancelled = 0        # requests cancelled while rendering
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    # -- the caller's side ------------------------------------------------------------
    def request(self, scene: Scene, settings: RenderSettings, samples: int = 1, preview_divisor: int = 1) -> int:
        """Queue a render of ``scene``; returns its generation number."""
        if not isinstance(samples, int) or not 1 <= samples <= 1024:
            raise ValueError(f"progressive render: samples {samples!r} must be an integer in [1, 1024]")
        if not isinstance(preview_divisor, int) or not 1 <= preview_divisor <= 64:
            raise ValueError(f"progressive render: preview_divisor {preview_divisor!r} must be an integer in [1, 64]")
        with self._lock:
            if self._closing:
                raise RuntimeError("progressive render: the renderer is closed")
            self._generation += 1
            if self._pending is not None:
                self.dropped += 1
            self._pending = _Request(scene, settings, samples, preview_divisor, self._generation,
                                     time.perf_counter())
            self._lock.notify_all()
            return self._generation

    def latest(self) -> Optional[ViewFrame]:
        with self._lock:
            return self._latest

    def error(self) -> Optional[tuple]:
        """(generation, message) of the last request that failed, or None."""
        with self._lock:
            return self._error

    @property
    def generation(self) -> int:
        return self._generation

    def busy(self) -> bool:
        """Work is pending or being rendered."""
        with self._lock:
            return self._pending is not None or self._current is not None

    def wait(self, generation: Optional[int] = None, timeout: float = 60.0, final: bool = True) -> Optional[ViewFrame]:
        """Block until request ``generation`` (default: the newest) has a step
        (its last one if ``final``) or failed, or ``timeout`` passed; the newest
        frame then. For scripts and tests: an interactive caller polls latest()."""
        deadline = time.monotonic() + timeout
        with self._lock:
            generation = self._generation if generation is None else generation
            while True:
                f = self._latest
                if f is not None and f.generation >= generation and (f.final or not final):
                    return f
                if self._error is not None and self._error[0] >= generation:
                    return f
                if f is not None and f.generation > generation:
                    return f
                left = deadline - time.monotonic()
                if left <= 0 or self._closing:
                    return f
                self._lock.wait(left)

    def close(self, timeout: float = 30.0) -> None:
        """Stop the worker (cancelling its render) and wait for it."""
        with self._lock:
            self._closing = True
            self._pending = None
            self._lock.notify_all()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    # -- the worker -------------------------------------------------------------------
    def _stale(self) -> bool:
        return self._pending is not None or self._closing

    def _cancel(self) -> bool:
        return self._stale()

    def _run(self):
        while True:
            with self._lock:
                while self._pending is None and not self._closing:
                    self._lock.wait()
                if self._closing:
                    return
                request, self._pending = self._pending, None
                self._current = request
            try:
                self._render(request)
            except RenderCancelled:
                with self._lock:
                    self.cancelled += 1
            except Exception as e:  # noqa: BLE001 - reported to the caller, the worker lives on
                with self._lock:
                    self._error = (request.generation, f"{type(e).__name__}: {e}" if not isinstance(e, ValueError)
                                   else str(e))
                    self._lock.notify_all()
            finally:
                with self._lock:
                    self._current = None
                    self._lock.notify_all()

    def _publish(self, request, color, region, size, samples, final, report):
        color = _crop(color, region)
        peak = float(color.max())
        frame = ViewFrame(color, region or (0, 0, *size), size, request.generation, samples,
                          final, time.perf_counter() - request.submitted, report, peak)
        with self._lock:
            if self._stale() and not final:
                return
            self._latest = frame
            if self._error is not None and self._error[0] < request.generation:
                self._error = None
            self._lock.notify_all()
        if self._on_frame is not None:
            self._on_frame(frame)

    def _render(self, r: _Request):
        s = r.settings
        if r.preview_divisor > 1:
            w, h = preview_size(s.width, s.height, r.preview_divisor)
            region = _scaled_region(s.region, s.width, s.height, r.preview_divisor)
            coarse = dataclasses.replace(s, width=w, height=h, region=region, aa="NONE", passes=())
            frame = pipeline.render_pass(r.scene, coarse, cancel=self._cancel)
            self._publish(r, frame.color, region, (w, h), 0, False, frame.report)
        if r.samples == 1:
            frame = pipeline.render_pass(r.scene, dataclasses.replace(s, aa="NONE", passes=()), cancel=self._cancel)
            self._publish(r, frame.color, s.region, (s.width, s.height), 1, True, frame.report)
            return
        single = subframe_settings(s, r.samples, passes=())
        total = None
        for n, (jx, jy) in enumerate(halton_jitter(r.samples), start=1):
            frame = pipeline.render_pass(r.scene, single, cancel=self._cancel, jitter=(jx, jy))
            if total is None:
                total = frame.color.astype(np.float64)
            else:
                total += frame.color
            self._publish(r, (total / n).astype(np.float32), s.region, (s.width, s.height), n,
                          n == r.samples, frame.report)
