r"""World: the background colour, and the ambient light it gives.

A world Background node of colour C and strength s (unlinked) is a uniform
environment of radiance ``L = s C`` in every direction. A Lambertian surface
of albedo rho under it reflects

    L_out = integral over the hemisphere of (rho / pi) L cos(t) dw = rho L,

which is Tessera's ambient term ``k_a I_a`` with ``k_a = k_d = rho`` (core's
default ``ka = None``) and ``I_a = L``: so ``Scene.ambient = s C``. (No
occlusion: Blender's renderers shadow the world; Tessera does not.)
The same L is the background seen behind everything, with alpha 1; with
Film > Transparent the background is (0, 0, 0, 0) but the world still lights.

Without nodes, ``world.color``. A linked Color or Strength (sky, HDRI,
light-path tricks) falls back to the socket's value with a warning; no world
is black.

The world's Mist Pass settings become ``Scene.mist`` (world_mist), as Cycles
reads them for its Mist pass.
"""
from __future__ import annotations

import numpy as np

import tessera

from ._compat import uses_nodes
from .nodes import linked_source, output_node


def world_radiance(world, log) -> np.ndarray:
    """Uniform radiance (RGB, linear) of the world."""
    if world is None:
        return np.zeros(3)
    tree = world.node_tree
    if tree is None or not uses_nodes(world):
        return np.clip(np.array(world.color[:3], np.float64), 0, None)
    out = output_node(tree, "ShaderNodeOutputWorld")
    if out is None:
        return np.zeros(3)
    node, _ = linked_source(out.inputs["Surface"])
    if node is None:
        return np.zeros(3)
    if node.bl_idname != "ShaderNodeBackground":
        log.warn(f"world '{world.name}': '{node.name}' into the World Output is not supported; "
                 "the world's viewport colour is used")
        return np.clip(np.array(world.color[:3], np.float64), 0, None)
    color_in, strength_in = node.inputs["Color"], node.inputs["Strength"]
    for s in (color_in, strength_in):
        src, _ = linked_source(s)
        if src is not None:
            log.warn(f"world '{world.name}': '{src.name}' linked into the Background's {s.name} is not "
                     "supported (uniform colour only); using the input's value")
    c = np.array(color_in.default_value[:3], np.float64) * float(strength_in.default_value)
    return np.clip(c, 0, None)


def world_mist(world) -> tessera.Mist:
    """The world's Mist Pass settings (Blender's defaults without a world)."""
    if world is None:
        return tessera.Mist()
    mist = world.mist_settings
    return tessera.Mist(max(float(mist.start), 0.0), max(float(mist.depth), 0.0), mist.falloff)
