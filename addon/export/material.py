r"""Materials: Blender node materials -> ``tessera.Material``.

What is read
------------
The active Material Output (target All or Eevee), its Surface input, through
reroutes, to one shader node:

* **Principled BSDF** - Base Color (a value, or an Image Texture node linked
  straight into it), Metallic, Roughness, IOR, Specular IOR Level (``Specular``
  before 4.0), Specular Tint, Emission Color x Emission Strength. Anything else
  linked into those inputs falls back to the input's own value, with a warning;
  transmission, alpha, coat, sheen and subsurface are not rendered (warning).
* **Diffuse BSDF** - Color (value or image), no specular.
* **Emission** - Color x Strength as emission, black diffuse.
* **Holdout** - a holdout material: hides what is behind it, written as
  transparent black (as a holdout collection is).
* anything else (a Mix Shader, Glass, Transparent, a node group ...) - the
  Viewport Display colour (``material.diffuse_color``), with a warning naming
  the material and the node, since the image then differs from Blender's;
  a material without nodes uses that colour too, as Workbench does (a note).
* nothing in Surface but something in Volume - a volume-only material
  (``MaterialInfo.volume_only``): Tessera draws no volumes, so the faces
  using it are left out (one warning naming the objects, in the export)
  rather than drawn as an opaque black surface.

Diffuse
-------
``k_d = base_color * (1 - metallic)``.  Blender's diffuse BSDF is
albedo/pi; the 1/pi lives in the light conversion (see light.py), so k_d is the
albedo itself.

Specular (Roughness, Specular IOR Level -> k_s, p)
--------------------------------------------------
Tessera's specular term is ``k_s (I/r^2) max(0, n.h)^p`` with ``I`` the
light's value *already divided by pi* (light.py: I = E_true / pi, so that
``k_d I/r^2 cos`` is Blender's albedo/pi diffuse).

1. Blender's roughness r is perceptual: the GGX width is ``alpha = r^2``.
2. The normalized Blinn-Phong distribution ``D_p(h) = (p+2)/(2 pi) (n.h)^p``
   has its peak ``(p+2)/(2 pi)``; GGX peaks at ``D(n.h = 1) = 1/(pi alpha^2)``.
   Equal peaks (the same curvature at the top, as Walter et al. 2007 map
   Beckmann to Phong) give

       p = 2 / alpha^2 - 2.

3. The microfacet BRDF ``f = D F G / (4 (n.l)(n.v))`` with the
   Kelemen/Szirmay-Kalos visibility ``G / (4 (n.l)(n.v)) ~ 1 / (4 (l.h)^2)``,
   near the highlight (l.h ~ 1), is ``f ~ F0 (p+2)/(8 pi) (n.h)^p``.
   Outgoing radiance ``f E_true (n.l)``; Tessera computes
   ``k_s (E_true/pi) (n.h)^p`` (no n.l on the specular term, ~1 at the
   highlight of a light above the surface), hence

       k_s = pi F0 (p+2) / (8 pi) = F0 (p+2) / 8 = F0 / (4 alpha^2).

4. Fresnel at normal incidence, Blender 4.x/5.x Principled: the dielectric
   ``F0 = ((ior-1)/(ior+1))^2 * 2 * specular_ior_level * specular_tint``
   (level 0.5 leaves the IOR's F0, 0.04 at IOR 1.5; 0 removes the
   reflection), blended to the base colour by Metallic:
   ``F0 = (1-metallic) F0_dielectric + metallic * base_color``. Before 4.0,
   ``F0 = 0.08 * specular``.

Examples (IOR 1.5, level 0.5, F0 = 0.04): roughness 1 -> alpha 1, p = 0,
k_s = 0.01 (a dim, uniform sheen); roughness 0.5 -> p = 30, k_s = 0.16;
roughness 0.1 -> p = 19998, k_s = 100 (a tiny, bright highlight). Roughness is
clamped to >= ``MIN_ROUGHNESS`` = 0.1: narrower lobes are smaller than a pixel
for a point light (Blender's lights have a radius that widens them; Tessera's
do not) and would only alias into fireflies.

Against Eevee (5.3; white plane, Specular IOR Level 0.5, a 1000 W point
light 2 m above, camera at the light so the highlight is at the centre):
roughness 1 -> Eevee 6.29, Tessera 6.39 (+1.5 %); 0.5 -> 7.05 vs 7.33
(+3.9 %); 0.3 -> 12.92 vs 13.87 (+7.4 %). Part of the excess is diffuse:
Blender's Principled darkens the diffuse layer by the specular layer's albedo
(2-4 % here), which Tessera does not (it could not for a texture).

Emission
--------
Emission Color x Emission Strength is radiance, added to the ambient term
(``Material.emission``): Blender's emission of strength 1 renders as 1.0.

Textures
--------
An Image Texture node linked into a colour input becomes the material's
texture (textures.py: reading, colour spaces, sequence and movie frames,
caching). The node's interpolation maps to ``Material.filter`` (Closest ->
NEAREST, Linear -> None = the render setting, Cubic/Smart -> None with a note)
and its extension to ``Material.wrap``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

import tessera

from ._compat import uses_nodes
from .nodes import linked_source, output_node
from .texture_cache import TEXTURES, TextureCache
from .textures import texture_for_image

MIN_ROUGHNESS = 0.1
DEFAULT_GREY = (0.8, 0.8, 0.8)

_FILTERS = {"Closest": "NEAREST", "Linear": None, "Cubic": None, "Smart": None}
_WRAPS = ("REPEAT", "EXTEND", "CLIP", "MIRROR")


@dataclass
class MaterialInfo:
    material: tessera.Material
    textured: bool = False
    uv_map: Optional[str] = None      # a UV Map node's layer name, None = active render layer
    volume_only: bool = False         # a Volume shader and no Surface: nothing Tessera can draw


def specular_from_principled(roughness: float, f0) -> tuple:
    """(k_s RGB, shininess p) for Blender roughness and normal-incidence Fresnel F0 (see module doc)."""
    r = min(max(float(roughness), MIN_ROUGHNESS), 1.0)
    alpha = r * r
    p = 2.0 / (alpha * alpha) - 2.0
    f0 = np.clip(np.asarray(f0, np.float64), 0.0, None)
    return tuple(float(x) for x in f0 * (p + 2.0) / 8.0), p


# ---------------------------------------------------------------- node graph

def _input(node, *names):
    for n in names:
        s = node.inputs.get(n)
        if s is not None:
            return s
    return None


def _value(node, names, default, material_name, log, what=None):
    """An input's own value; a link into it is reported and ignored."""
    socket = _input(node, *names)
    if socket is None:
        return default
    src, _ = linked_source(socket)
    if src is not None:
        log.warn(f"material '{material_name}': '{src.name}' linked into {what or socket.name} is not "
                 "supported; using the input's value")
    v = socket.default_value
    try:
        return tuple(v)
    except TypeError:
        return float(v)


