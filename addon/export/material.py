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
* anything else, or a material without nodes - the Viewport Display colour
  (``material.diffuse_color``), with a note.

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
File images are read with OpenImageIO from ``bpy.path.abspath(filepath,
library=...)``; packed, generated and edited (dirty) images from
``image.pixels``. ``image.pixels`` holds byte images as stored (sRGB-encoded
for sRGB images) and float images already converted to scene linear, so byte
images are decoded according to ``image.colorspace_settings.name`` and float
buffers are taken as linear; files read directly are decoded according to the
same setting ('sRGB' -> sRGB curve, 'Non-Color' / 'Linear ...' / 'Raw' ->
linear; other colour spaces are taken as linear Rec.709 with a warning).
The node's interpolation maps to ``Material.filter`` (Closest -> NEAREST,
Linear -> None = the render setting, Cubic/Smart -> None with a note) and its
extension to ``Material.wrap``. Textures are cached per image across exports
(key: image, colour space, file path + mtime + size, or packed size); edited
images are re-read every time. A missing or unreadable image becomes a 1x1
magenta texture, with a warning naming the material and the path.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Optional

import numpy as np

import tessera

from ._compat import uses_nodes
from .cache import LruCache
from .nodes import linked_source, output_node

MIN_ROUGHNESS = 0.1
DEFAULT_GREY = (0.8, 0.8, 0.8)
MAGENTA = (1.0, 0.0, 1.0)

_FILTERS = {"Closest": "NEAREST", "Linear": None, "Cubic": None, "Smart": None}
_WRAPS = ("REPEAT", "EXTEND", "CLIP", "MIRROR")
_LINEAR_SPACES = ("Non-Color", "Linear Rec.709", "Linear", "Raw", "Linear sRGB", "Working Space",
                  "Scene Linear", "scene_linear")


@dataclass
class MaterialInfo:
    material: tessera.Material
    textured: bool = False
    uv_map: Optional[str] = None      # a UV Map node's layer name, None = active render layer


def specular_from_principled(roughness: float, f0) -> tuple:
    """(k_s RGB, shininess p) for Blender roughness and normal-incidence Fresnel F0 (see module doc)."""
    r = min(max(float(roughness), MIN_ROUGHNESS), 1.0)
    alpha = r * r
    p = 2.0 / (alpha * alpha) - 2.0
    f0 = np.clip(np.asarray(f0, np.float64), 0.0, None)
    return tuple(float(x) for x in f0 * (p + 2.0) / 8.0), p


# ---------------------------------------------------------------- textures

# Textures per image, kept across exports.
TEXTURES = LruCache(capacity=64)
_MAGENTA_TEXTURE = None


def magenta_texture():
    global _MAGENTA_TEXTURE
    if _MAGENTA_TEXTURE is None:
        _MAGENTA_TEXTURE = tessera.Texture(np.array([[[1.0, 0.0, 1.0, 1.0]]], np.float32), name="missing image")
    return _MAGENTA_TEXTURE


def colorspace_mode(image, log) -> str:
    name = image.colorspace_settings.name
    if name == "sRGB" or name.lower() == "srgb":
        return "sRGB"
    if name in _LINEAR_SPACES or name.startswith("Linear"):
        if name.startswith("Linear") and name not in ("Linear Rec.709", "Linear"):
            log.warn(f"image '{image.name}': colour space '{name}' taken as linear Rec.709 "
                     "(no gamut conversion)")
        return "linear"
    if name.startswith("sRGB"):
        log.warn(f"image '{image.name}': colour space '{name}' decoded with the sRGB curve, "
                 "its primaries are not converted")
        return "sRGB"
    log.warn(f"image '{image.name}': colour space '{name}' is not supported; taken as linear")
    return "linear"


def _sanitize(pixels: np.ndarray) -> np.ndarray:
    """Float images may hold negatives or NaN (HDR files); core accepts neither."""
    if pixels.dtype.kind == "f":
        bad = ~np.isfinite(pixels) | (pixels < 0)
        if bad.any():
            pixels = np.where(bad, 0, pixels).astype(pixels.dtype)
    return pixels


