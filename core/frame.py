"""What a render returns (Frame) and how it stops early (RenderCancelled):
below every stage, so that each can import them."""
from __future__ import annotations

from typing import Optional

import numpy as np

from .passes import FRAME_PASSES
from .report import RenderReport


class RenderCancelled(Exception):
    """Raised when the ``cancel`` callback asked to stop; no frame is returned."""


class Frame:
    """A finished render: ``color`` (H, W, 4) float32 linear, premultiplied alpha, top row
    first; ``report``; ``passes``, the passes it made by name (tessera.passes.PASS_TABLE
    defines each: its shape, type and background), also read as attributes (``frame.depth``
    is None when the render did not make it); ``cryptomatte``, the Cryptomatte passes'
    samples (tessera.cryptomatte.CryptomatteSamples: .layers() ranks them)."""

    def __init__(self, color: np.ndarray, report: RenderReport, passes: Optional[dict] = None,
                 cryptomatte=None, **named):
        unknown = set(named) - set(FRAME_PASSES)
        if unknown:
            raise TypeError(f"Frame: unknown pass {sorted(unknown)[0]!r}; known: {', '.join(FRAME_PASSES)}")
        self.color, self.report, self.cryptomatte = color, report, cryptomatte
        self.passes = {}
        for name, values in {**(passes or {}), **named}.items():
            setattr(self, name, values)

    def __getattr__(self, name):
        # only reached for names that are no attribute: the passes
        if name in FRAME_PASSES:
            return self.__dict__["passes"].get(name)
        raise AttributeError(f"'Frame' object has no attribute {name!r}")

    def __setattr__(self, name, value):
        if name not in FRAME_PASSES:
            object.__setattr__(self, name, value)
        elif value is None:
            self.passes.pop(name, None)
        else:
            self.passes[name] = value

    def without(self, names) -> "Frame":
        """The frame without the passes ``names`` (the arrays shared, not copied)."""
        return Frame(self.color, self.report, {k: v for k, v in self.passes.items() if k not in names},
                     None if "cryptomatte" in names else self.cryptomatte)

    def __repr__(self) -> str:
        H, W = self.color.shape[:2]
        return f"Frame({W}x{H}, passes {', '.join(self.passes) or '(none)'})"
