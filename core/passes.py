"""Every pass core makes, defined once; depth.py derives Position from the depth pass and
Mist from each sample's triangle, material_passes.py makes Emission and Diffuse Color.

Every pass but coverage, Mist, Emission, Diffuse Color and Cryptomatte comes from one
surface of each pixel, never a blend of two: the surface seen through the pixel centre
("the pixel's triangle"; under MSAA the nearest of the pixel's triangles holding the
centre, evaluated there, or where none holds it the one covering most samples, at its
point nearest the centre).

  depth      axial camera depth (z in camera space), +inf for background
  distance   Euclidean distance from the camera centre to the surface along the
             pixel centre's ray, +inf for background (depth is not distance)
  normal     world-space shading normal; uv: its texture coordinates
  position   Cycles' Position: the world-space point of that surface (the depth pass's
             point on the pixel centre's ray), 0 for background
  coverage   triangles covering each sample before the depth test
  triangle   the pixel's triangle, numbered over Scene.meshes' triangles in order
             (mesh 0's first, then mesh 1's...), -1 for background
  mesh       the index in Scene.meshes of the pixel's triangle's mesh, -1 for background
  vector     Cycles' Vector pass (motion.py): the pixel's surface point's motion in pixels,
             (previous - now, now - next) as (x, y, x, y), y up; 0 for background

The passes Cycles accumulates over a pixel's samples are resolved by coverage, as Combined
is: the mean over the pixel's samples (MSAA's, SSAA's sub-samples, TAA's sub-frames) of
each sample's own surface, background samples counting as the pass's background.

  mist       Cycles' Mist: per sample, m = clamp((d - start) / depth, 0, 1) ** falloff, d the
             distance from the camera to the surface the sample's ray meets (orthographic:
             its axial depth), falloff 2 (QUADRATIC), 1 (LINEAR) or 0.5 (INVERSE_QUADRATIC)
             (Scene.mist); the pixel is 1 - mean(1 - m), background samples counting m = 1
  emission   Cycles' Emission: Material.emission, 0 for background (material_passes.py)
  diffuse_color  Cycles' Diffuse Color: the diffuse albedo the shading uses, Material.kd
             times its texture (and vertex colours), 0 for background (material_passes.py).
             Cycles' Principled also takes off the share its specular layer reflects (none at
             Specular IOR Level 0; at the default 0.5, 4 to 19 % on the Cycles test's scene,
             more at grazing angles), which Blinn-Phong's k_d, summed with the specular, keeps
  cryptomatte_object, cryptomatte_material, cryptomatte_asset: Cryptomatte
             (core/cryptomatte.py): each pixel's ids ranked by the share of its samples whose
             visible triangle they name
"""
from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np


CRYPTOMATTE_PASSES = ("cryptomatte_object", "cryptomatte_material", "cryptomatte_asset")
MATERIAL_PASSES = ("emission", "diffuse_color")
PASSES = ("depth", "distance", "normal", "uv", "position", "coverage", "triangle", "mesh", "vector",
          "mist") + MATERIAL_PASSES + CRYPTOMATTE_PASSES
# Per-pixel data the core computes for itself (TAA's reprojection), never
# written to files: "mesh_index" is the "mesh" pass under its internal name.
INTERNAL_PASSES = ("mesh_index",)
# What the kernel must write for them: the depth of the pixel's surface; one id per pixel, the
# triangle's or its mesh's; the triangle's (the vector pass starts from it); every sample's visible triangle
DEPTH_PASSES = ("depth", "distance", "position")
ID_PASSES = ("triangle", "mesh", "mesh_index", "vector")
TRIANGLE_ID_PASSES = ("triangle", "vector")
SAMPLE_TRIANGLE_PASSES = CRYPTOMATTE_PASSES + ("mist",)
# Resolved over a frame's samples: SSAA and TAA take the mean of their sub-samples' values
SAMPLE_MEAN_PASSES = ("mist",)

# Blender's falloff names -> Cycles' exponent (blender/sync: film mist_falloff)
MIST_FALLOFFS = {"QUADRATIC": 2.0, "LINEAR": 1.0, "INVERSE_QUADRATIC": 0.5}


@dataclass
class Mist:
    """The world's mist settings (Blender's World > Mist Pass): the distance where mist starts,
    the distance over which it reaches 1, and the falloff's name (MIST_FALLOFFS)."""
    start: float = 5.0
    depth: float = 25.0
    falloff: str = "QUADRATIC"

    def __post_init__(self):
        for name in ("start", "depth"):
            value = getattr(self, name)
            if (not isinstance(value, numbers.Real) or isinstance(value, bool)
                    or not np.isfinite(value) or value < 0):
                raise ValueError(f"mist: {name} {value!r} must be a finite number >= 0")
            setattr(self, name, float(value))
        if not isinstance(self.falloff, str) or self.falloff not in MIST_FALLOFFS:
            raise ValueError(f"mist: falloff {self.falloff!r} is not one of {tuple(MIST_FALLOFFS)}")

    def of_distance(self, d: np.ndarray) -> np.ndarray:
        """Cycles' mist of distances ``d`` (a depth of 0 makes every distance 0, as Cycles' inverse does)."""
        inverse = 1.0 / self.depth if self.depth > 0 else 0.0
        m = np.clip((d - self.start) * inverse, 0.0, 1.0)
        exponent = MIST_FALLOFFS[self.falloff]
        return m if exponent == 1.0 else m * m if exponent == 2.0 else np.sqrt(m)


def asked(kind: tuple, passes) -> tuple:
    """The passes of ``kind`` that ``passes`` ask for, in ``kind``'s order."""
    return tuple(p for p in kind if p in passes)


def wants(kind: tuple, passes) -> bool:
    return bool(asked(kind, passes))
