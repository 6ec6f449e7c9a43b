"""Shading: Blinn-Phong, shading frequencies and vertex normals (the notes).

    L = k_a I_a + sum_lights [ k_d (I/r^2) max(0, n.l) + k_s (I/r^2) max(0, n.h)^p ]

The per-pixel evaluation is in kernels/shade.c. This module packs materials
and lights for it, computes normals, and lights the points that flat
(face centroid) and Gouraud (vertices) shading need, through the same C
function. ``blinn_phong_terms`` is the formula again in NumPy, for the
reference renderer and the tests.
"""
from __future__ import annotations

import numpy as np

from . import limits as L
from .scene import PointLight, SpotLight, SunLight


def face_normals(corner_pos: np.ndarray) -> np.ndarray:
    """Unit normals (p1 - p0) x (p2 - p0) of (T, 3, 3) triangles, in the input's
    precision; zero for degenerate ones."""
    a = corner_pos[:, 1] - corner_pos[:, 0]
    b = corner_pos[:, 2] - corner_pos[:, 0]
    # the cross product written out: np.cross is several times slower on big arrays
    n = np.empty_like(a)
    n[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    n[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    n[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    length = np.sqrt((n * n).sum(axis=1, keepdims=True))
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def vertex_normals(positions: np.ndarray, triangles: np.ndarray, face_n: np.ndarray) -> np.ndarray:
    """N_v = sum_i N_i / |sum_i N_i| over the faces around each vertex (the notes)."""
    idx = triangles.ravel()
    per_corner = np.repeat(face_n, 3, axis=0)
    sums = np.stack([np.bincount(idx, per_corner[:, k], minlength=len(positions)) for k in range(3)], axis=1)
    length = np.linalg.norm(sums, axis=1, keepdims=True)
    # A vertex whose faces cancel (or are all degenerate) gets +z rather than NaN.
    fallback = np.array([0.0, 0.0, 1.0])
    return np.where(length > 1e-30, sums / np.where(length > 1e-30, length, 1), fallback)


def pack_materials(materials, texture_index, default_filter: str, skip_unused: bool) -> np.ndarray:
    out = np.zeros((len(materials), L.MATERIAL_STRIDE), np.float32)
    for i, m in enumerate(materials):
        r = out[i]
        r[L.MAT_KD:L.MAT_KD + 3] = m.kd_value
        r[L.MAT_KS:L.MAT_KS + 3] = m.ks
        r[L.MAT_SHININESS] = m.shininess
        r[L.MAT_EMISSION:L.MAT_EMISSION + 3] = m.emission
        r[L.MAT_KA_FOLLOWS_KD] = m.ka is None
        if m.ka is not None:
            r[L.MAT_KA:L.MAT_KA + 3] = m.ka
        r[L.MAT_TEXTURE] = texture_index.get(id(m.texture), -1) if m.texture is not None else -1
        r[L.MAT_WRAP] = L.WRAP_CODES[m.wrap]
        r[L.MAT_FILTER] = L.FILTER_CODES[m.filter or default_filter]
        r[L.MAT_HAS_SPECULAR] = bool((m.ks > 0).any()) or not skip_unused
        r[L.MAT_HOLDOUT] = m.holdout
    return out


# Strength x colour, each validated <= float32's maximum, can exceed it as a
# product: stored as inf it would meet a zero cosine (inf * 0 = NaN) in the
# light loop and blacken the pixel. Clamped here, a huge light saturates the
# colour clamp instead, and a surface facing away from it keeps its ambient term.
_F32_MAX = float(np.finfo(np.float32).max)


def pack_lights(lights, origin: np.ndarray) -> np.ndarray:
    """Light records; positions relative to ``origin`` (the camera), like the corners."""
    out = np.zeros((max(len(lights), 1), L.LIGHT_STRIDE), np.float32)
    for i, light in enumerate(lights):
        r = out[i]
        if isinstance(light, SunLight):
            r[L.LIGHT_TYPE] = L.LIGHT_SUN
            r[L.LIGHT_DIRECTION:L.LIGHT_DIRECTION + 3] = light.direction
            r[L.LIGHT_INTENSITY:L.LIGHT_INTENSITY + 3] = np.minimum(light.irradiance * light.color, _F32_MAX)
            continue
        r[L.LIGHT_TYPE] = L.LIGHT_SPOT if isinstance(light, SpotLight) else L.LIGHT_POINT
        r[L.LIGHT_POSITION:L.LIGHT_POSITION + 3] = light.position - origin
        r[L.LIGHT_INTENSITY:L.LIGHT_INTENSITY + 3] = np.minimum(light.intensity * light.color, _F32_MAX)
        if isinstance(light, SpotLight):
            cos_outer = np.cos(light.cone_angle / 2)
            r[L.LIGHT_DIRECTION:L.LIGHT_DIRECTION + 3] = light.direction
            r[L.LIGHT_COS_OUTER] = cos_outer
            r[L.LIGHT_COS_INNER] = cos_outer + light.blend * (1 - cos_outer)
        else:
            assert isinstance(light, PointLight)
    return out


def light_points(kernels, ip, fp, lights, positions, normals, shininess) -> np.ndarray:
    """(N, 6) diffuse RGB + specular RGB light sums at points, via the C light loop.

    A negative shininess means 'no specular' (material with k_s = 0)."""
    out = np.zeros((len(positions), 6), np.float32)
    if len(positions):
        kernels.light_points(ip, fp, lights,
                             np.ascontiguousarray(positions, np.float32),
                             np.ascontiguousarray(normals, np.float32),
                             np.ascontiguousarray(shininess, np.float32), out)
    return out


def blinn_phong_terms(P, n, v, lights, shininess, origin=np.zeros(3)):
    """NumPy reference of kernels/shade.c light_terms_batch: (diffuse, specular) sums, each (N, 3).

    P, n, v are (N, 3) (n and v unit); ``lights`` are scene light objects;
    P is relative to ``origin``."""
    P = np.asarray(P, np.float64)
    diffuse = np.zeros_like(P)
    specular = np.zeros_like(P)
    shininess = np.broadcast_to(np.asarray(shininess, np.float64), (len(P),))
    r2_min = np.float64(np.float32(L.LIGHT_MIN_DISTANCE)) ** 2
    for light in lights:
        if isinstance(light, SunLight):
            l = np.broadcast_to(-light.direction, P.shape)
            scale = np.ones(len(P))
            intensity = light.irradiance * light.color
        else:
            d = (light.position - origin) - P
            r2 = (d * d).sum(axis=1)
            length = np.sqrt(r2)
            l = np.where(r2[:, None] > 0, d / np.where(length > 0, length, 1)[:, None], n)
            scale = 1.0 / np.maximum(r2, r2_min)
            intensity = light.intensity * light.color
            if isinstance(light, SpotLight):
                cos_outer = np.cos(light.cone_angle / 2)
                cos_inner = cos_outer + light.blend * (1 - cos_outer)
                cos_angle = -(l @ light.direction)
                if cos_inner > cos_outer:
                    t = np.clip((cos_angle - cos_outer) / (cos_inner - cos_outer), 0, 1)
                    scale = scale * t * t * (3 - 2 * t)
                else:
                    scale = scale * (cos_angle >= cos_outer)
        ndl = (n * l).sum(axis=1)
        h = l + v
        h = h / np.linalg.norm(h, axis=1, keepdims=True)
        ndh = np.maximum((n * h).sum(axis=1), 0)
        diffuse += intensity * (np.maximum(ndl, 0) * scale)[:, None]
        specular += intensity * (ndh ** shininess * scale)[:, None]
    return diffuse, specular