def _read_file(path: str, colorspace: str, name: str) -> tessera.Texture:
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise OSError(oiio.geterror() or "cannot open")
    try:
        fmt = str(inp.spec().format)
        pixels = inp.read_image(format=fmt if fmt in ("uint8", "uint16") else "float")
        if pixels is None:
            raise OSError(inp.geterror() or "cannot read")
    finally:
        inp.close()
    return tessera.Texture.from_array(_sanitize(np.asarray(pixels)), colorspace=colorspace,
                                      origin="top", name=name)


def _read_pixels(image, colorspace: str) -> Optional[tessera.Texture]:
    w, h = image.size[:]
    if w * h == 0:
        return None
    buf = np.empty(w * h * 4, np.float32)
    image.pixels.foreach_get(buf)
    # Float buffers are already scene linear; byte buffers are as stored.
    cs = "linear" if image.is_float else colorspace
    return tessera.Texture.from_array(_sanitize(buf.reshape(h, w, 4)), colorspace=cs, origin="bottom",
                                      name=image.name)


def image_path(image) -> str:
    import bpy

    path = bpy.path.abspath(image.filepath, library=image.library)
    if image.source == "TILED" and "<UDIM>" in path:
        tile = image.tiles[0].number if len(image.tiles) else 1001
        path = path.replace("<UDIM>", str(tile))
    return os.path.normpath(path) if path else path


def texture_for_image(image, material_name: str, log, cache: LruCache = TEXTURES):
    """(Texture, cached?) for a Blender image; magenta with a warning when it cannot be read."""
    if image is None:
        log.warn(f"material '{material_name}': Image Texture node has no image (rendered magenta)")
        return magenta_texture(), False
    cs = colorspace_mode(image, log)
    if image.source == "TILED":
        log.warn(f"image '{image.name}': UDIM tiles are not supported, only the first tile is used")
    from_file = image.source in ("FILE", "TILED") and image.packed_file is None and not image.is_dirty
    if from_file:
        path = image_path(image)
        try:
            st = os.stat(path)
        except (OSError, ValueError):
            if image.has_data:  # loaded earlier, file gone since: Blender renders the buffer
                log.note(f"image '{image.name}': file '{path}' is missing, using the loaded pixels")
                from_file = False
            else:
                log.warn(f"material '{material_name}': image '{image.name}' not found at '{path}' "
                         "(rendered magenta)")
                return magenta_texture(), False
        if from_file:
            key = ("file", image.name_full, path, st.st_mtime_ns, st.st_size, cs)
            tex = cache.get(key)
            if tex is not None:
                return tex, True
            try:
                tex = _read_file(path, cs, image.name)
            except (OSError, ValueError, RuntimeError) as e:
                tex = None
                reason = str(e)
            if tex is not None:
                cache.put(key, tex)
                return tex, False
            # OpenImageIO cannot read it (a format only Blender reads?): try Blender's buffer.
            return _pixels_or_magenta(image, cs, key, cache, log, material_name,
                                      f"at '{path}' cannot be read ({reason})")
    # Packed, generated, edited or movie images: Blender's own buffer.
    if image.is_dirty:
        key = None  # edited in Blender: the buffer changes without anything we can key on
    else:
        packed = image.packed_file.size if image.packed_file is not None else 0
        gen = (image.generated_type, tuple(image.generated_color), image.generated_width,
               image.generated_height, image.use_generated_float) if image.source == "GENERATED" else ()
        key = ("pixels", image.name_full, image.source, packed, gen, cs)
    tex = cache.get(key)
    if tex is not None:
        return tex, True
    return _pixels_or_magenta(image, cs, key, cache, log, material_name,
                              f"has no pixels ({image.source.lower()})")


def _pixels_or_magenta(image, cs, key, cache, log, material_name, problem):
    """The texture from Blender's own pixel buffer, cached under ``key``; magenta
    and a warning ("image ... <problem>") if there is none. (texture, from cache?)"""
    try:
        tex = _read_pixels(image, cs)
    except (ValueError, RuntimeError):
        tex = None
    if tex is None:
        log.warn(f"material '{material_name}': image '{image.name}' {problem} (rendered magenta)")
        return magenta_texture(), False
    cache.put(key, tex)
    return tex, False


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

    def __init__(self, log, cache: LruCache = TEXTURES):
        self.log = log
        self.cache = cache
        self.textures_read = 0
        self.textures_cached = 0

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
        self.log.note(f"material '{name}': shader '{shader.name}' ({kind}) is not supported, "
                      "Viewport Display colour used")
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
        tex, cached = texture_for_image(src.image, name, self.log, self.cache)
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
