"""The AA study's data: the methods it measures, a result per method and scene, the display
conversion every error is measured on, and the image shift of the temporal study's history."""
from __future__ import annotations

import contextlib
import math
import os
import statistics
import sys
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

import tessera
from tessera.texture import linear_to_srgb

DEFAULT_SCENES = ("thin_wires", "horizon_plane", "sun_spot", "camera_in_room", "suzanne_two_lights",
                  "instanced_grid", "no_uv_textured")
DEFAULT_TEMPORAL = ("thin_wires", "horizon_plane")
TAA_HISTORY_PHASES = 8
TAA_HISTORY_WARMUP = 16
CROP = 64
FAMILY_COLORS = {"NONE": "#444444", "SSAA": "#1f77b4", "MSAA": "#2ca02c", "FXAA": "#d62728",
                 "TAA": "#9467bd", "FILTER": "#ff7f0e", "TAA history": "#8c564b"}


@dataclass(frozen=True)
class Method:
    key: str            # what --methods takes: NONE, SSAA4, MSAA8, FXAA, TAA16, NEAREST, ...
    family: str         # NONE, SSAA, MSAA, FXAA, TAA, FILTER
    setting: str        # as shown: "-", "2x2", "4x", "16 sub-frames", "ANISOTROPIC"
    aa: str
    samples: int
    texture_filter: str = "TRILINEAR"

    @property
    def label(self):
        if self.family == "NONE":
            return "no AA"
        if self.family == "FXAA":
            return "FXAA"
        if self.family == "FILTER":
            return self.texture_filter.lower()
        if self.family == "SSAA":
            return f"SSAA {self.setting}"
        if self.family == "MSAA":
            return f"MSAA {self.setting}"
        return f"TAA {self.samples}"

    @property
    def textured_only(self):
        return self.family == "FILTER"

    def settings(self, base: tessera.RenderSettings, **kw) -> tessera.RenderSettings:
        from dataclasses import replace  # noqa: PLC0415
        return replace(base, aa=self.aa, aa_samples=self.samples, texture_filter=self.texture_filter, **kw)


def _methods():
    out = [Method("NONE", "NONE", "-", "NONE", 1)]
    out += [Method(f"SSAA{n}", "SSAA", f"{k}x{k}", "SSAA", n) for k, n in ((2, 4), (3, 9), (4, 16))]
    out += [Method(f"MSAA{n}", "MSAA", f"{n}x", "MSAA", n) for n in (2, 4, 8, 16)]
    out += [Method("FXAA", "FXAA", "3.11 quality", "FXAA", 1)]
    out += [Method(f"TAA{n}", "TAA", f"{n} sub-frames", "TAA", n) for n in (4, 8, 16, 32)]
    out += [Method(f, "FILTER", f, "NONE", 1, f) for f in ("NEAREST", "BILINEAR", "TRILINEAR", "ANISOTROPIC")]
    return out


METHODS = _methods()
BY_KEY = {m.key: m for m in METHODS}


@dataclass
class Result:
    scene: str
    method: Method
    image: np.ndarray                 # display sRGB (H, W, 3) float32
    times: list = field(default_factory=list)
    flip: float = math.nan
    psnr: float = math.nan
    ssim: float = math.nan
    flip_map: Optional[np.ndarray] = None
    workbench_aa: str = ""
    psnr_wb: float = math.nan
    flip_wb: float = math.nan
    ssim_wb: float = math.nan

    @property
    def ms(self):
        return 1e3 * statistics.median(self.times) if self.times else math.nan


@dataclass
class SceneReport:
    name: str
    path: str
    width: int
    height: int
    triangles: int
    textured: bool
    gt_seconds: float
    gt_cached: bool
    gt_image: np.ndarray
    results: list
    notes: list
    gt_per_axis: int = 16
    temporal: Optional[dict] = None   # label -> flicker; plus "_truth" mean |R_t - R_{t-1}|


def log(msg=""):
    print(msg, flush=True)


@contextlib.contextmanager
def quiet_stdout():
    """Blender's own C-level chatter (file reads, "Saved: ...") off stdout while inside."""
    sys.stdout.flush()
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):   # captured stdout without a descriptor
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, fd)
        os.close(saved)


# ---------------------------------------------------------------- images and metrics

def display(color) -> np.ndarray:
    """Linear premultiplied RGBA -> display sRGB RGB over black, clamped to [0, 1] (Standard view)."""
    return linear_to_srgb(np.asarray(color)[..., :3]).astype(np.float32)


def shift_image(img: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """The image content moved by (dx, dy) pixels (x right, y up; rows top first), bilinear, edges clamped."""
    H, W = img.shape[:2]
    xs = np.arange(W) - dx
    ys = np.arange(H) + dy            # y up: content moving up comes from the row below
    x0 = np.floor(xs).astype(int)
    y0 = np.floor(ys).astype(int)
    fx = (xs - x0)[None, :, None]
    fy = (ys - y0)[:, None, None]
    cx0, cx1 = np.clip(x0, 0, W - 1), np.clip(x0 + 1, 0, W - 1)
    cy0, cy1 = np.clip(y0, 0, H - 1), np.clip(y0 + 1, 0, H - 1)
    top = img[cy0][:, cx0] * (1 - fx) + img[cy0][:, cx1] * fx
    bottom = img[cy1][:, cx0] * (1 - fx) + img[cy1][:, cx1] * fx
    return (top * (1 - fy) + bottom * fy).astype(img.dtype)
