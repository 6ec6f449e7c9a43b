"""Anti-aliasing above one rasterization pass: supersampling (SSAA), FXAA on
the finished image, and the 16 x 16 supersampled ground truth; TAA is in
temporal.py, the sample positions in samples.py. ``render_anti_aliased``
dispatches on the mode; ``tessera.render`` (renderer.py) calls it.
"""
from __future__ import annotations

from dataclasses import replace as _replace

import numpy as np

from . import pipeline
from .frame import Frame
from .passes import SPECS
from .plan import Stage
from .post import fxaa
from .samples import STANDARD_SAMPLES_16THS, halton, halton_jitter, sample_offsets, stratified_jitter  # noqa: F401
from .temporal import (CURRENT_WEIGHT, HISTORY_SAMPLES, TemporalHistory, clip_to_box,  # noqa: F401
                       reproject, render_temporal, taa_blend)

# The sub-sample a super-sampled frame's "centre" passes (depth, normal, uv, ...) are taken
# from: the one closest to the pixel centre.
_CENTRE = {2: 1, 3: 1, 4: 2}


def render_anti_aliased(scene, settings, *, progress=None, cancel=None, history=None):
    if settings.aa == "SSAA":
        return render_supersampled(scene, settings, progress=progress, cancel=cancel)
    if settings.aa == "TAA":
        return render_temporal(scene, settings, progress=progress, cancel=cancel, history=history)
    if settings.aa == "FXAA":
        frame = pipeline.render_pass(scene, _replace(settings, aa="NONE"), progress=progress, cancel=cancel)
        with frame.report.stage("fxaa", "FXAA 3.11 quality, on the sRGB-encoded image"):
            frame.color = fxaa(frame.color)
        return frame
    raise ValueError(f"anti-aliasing: unknown mode {settings.aa!r}")


def _box_down(image: np.ndarray, k: int) -> np.ndarray:
    H, W = image.shape[0] // k, image.shape[1] // k
    return image.reshape(H, k, W, k, *image.shape[2:]).mean(axis=(1, 3), dtype=np.float64).astype(np.float32)


def _sub_sampled(spec, values, k: int, H: int, W: int):
    """A pass of a k x k supersampled frame as the image's pass (PassSpec.supersampled)."""
    c = _CENTRE[k]
    if spec.supersampled == "mean":       # resolved by coverage: the sub-samples are the pixel's samples
        return _box_down(values, k)
    if spec.supersampled == "sum":
        return values.reshape(H, k, W, k).sum(axis=(1, 3))[..., None]
    centre = np.ascontiguousarray(values[c::k, c::k])
    # "centre/k": in the big frame's pixels, k of which make one of the image's
    return centre / np.float32(k) if spec.supersampled == "centre/k" else centre


def render_supersampled(scene, settings, *, progress=None, cancel=None):
    """SSAA k x k: the frame rendered at k times the resolution, shaded at every
    sample, then a box resolve (the mean of each k x k block); each pass as its row of
    the pass table says (the centre sub-sample's, the mean, the sum)."""
    k = int(round(np.sqrt(settings.aa_samples)))
    region = None
    if settings.region is not None:
        region = tuple(v * k for v in settings.region)
    big = _replace(settings, width=settings.width * k, height=settings.height * k, aa="NONE", region=region)
    frame = pipeline.render_pass(scene, big, progress=progress, cancel=cancel)
    H, W = settings.height, settings.width
    with frame.report.stage("resolve", f"SSAA {k}x{k}: box filter over {k * k} shaded samples per pixel",
                            stage=Stage.RESOLVE):
        passes = {name: _sub_sampled(SPECS[name], values, k, H, W) for name, values in frame.passes.items()}
        frame = Frame(_box_down(frame.color, k), frame.report, passes, _sub_samples(frame.cryptomatte, k, settings))
    return frame


def _sub_samples(cryptomatte, k, settings):
    """Cryptomatte of a k x k supersampled frame: each pixel's k^2 sub-samples are its samples."""
    if cryptomatte is None:
        return None
    H, W = settings.height, settings.width
    by_pixel = cryptomatte.triangles.reshape(H, k, W, k).transpose(0, 2, 1, 3).reshape(H, W, k * k)
    return _replace(cryptomatte, triangles=np.ascontiguousarray(by_pixel))




def render_ground_truth(scene, settings, per_axis: int = 16, seed: int = 0, cancel=None):
    """16 x 16 stratified supersampling with a box filter, by the same core: the
    mean of per_axis^2 jittered frames. Textures are sampled bilinearly at level 0
    so that the supersampling itself integrates them (no mip prefilter)."""
    single = _replace(settings, aa="NONE", texture_filter="BILINEAR")
    scene_bilinear = _replace_filters(scene)
    total = None
    for jx, jy in stratified_jitter(per_axis, seed):
        frame = pipeline.render_pass(scene_bilinear, single, cancel=cancel, jitter=(jx, jy))
        total = frame.color.astype(np.float64) if total is None else total + frame.color
    frame.color = (total / per_axis ** 2).astype(np.float32)
    frame.report.mark("ground truth", f"{per_axis}x{per_axis} stratified samples per pixel, box filter")
    return frame


def _replace_filters(scene):
    """The scene with every material's own texture filter set to follow the render setting."""
    if all(m.filter is None for m in scene.materials):
        return scene
    import copy  # noqa: PLC0415
    materials = []
    for m in scene.materials:
        m2 = copy.copy(m)
        m2.filter = None
        materials.append(m2)
    s2 = copy.copy(scene)
    s2.materials = materials
    return s2

