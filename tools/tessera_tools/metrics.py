"""The error of a test image against a reference, both display-referred: sRGB-encoded RGB in
[0, 1], (H, W, 3) float.

PSNR and SSIM from scikit-image (data range 1, SSIM over the colour axis with a 7-pixel window,
smaller for images under 7 pixels), mean FLIP from NVIDIA's ``flip-evaluator`` in LDR mode
(sRGB inputs, 67 pixels per degree, its default). Identical images have an infinite PSNR.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

PACKAGES = {"flip_evaluator": "flip-evaluator", "skimage": "scikit-image"}


@dataclass
class Errors:
    psnr: float             # dB, inf when identical
    flip: float             # mean FLIP
    ssim: float
    flip_map: np.ndarray    # (H, W) FLIP per pixel, or (H, W, 3) its magma colouring in [0, 1]


def missing(extra=()):
    """The pip names of the packages the metrics (and ``extra`` modules) need that are not installed."""
    out = []
    for module, name in (*PACKAGES.items(), *((m, m) for m in extra)):
        try:
            __import__(module)
        except ImportError:
            out.append(name)
    return out


def errors(reference: np.ndarray, test: np.ndarray, magma: bool = False) -> Errors:
    """PSNR, mean FLIP, SSIM and the FLIP map (magma-coloured if ``magma``) of ``test`` against ``reference``."""
    import flip_evaluator as flip  # noqa: PLC0415 - only the tools need it, not the add-on
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity  # noqa: PLC0415

    ref = np.ascontiguousarray(reference, np.float32)
    tst = np.ascontiguousarray(test, np.float32)
    if ref.shape != tst.shape:
        raise ValueError(f"images of different shapes: reference {ref.shape}, test {tst.shape}")
    mse = float(np.mean((ref.astype(np.float64) - tst) ** 2))
    psnr = math.inf if mse == 0 else float(peak_signal_noise_ratio(ref, tst, data_range=1.0))
    win = min(7, (min(ref.shape[:2]) - 1) // 2 * 2 + 1)      # odd, at most the image
    ssim = float(structural_similarity(ref, tst, data_range=1.0, channel_axis=-1, win_size=max(3, win)))
    fmap, mean, _ = flip.evaluate(ref, tst, "LDR", inputsRGB=True, applyMagma=magma)
    fmap = np.asarray(fmap, np.float32)
    fmap = np.clip(fmap, 0, 1) if magma else fmap.reshape(ref.shape[:2])
    return Errors(psnr=psnr, flip=float(mean), ssim=ssim, flip_map=fmap)
