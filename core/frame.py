"""What a render returns (Frame) and how it stops early (RenderCancelled):
below every stage, so that each can import them."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .report import RenderReport


class RenderCancelled(Exception):
    """Raised when the ``cancel`` callback asked to stop; no frame is returned."""


@dataclass
class Frame:
    color: np.ndarray                 # (H, W, 4) float32 linear, premultiplied alpha, top row first
    depth: Optional[np.ndarray]       # (H, W) float32 axial camera depth, +inf for background
    normal: Optional[np.ndarray]      # (H, W, 3) float32 world-space shading normal
    uv: Optional[np.ndarray]          # (H, W, 2) float32
    report: RenderReport
    # (H, W, samples) int32: triangles covering each sample before the depth test
    coverage: Optional[np.ndarray] = None
    # (H, W) int32: the internal mesh_index pass (scene.INTERNAL_PASSES)
    mesh_index: Optional[np.ndarray] = None
    # (H, W) float32 / int32 / int32: the distance, triangle and mesh passes (scene.PASSES)
    distance: Optional[np.ndarray] = None
    triangle: Optional[np.ndarray] = None
    mesh: Optional[np.ndarray] = None
    # (H, W, 4) float32: Cycles' Vector pass in pixels, y up (motion.py)
    vector: Optional[np.ndarray] = None
    # the Cryptomatte passes' samples (tessera.cryptomatte.CryptomatteSamples): .layers() ranks them
    cryptomatte: Optional[object] = None
    # (H, W, 3) / (H, W) / (H, W, 3) / (H, W, 3) float32: Cycles' Position, Mist, Emission and
    # Diffuse Color (their definitions: passes.py)
    position: Optional[np.ndarray] = None
    mist: Optional[np.ndarray] = None
    emission: Optional[np.ndarray] = None
    diffuse_color: Optional[np.ndarray] = None
