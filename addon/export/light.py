r"""Lights: Blender's watts -> Tessera's intensities, so a white diffuse surface matches Eevee and Cycles.

Tessera's diffuse term is ``k_d (I / r^2) max(0, n.l)`` (point and spot) or
``k_d E max(0, n.l)`` (sun), with ``k_d`` the albedo (material.py).

Point light of power P [W]
    Blender (Cycles' light sync, Eevee the same) spreads P over the sphere:
    radiant intensity ``P / (4 pi)`` W/sr, so the irradiance at distance r
    is ``P cos / (4 pi r^2)``. Blender's diffuse BSDF is ``albedo / pi``, so
    the outgoing radiance is ``albedo P cos / (4 pi^2 r^2)``. Equal to
    ``k_d (I/r^2) cos`` with ``k_d = albedo`` when

        I = P / (4 pi^2).

Spot light of power P
    Blender specifies a spot's power as that of the point light it would be
    (the cone cuts light away, it does not concentrate it): the same
    ``I = P / (4 pi^2)``, inside the cone of full angle ``spot_size`` whose
    outer ``spot_blend`` fraction fades with a smoothstep. Blender's mask is
    ``smoothstep((cos t - cos(size/2)) / ((1 - cos(size/2)) blend))``, which
    is exactly core's SpotLight(cone_angle=spot_size, blend=spot_blend).

Sun of strength S [W/m^2]
    S is the irradiance on a surface facing the sun, so the radiance is
    ``albedo S cos / pi``:  ``E = S / pi``.

Area light of power P (approximated, with a warning)
    Blender's area light is a one-sided Lambertian emitter of total flux P:
    radiance ``P / (pi A)``, radiant intensity ``(P / pi) cos t`` around its
    normal. Far from it that is a point source of on-axis intensity P/pi, so
    ``I = (P / pi) / pi = P / pi^2``; Tessera has no cosine-lobed source, so
    it becomes a SpotLight with a 180-degree cone and blend 1, whose mask
    ``smoothstep(cos t) = 3c^2 - 2c^3`` follows ``cos t`` within 0.1. Its size
    (soft shadows, the near field) is not modelled.

All: power x 2^exposure, colour x (blackbody colour when use_temperature),
x the light's diffuse factor. The light's radius (``shadow_soft_size``),
soft falloff and shadows are not modelled (Tessera has no shadows).

Checked against Eevee (5.3, shadows off, radius 0, black world, white
Lambert plane, linear EXR; EXR values are half floats, step 0.004 near 6):
point 1000 W at 2 m, on axis -> 6.3125 (formula 6.3326); sun 3 W/m^2 ->
0.9551 (0.9549); spot 1000 W -> 6.3125, and over a 64x48 frame with
spot_size 1.2 rad, blend 0.3 the cone and its fade agree to 0.2 % (median)
and 0.06 % in total; area 1000 W, 1 cm, 2 m on axis -> 25.22 (formula 25.33),
but off axis the smoothstep lobe is up to ~10 % above/below cos (a 64x48
frame 1 m under the light: median 11 %, total +5.5 %).
``tests/addon/test_export.py`` renders the point and the sun with Eevee and
core and requires 5 % (they agree to 0.15 %).

Directions: Blender lights shine down their local -Z axis.
"""
from __future__ import annotations

import math

import numpy as np

import tessera

from ._compat import uses_nodes


def _direction(matrix: np.ndarray):
    d = -matrix[:3, 2]
    n = float(np.linalg.norm(d))
    return d / n if n > 0 and np.isfinite(n) else None


def _custom_nodes(light) -> bool:
    """True when the light's node tree does more than Blender's default (white Emission, strength 1)."""
    tree = light.node_tree
    if tree is None or not uses_nodes(light):
        return False
    for node in tree.nodes:
        if node.bl_idname == "ShaderNodeOutputLight":
            continue
        if node.bl_idname != "ShaderNodeEmission":
            return True
        color, strength = node.inputs["Color"], node.inputs["Strength"]
        if (color.is_linked or strength.is_linked or tuple(color.default_value[:3]) != (1.0, 1.0, 1.0)
                or strength.default_value != 1.0):
            return True
    return False


def light_color(light) -> np.ndarray:
    c = np.array(light.color[:], np.float64)
    if getattr(light, "use_temperature", False):
        c = c * np.array(light.temperature_color[:], np.float64)
    return np.clip(c, 0, None)


def convert_light(obj, matrix: np.ndarray, log):
    """A tessera light for a Blender light object at ``matrix``; None when it gives no light."""
    light = obj.data
    name = obj.name
    power = float(light.energy) * 2.0 ** float(getattr(light, "exposure", 0.0))
    power *= float(getattr(light, "diffuse_factor", 1.0))
    if power < 0:
        log.warn(f"light '{name}': negative power {power:g} W is not supported; light skipped")
        return None
    if power == 0:
        return None
    if abs(getattr(light, "specular_factor", 1.0) - getattr(light, "diffuse_factor", 1.0)) > 1e-6:
        log.note(f"light '{name}': specular factor differs from the diffuse factor; the diffuse one is used")
    if _custom_nodes(light):
        log.warn(f"light '{name}': light nodes are ignored (as Eevee does); power and colour used")
    if not getattr(light, "normalize", True):
        log.warn(f"light '{name}': 'Normalize' off is not supported; power treated as normalized")
    color = light_color(light)
    position = matrix[:3, 3].copy()
    kind = light.type
    if kind in ("SUN", "SPOT", "AREA"):
        direction = _direction(matrix)
        if direction is None:
            log.warn(f"light '{name}': its transform has no direction (zero scale); light skipped")
            return None
    if kind == "POINT":
        return tessera.PointLight(position, intensity=power / (4 * math.pi ** 2), color=color, name=name)
    if kind == "SPOT":
        if getattr(light, "use_square", False):
            log.warn(f"light '{name}': square spot rendered as a round cone")
        size = min(max(float(light.spot_size), 1e-6), math.pi)
        return tessera.SpotLight(position, direction, intensity=power / (4 * math.pi ** 2),
                                 cone_angle=size, blend=min(max(float(light.spot_blend), 0.0), 1.0),
                                 color=color, name=name)
    if kind == "SUN":
        return tessera.SunLight(direction, irradiance=power / math.pi, color=color, name=name)
    if kind == "AREA":
        log.warn(f"light '{name}': area light approximated by a spot of the same power at its centre "
                 "(no size, no soft shadows)")
        return tessera.SpotLight(position, direction, intensity=power / math.pi ** 2, cone_angle=math.pi,
                                 blend=1.0, color=color, name=name)
    log.warn(f"light '{name}': light type {kind} is not supported; skipped")
    return None