class MaterialConverter:
    """Turns Blender materials into MaterialInfo, collecting warnings and notes in ``log``."""

    def __init__(self, log, cache: TextureCache = TEXTURES, frame: int = 1, textures: bool = True):
        self.log = log
        self.cache = cache
        self.frame = frame            # the scene frame: image sequences and movies show its image
        self.textures = textures      # False (a passes-only render): images are never read
        self.textures_read = 0
        self.textures_cached = 0
        self.textures_skipped = 0

    def default(self) -> MaterialInfo:
        """Blender's default surface for empty slots: a default Principled BSDF."""
        ks, p = specular_from_principled(0.5, (0.04,) * 3)
        return MaterialInfo(tessera.Material("default", kd=DEFAULT_GREY, ks=ks, shininess=p))

    def convert(self, mat) -> MaterialInfo:
        name = mat.name
        tree = mat.node_tree
        if tree is None or not uses_nodes(mat):
            self.log.note(f"material '{name}': no node tree, Viewport Display colour used")
            return self._viewport(mat)
        out = output_node(tree, "ShaderNodeOutputMaterial")
        if out is None:
            self.log.note(f"material '{name}': no Material Output node, Viewport Display colour used")
            return self._viewport(mat)
        shader, _ = linked_source(out.inputs["Surface"])
        if shader is None:
            volume = out.inputs.get("Volume")
            if volume is not None and linked_source(volume)[0] is not None:
                return MaterialInfo(tessera.Material(name, kd=(0, 0, 0)), volume_only=True)
            self.log.note(f"material '{name}': nothing connected to the Material Output's Surface; black")
            return MaterialInfo(tessera.Material(name, kd=(0, 0, 0)))
        kind = shader.bl_idname
        if kind == "ShaderNodeBsdfPrincipled":
            return self._principled(mat, shader)
        if kind == "ShaderNodeBsdfDiffuse":
            kd, info = self._color(mat, shader, ("Color",))
            return self._finish(info, tessera.Material(name, **kd))
        if kind == "ShaderNodeEmission":
            color = _value(shader, ("Color",), (1, 1, 1, 1), name, self.log)
            strength = _value(shader, ("Strength",), 1.0, name, self.log)
            return MaterialInfo(tessera.Material(name, kd=(0, 0, 0),
                                                 emission=np.clip(np.array(color[:3]) * strength, 0, None)))
        if kind == "ShaderNodeHoldout":
            return MaterialInfo(tessera.Material(name, kd=(0, 0, 0), holdout=True))
        label = shader.bl_label if shader.bl_label != shader.name else None
        self.log.warn(f"material '{name}': shader node '{shader.name}'" + (f" ({label})" if label else "")
                      + " is not rendered; drawn in the material's Viewport Display colour")
        return self._viewport(mat)

    def _viewport(self, mat) -> MaterialInfo:
        c = np.clip(np.array(mat.diffuse_color[:3], np.float64), 0, None)
        ks, p = specular_from_principled(mat.roughness, 0.08 * mat.specular_intensity * np.ones(3))
        return MaterialInfo(tessera.Material(mat.name, kd=c, ks=ks, shininess=p))

    def _finish(self, info: MaterialInfo, material) -> MaterialInfo:
        info.material = material
        return info

    def _color(self, mat, node, names, scale: float = 1.0):
        """kd kwargs and MaterialInfo for a colour input: a value, or an Image Texture linked into it."""
        name = mat.name
        socket = _input(node, *names)
        info = MaterialInfo(None)
        if socket is None:
            return {"kd": DEFAULT_GREY}, info
        src, src_socket = linked_source(socket)
        value = np.clip(np.array(socket.default_value[:3], np.float64), 0, None)
        if src is None:
            return {"kd": value * scale}, info
        if src.bl_idname != "ShaderNodeTexImage" or src_socket.identifier != "Color":
            self.log.warn(f"material '{name}': '{src.name}' linked into {socket.name} is not supported "
                          "(only an Image Texture's Color linked directly); using the input's value")
            return {"kd": value * scale}, info
        if not self.textures:
            self.textures_skipped += 1
            return {"kd": value * scale}, info
        tex, cached = texture_for_image(src.image, name, self.log, self.cache, src.image_user, self.frame)
        if cached:
            self.textures_cached += 1
        else:
            self.textures_read += 1
        if scale != 1.0:
            self.log.warn(f"material '{name}': metallic {1 - scale:g} with an image base colour: "
                          "the texture is not darkened")
        info.textured = True
        kw = {"kd": tex, "wrap": src.extension if src.extension in _WRAPS else "REPEAT",
              "filter": _FILTERS.get(src.interpolation)}
        if src.interpolation in ("Cubic", "Smart"):
            self.log.note(f"material '{name}': image interpolation '{src.interpolation}' rendered with "
                          "the render's texture filter")
        if src.projection != "FLAT":
            self.log.warn(f"material '{name}': image projection '{src.projection}' is not supported "
                          "(flat UV mapping used)")
        vec, vec_socket = linked_source(src.inputs["Vector"])
        if vec is not None:
            if vec.bl_idname == "ShaderNodeUVMap":
                info.uv_map = vec.uv_map or None
            elif vec.bl_idname == "ShaderNodeTexCoord" and vec_socket.identifier == "UV":
                pass
            else:
                self.log.warn(f"material '{name}': '{vec.name}' linked into the image's Vector is not "
                              "supported; the UV map is used as is")
        return kw, info

    def _principled(self, mat, node) -> MaterialInfo:
        name, log = mat.name, self.log
        metallic = float(np.clip(_value(node, ("Metallic",), 0.0, name, log), 0, 1))
        kd, info = self._color(mat, node, ("Base Color",), scale=1.0 - metallic)
        base = np.clip(np.array(_input(node, "Base Color").default_value[:3], np.float64), 0, None)
        roughness = _value(node, ("Roughness",), 0.5, name, log)
        if _input(node, "Specular IOR Level") is not None:          # Blender 4.0+
            ior = float(_value(node, ("IOR",), 1.5, name, log))
            level = float(_value(node, ("Specular IOR Level",), 0.5, name, log))
            tint = _value(node, ("Specular Tint",), (1, 1, 1, 1), name, log)
            tint = np.array(tint[:3] if isinstance(tint, tuple) else (1, 1, 1), np.float64)
            f0_d = ((ior - 1) / (ior + 1)) ** 2 * 2 * max(level, 0.0) * np.clip(tint, 0, None)
        else:                                                       # Blender 3.x
            level = float(_value(node, ("Specular",), 0.5, name, log))
            f0_d = np.full(3, 0.08 * max(level, 0.0))
        f0 = (1 - metallic) * f0_d + metallic * base
        ks, p = specular_from_principled(roughness, f0)
        emission_color = _value(node, ("Emission Color", "Emission"), (0, 0, 0, 1), name, log)
        strength = float(_value(node, ("Emission Strength",), 1.0, name, log))
        emission = np.clip(np.array(emission_color[:3], np.float64) * strength, 0, None)
        for inputs, what in ((("Transmission Weight", "Transmission"), "transmission"),
                             (("Coat Weight",), "coat"), (("Sheen Weight", "Sheen"), "sheen"),
                             (("Subsurface Weight", "Subsurface"), "subsurface")):
            s = _input(node, *inputs)
            if s is not None and (s.is_linked or float(s.default_value) > 0):
                log.warn(f"material '{name}': {what} is not rendered")
        alpha = _input(node, "Alpha")
        if alpha is not None and (alpha.is_linked or float(alpha.default_value) < 1):
            log.warn(f"material '{name}': alpha (transparency) is not rendered")
        return self._finish(info, tessera.Material(name, ks=ks, shininess=p, emission=emission, **kd))
