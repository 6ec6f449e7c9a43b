r"""Workbench and Eevee set up to render a .blend comparably with Tessera, in memory only (the
file is never saved), and one engine's render read back as a display image. Used by
``tessera compare`` and by the AA study's Workbench column; the measurements behind each
choice are in docs/compare.md.

Every render: resolution the file's or ``--width``/``--height``, 100 %, render
border off; view transform Standard, look None, exposure 0, gamma 1, no
curves, display sRGB; compositor, sequencer and motion blur off; Film >
Transparent as in the file; ``--frame N`` first. Meshes that sample an image
but have no UVs get the add-on's xatlas unwrap as a UV layer (what Tessera
does at render time), so that Workbench and Eevee draw the same texture.

Row "unlit" (the default, ``--mode unlit``): **Tessera UNLIT vs Workbench Flat**

* Tessera: ``scene.tessera`` with ``lighting = 'UNLIT'``.
* Workbench: ``shading.light = 'FLAT'``, ``color_type = 'TEXTURE'``; cavity,
  shadows, outline, specular highlight, X-ray and depth of field off; backface
  culling as Tessera's.
* Colours: Workbench's Texture colour draws the material's *active* Image
  Texture node and otherwise ``material.diffuse_color`` (measured: an unlinked
  Principled Base Color of (0.8, 0.2, 0.1) renders as the 0.8 grey viewport
  colour under both 'TEXTURE' and 'MATERIAL'). So, per Principled/Diffuse
  material: an Image Texture linked into Base Color becomes the active node;
  an unlinked Base Color x (1 - Metallic), Tessera's k_d, goes into
  ``diffuse_color``. 'TEXTURE' then shows Tessera's k_d for textured and plain
  materials alike.
* Background: Workbench draws ``world.color``, Tessera the world's Background
  colour x strength; the copy's ``world.color`` is set to the latter.
* Anti-aliasing follows Tessera's (``--aa``/``--aa-samples`` set it): NONE ->
  Workbench 'OFF'; FXAA -> 'FXAA'; n samples (MSAA, SSAA, TAA) -> the count
  nearest 2n, at most '16' (MSAA 2, 4, 8, 16 -> '5', '8', '16', '16'; SSAA 9
  -> '16'). Workbench jitters its samples over a fixed ~2-pixel filter
  (``filter_size`` has no effect) where Tessera resolves a 1-pixel box: about
  twice the samples match best; '32' darkens flat colour by 1 %.
* Textures: Workbench samples bilinearly without mipmaps. With one sample per
  pixel (AA off, FXAA), Tessera then samples BILINEAR too (a TRILINEAR or
  ANISOTROPIC setting is lowered unless ``--texture-filter`` is given); with
  AA on, Workbench's samples average the texture and Tessera's own filter
  stands in for that average (ANISOTROPIC comes closest).

Row "lit" (``--eevee``; ``--mode lit`` for this row alone):
**Tessera Blinn-Phong vs Eevee with shadows off**

* Tessera: ``scene.tessera`` with ``lighting = 'BLINN_PHONG'``.
* Eevee (``BLENDER_EEVEE``; ``BLENDER_EEVEE_NEXT`` on 4.2, looked up at run
  time): 16 samples (``--eevee-samples``); shadows off (the scene's and every
  light's ``use_shadow``); ray tracing, fast GI/AO, SSR, bloom, volumetric
  shadows off where the version has them; the camera's depth of field off;
  soft falloff off on lights (Tessera's are exact 1/r^2); light threshold
  0.001 (Tessera's lights have no cut-off); pixel filter 1.0 px with
  Tessera's AA on (the nearest to its 1-pixel box), 0 with it off.
* Meant for diffuse materials: Eevee's world light equals Tessera's ambient
  ``k_d x world`` only without occlusion, and the specular lobes differ.

Images are read back in *display* space: colour as stored (premultiplied, i.e. over black),
Standard view (sRGB curve, clamped to [0, 1]).
"""
import contextlib
import io
import os
import time

import numpy as np

import bpy
from tessera_addon.export._compat import uses_nodes
from tessera_addon.export.nodes import linked_source, output_node
from tessera_addon.session import InputError

from .common import RenderFailed, set_image_output

# render_aa sample counts used; '32' is left out: it darkens flat colour by 1 % (see docs/compare.md)
WORKBENCH_COUNTS = (5, 8, 11, 16)
SAMPLED_AA = ("MSAA", "SSAA", "TAA")    # Tessera modes with aa_samples samples per pixel


