"""Emission and Diffuse Color (passes.py): the scene rasterized once more per pass, UNLIT,
with every material reduced to the one term the pass shows.

UNLIT shades a surface as k_d (times its texture and vertex colours) + emission, and the
kernel resolves it by coverage as it resolves Combined. With emission set to 0 that is the
diffuse albedo Cycles' Diffuse Color writes (Principled: base colour x (1 - metallic), which
is Tessera's k_d); with k_d and its texture set to 0 it is the emission. The second pass has
the first one's settings (size, anti-aliasing, samples, culling, texture filter), so its
samples, their coverage and the texture footprints are the same: exact at every sample, and
nothing is computed unless a pass asks for it.
"""
from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np

from .passes import MATERIAL_PASSES

_DETAIL = {"emission": "every material's emission alone",
           "diffuse_color": "every material's k_d (times its texture), no emission"}


def _material_for(material, kind: str):
    m = copy.copy(material)
    if kind == "emission":
        m.texture, m.kd_value = None, np.zeros(3)
    else:
        m.emission = np.zeros(3)
    return m


def pass_scene(scene, kind: str):
    """The scene whose UNLIT colour is the ``kind`` pass (a shallow copy; meshes shared)."""
    out = copy.copy(scene)
    out.materials = [_material_for(m, kind) for m in scene.materials]
    return out


def add_material_passes(frame, scene, settings, render_one, cancel=None):
    """Set ``frame.emission`` / ``frame.diffuse_color`` (H, W, 3) float32 for the passes
    ``settings`` ask for; ``render_one(scene, settings, cancel)`` renders one frame with the
    settings' anti-aliasing (tessera.render without a TAA history)."""
    for kind in MATERIAL_PASSES:
        if kind not in settings.passes:
            continue
        unlit = replace(settings, passes=(), lighting="UNLIT", color=True, background=(0.0, 0.0, 0.0, 0.0))
        with frame.report.stage(f"{kind} pass", f"a second rasterization, UNLIT, {_DETAIL[kind]}"):
            rendered = render_one(pass_scene(scene, kind), unlit, cancel)
            setattr(frame, kind, np.ascontiguousarray(rendered.color[..., :3]))
    return frame
