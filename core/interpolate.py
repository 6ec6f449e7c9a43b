"""Perspective-correct interpolation: the notes' weights in NumPy.

The kernel (kernels/interpolate.c) interpolates each corner attribute with
``lambda'_k = (lambda_k / w_k) / sum_j lambda_j / w_j``; this is the same
formula for the reference renderer.
"""
from __future__ import annotations

import numpy as np


def perspective_weights(lam: np.ndarray, inv_w: np.ndarray) -> np.ndarray:
    """Screen barycentrics (.., 3) and per-vertex 1/w (.., 3) to 3D weights (.., 3)."""
    s = lam * inv_w
    return s / s.sum(axis=-1, keepdims=True)