def common_settings(scene):
    """Settings shared by every renderer in the comparison (see the module doc)."""
    r = scene.render
    r.use_border = False
    r.use_compositing = False
    r.use_sequencer = False
    r.use_motion_blur = False
    vs = scene.view_settings
    scene.display_settings.display_device = "sRGB"
    vs.view_transform = "Standard"
    vs.look = "None"
    vs.exposure = 0.0
    vs.gamma = 1.0
    vs.use_curve_mapping = False
    set_image_output(r, "OPEN_EXR", "RGBA", "32")
    if hasattr(r.image_settings, "exr_codec"):
        r.image_settings.exr_codec = "ZIP"
    r.use_file_extension = False


class AA:
    """Tessera's anti-aliasing as set in scene.tessera: mode and samples per pixel (1 = none)."""

    def __init__(self, props):
        self.mode = props.aa
        self.samples = max(1, int(props.aa_samples)) if self.mode in SAMPLED_AA else 1
        if self.samples == 1 and self.mode in SAMPLED_AA:
            self.mode = "NONE"

    @property
    def on(self):
        return self.mode != "NONE"

    @property
    def averages(self):
        """Whether several samples are averaged per pixel (not NONE or FXAA)."""
        return self.samples > 1

    def __str__(self):
        return "AA off" if self.mode == "NONE" else self.mode if self.mode == "FXAA" else f"{self.mode} {self.samples}"


def workbench_aa_for(aa):
    """Workbench's render_aa for Tessera's AA: OFF, FXAA, or the count nearest twice Tessera's samples
    (at most 16)."""
    if not aa.on:
        return "OFF"
    if not aa.averages:
        return "FXAA"
    target = 2 * aa.samples
    return str(min(WORKBENCH_COUNTS, key=lambda n: (abs(n - target), n)))


def sync_workbench_colors(scene):
    """Make Workbench's Texture colour show what Tessera shades (in memory only)."""
    notes = []
    for mat in bpy.data.materials:
        tree = mat.node_tree
        if not uses_nodes(mat):
            continue
        out = output_node(tree, "ShaderNodeOutputMaterial")
        shader = linked_source(out.inputs["Surface"])[0] if out is not None else None
        if shader is None or shader.bl_idname not in ("ShaderNodeBsdfPrincipled", "ShaderNodeBsdfDiffuse"):
            continue
        principled = shader.bl_idname == "ShaderNodeBsdfPrincipled"
        socket = shader.inputs["Base Color" if principled else "Color"]
        metal = shader.inputs["Metallic"] if principled else None
        # Tessera's k_d is base colour x (1 - metallic)
        metallic = min(max(float(metal.default_value), 0.0), 1.0) if metal is not None and not metal.is_linked else 0.0
        src = linked_source(socket)[0]
        if src is None:
            mat.diffuse_color = (*(c * (1.0 - metallic) for c in socket.default_value[:3]), mat.diffuse_color[3])
        elif src.bl_idname == "ShaderNodeTexImage":
            tree.nodes.active = src
            if metallic > 0:
                notes.append(f"material '{mat.name}': metallic {metallic:g} darkens Tessera's texture, "
                             "not Workbench's")
        else:
            notes.append(f"material '{mat.name}': base colour comes from a '{src.bl_idname}' node; "
                         "Workbench shows its viewport colour")
    world = scene.world
    if world is not None and uses_nodes(world):
        out = output_node(world.node_tree, "ShaderNodeOutputWorld")
        bg = linked_source(out.inputs["Surface"])[0] if out is not None else None
        if bg is not None and bg.bl_idname == "ShaderNodeBackground":
            color, strength = bg.inputs["Color"], bg.inputs["Strength"]
            if not color.is_linked and not strength.is_linked:
                world.color = tuple(c * strength.default_value for c in color.default_value[:3])
    return notes


def _samples_image(mat):
    tree = mat.node_tree if mat is not None else None
    return tree is not None and any(n.bl_idname == "ShaderNodeTexImage" and n.image is not None and not n.mute
                                    for n in tree.nodes)


def unwrap_missing_uvs(scene):
    """Meshes without UVs whose material samples an image: the add-on's xatlas unwrap as a UV layer
    (in memory), so that Workbench draws the texture with the UVs Tessera would make."""
    meshes = {}
    for obj in scene.objects:
        if obj.type == "MESH" and not obj.data.uv_layers and any(
                _samples_image(slot.material) for slot in obj.material_slots):
            meshes[obj.data.name] = obj.data
    if not meshes:
        return []
    try:
        from tessera_addon.export import unwrap_mesh_with_xatlas  # noqa: PLC0415
        for mesh in meshes.values():
            unwrap_mesh_with_xatlas(mesh)
    except (ImportError, ValueError, RuntimeError) as e:
        return [f"meshes without UVs ({', '.join(meshes)}) not unwrapped for Workbench: {e}"]
    return [f"mesh '{name}' has no UVs: unwrapped with xatlas (in memory) for both renderers" for name in meshes]


def workbench_settings(scene, aa):
    scene.render.engine = "BLENDER_WORKBENCH"
    d = scene.display
    sh = d.shading
    sh.light = "FLAT"
    sh.color_type = "TEXTURE"
    for name in ("show_cavity", "show_shadows", "show_object_outline", "show_specular_highlight",
                 "show_xray", "use_dof"):
        if hasattr(sh, name):
            setattr(sh, name, False)
    sh.show_backface_culling = bool(scene.tessera.backface_culling)
    if hasattr(sh, "render_pass"):
        sh.render_pass = "COMBINED"
    d.render_aa = workbench_aa_for(aa)


def eevee_engine_id(scene):
    items = {i.identifier for i in scene.render.bl_rna.properties["engine"].enum_items}
    for name in ("BLENDER_EEVEE_NEXT", "BLENDER_EEVEE"):
        if name in items:
            return name
    for name in ("BLENDER_EEVEE_NEXT", "BLENDER_EEVEE"):   # the enum may list only some engines
        try:
            scene.render.engine = name
            return name
        except TypeError:
            continue
    raise InputError("this Blender has no Eevee render engine")


def eevee_settings(scene, samples, aa):
    scene.render.engine = eevee_engine_id(scene)
    # Tessera's MSAA resolve is a 1-pixel box; Eevee's 1-pixel Blackman-Harris is the closest filter
    # (the default 1.5 blurs). With Tessera's AA off, a zero-width filter samples the pixel centre.
    scene.render.filter_size = 1.0 if aa.averages else 0.0
    ee = scene.eevee
    ee.taa_render_samples = samples
    if hasattr(ee, "light_threshold"):
        ee.light_threshold = 0.001   # Tessera's lights reach everything; Eevee's default cut-off is 0.01
    for name in ("use_shadows", "use_raytracing", "use_fast_gi", "use_gtao", "use_bloom", "use_ssr",
                 "use_volumetric_shadows", "use_soft_shadows", "use_motion_blur"):
        if hasattr(ee, name):
            setattr(ee, name, False)
    for light in bpy.data.lights:
        if hasattr(light, "use_shadow"):
            light.use_shadow = False
        if hasattr(light, "use_soft_falloff"):
            light.use_soft_falloff = False
    cam = scene.camera.data
    if hasattr(cam, "dof"):
        cam.dof.use_dof = False


# ---------------------------------------------------------------- rendering

def render_to_exr(scene, path, quiet=True):
    """Render the scene with its current engine into ``path``; seconds taken."""
    scene.render.filepath = path
    log = io.StringIO()
    start = time.perf_counter()
    try:
        with contextlib.redirect_stdout(log) if quiet else contextlib.nullcontext():
            bpy.ops.render.render(write_still=True)
    except RuntimeError as e:
        raise RenderFailed(f"{scene.render.engine}: {str(e).strip()}") from None
    seconds = time.perf_counter() - start
    if not os.path.isfile(path):
        raise RenderFailed(f"{scene.render.engine} wrote no image{': ' + log.getvalue().strip() if log.getvalue() else ''}")
    return seconds, log.getvalue()


def read_display(path):
    """Linear premultiplied EXR -> sRGB display RGB (over black), float32 in [0, 1]."""
    import OpenImageIO as oiio  # noqa: PLC0415
    from tessera import post  # noqa: PLC0415

    buf = oiio.ImageBuf(path)
    if buf.has_error:
        raise RenderFailed(f"cannot read {path!r}: {buf.geterror()}")
    spec = buf.spec()
    px = np.asarray(buf.get_pixels(oiio.FLOAT), np.float32).reshape(spec.height, spec.width, spec.nchannels)
    names = list(spec.channelnames)
    rgb = np.stack([px[..., names.index(c)] for c in "RGB"], axis=-1)
    return post.to_display(np.nan_to_num(rgb, nan=0.0, posinf=0.0, neginf=0.0))


