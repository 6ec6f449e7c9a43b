r"""Tessera side by side with Workbench (and Eevee) on one .blend file.

    python -m tessera_blender.compare FILE.blend [-o compare.png] [--eevee] [--mode unlit|lit]
        [--width W --height H] [--frame N] [--aa MODE] [--aa-samples N] [--texture-filter F]
        [--eevee-samples N] [-v]

(``tessera compare FILE.blend`` runs this in a child process of a Python that
has ``bpy``.) The measurements behind each choice below are in docs/compare.md.

The file is opened and changed in memory only (never saved), and each
renderer renders it at one size through Blender's own pipeline and writer into
a temporary linear EXR. The images are compared in *display* space: colour as
stored (premultiplied, i.e. over black), Standard view (sRGB curve, clamped to
[0, 1]); PSNR and SSIM (scikit-image, data range 1) and LDR FLIP on the sRGB
images (``flip-evaluator``, 67 pixels per degree), with the Blender renderer
as the reference and Tessera as the test image.

Matching settings
-----------------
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

Output: ONE PNG, a row per comparison, ``Tessera | reference | FLIP error``
(FLIP's magma map: black = no visible difference, yellow = large), panels of
W x H separated by GAP pixels, a LABEL-pixel strip of names above each row
(drawn with OpenImageIO's font when it has one; the legend is printed too).
Printed: the table of renderer, time (the ``bpy.ops.render.render`` call:
export, render and EXR writing; the first render of an engine in a process
includes its start-up), PSNR (dB), mean FLIP and SSIM against Tessera.

Exit codes: 0 success, 1 a render failed, 2 bad input (missing file, not a
.blend, no camera, missing packages).
"""
from __future__ import annotations

import argparse
import contextlib
import io
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

import bpy

from .export._compat import uses_nodes
from .export.nodes import linked_source, output_node
from .properties import AA_COUNTS

GAP = 2            # pixels between panels and rows
LABEL = 16         # height of the label strip above each row
# render_aa sample counts used; '32' is left out: it darkens flat colour by 1 % (see docs/compare.md)
WORKBENCH_COUNTS = (5, 8, 11, 16)
AA_MODES = ("NONE", "SSAA", "MSAA", "FXAA", "TAA")
SAMPLED_AA = ("MSAA", "SSAA", "TAA")    # Tessera modes with aa_samples samples per pixel
EEVEE_SAMPLES = 16
USAGE_PACKAGES = ("comparing needs flip-evaluator and scikit-image beside bpy "
                  "(pip install -r requirements/blender.txt)")


class CompareError(Exception):
    """A problem with the input (exit 2)."""


class RenderFailed(Exception):
    """A renderer produced no image (exit 1)."""


def run_command(prog: str, run, args, input_errors=()) -> int:
    """``run(args)`` for the command ``tessera <prog>``, its errors as one line
    on stderr and an exit code: 2 bad input, 1 a render failed, 130 interrupted."""
    try:
        return run(args)
    except (CompareError, *input_errors) as e:
        print(f"tessera {prog}: error: {e}", file=sys.stderr)
        return 2
    except RenderFailed as e:
        print(f"tessera {prog}: render failed: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"tessera {prog}: interrupted", file=sys.stderr)
        return 130


@dataclass
class Render:
    name: str
    seconds: float
    display: np.ndarray           # (H, W, 3) sRGB-encoded float32 in [0, 1]


@dataclass
class Row:
    test: Render
    reference: Render
    psnr: float = 0.0
    flip_mean: float = 0.0
    ssim: float = 0.0
    flip_map: Optional[np.ndarray] = None   # (H, W, 3) magma, sRGB
    notes: list = field(default_factory=list)


# ---------------------------------------------------------------- setup

def ensure_registered():
    """The TESSERA engine and scene.tessera, registered once.

    Inside Blender, as an installed extension, they already are; run as a plain
    module (python -m tessera_blender.compare) this package registers itself.
    """
    if hasattr(bpy.types.Scene, "tessera") and _engine_registered("TESSERA"):
        return
    from . import register  # noqa: PLC0415
    register()


def _engine_registered(idname):
    def walk(cls):
        for sub in cls.__subclasses__():
            yield sub
            yield from walk(sub)
    return any(getattr(c, "bl_idname", None) == idname for c in walk(bpy.types.RenderEngine))


def open_blend(path):
    if not os.path.isfile(path):
        raise CompareError(f"{path!r}: no such file")
    if not path.lower().endswith(".blend"):
        raise CompareError(f"{path!r} is not a .blend file")
    try:
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path), load_ui=False)
    except RuntimeError as e:
        raise CompareError(f"cannot open {path!r}: {str(e).strip()}") from None
    scene = bpy.context.scene
    if scene.camera is None:
        raise CompareError(f"{path!r}: scene '{scene.name}' has no camera to render from")
    return scene


def apply_size_and_frame(scene, width=None, height=None, frame=None):
    r = scene.render
    if width is not None:
        r.resolution_x = width
    if height is not None:
        r.resolution_y = height
    r.resolution_percentage = 100
    if frame is not None:
        scene.frame_set(frame)
    return r.resolution_x, r.resolution_y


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
    fmt = r.image_settings
    fmt.file_format = "OPEN_EXR"
    fmt.color_depth = "32"
    fmt.color_mode = "RGBA"
    if hasattr(fmt, "exr_codec"):
        fmt.exr_codec = "ZIP"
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


def set_tessera_aa(props, mode=None, samples=None):
    """--aa / --aa-samples: a mode with its samples; samples alone mean MSAA (0 = off)."""
    if mode is None:
        if samples is None:
            return
        mode = "MSAA" if samples > 1 else "NONE"
    if samples is None:
        samples = props.aa_samples
    allowed = AA_COUNTS.get(mode)
    if allowed is not None and samples not in allowed:
        shown = "1 ... 256" if mode == "TAA" else ", ".join(map(str, allowed))
        raise CompareError(f"{mode} takes {shown} samples, not {samples}")
    props.aa = mode
    if allowed is not None:
        props.aa_samples = samples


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
        from .export import unwrap_mesh_with_xatlas  # noqa: PLC0415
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
    raise CompareError("this Blender has no Eevee render engine")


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


def measure(row):
    import flip_evaluator as flip  # noqa: PLC0415
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity  # noqa: PLC0415

    ref = np.ascontiguousarray(row.reference.display, np.float32)
    test = np.ascontiguousarray(row.test.display, np.float32)
    mse = float(np.mean((ref.astype(np.float64) - test) ** 2))
    row.psnr = float("inf") if mse == 0 else float(peak_signal_noise_ratio(ref, test, data_range=1.0))
    win = min(7, min(ref.shape[:2]) // 2 * 2 - 1)
    row.ssim = float(structural_similarity(ref, test, channel_axis=2, data_range=1.0, win_size=max(win, 3)))
    fmap, mean, _ = flip.evaluate(ref, test, "LDR", inputsRGB=True, applyMagma=True)
    row.flip_map = np.clip(np.asarray(fmap, np.float32), 0, 1)
    row.flip_mean = float(mean)


# ---------------------------------------------------------------- output

def _label(buf, x, y, text, size):
    import OpenImageIO as oiio  # noqa: PLC0415
    try:
        return bool(oiio.ImageBufAlgo.render_text(buf, x, y, text, size, "", (1.0, 1.0, 1.0)))
    except Exception:  # noqa: BLE001 - labels are a nicety; no font means no text
        return False


def compose(rows, width, height):
    """One image: per row Tessera | reference | FLIP map, labels above. Returns (pixels, labels drawn)."""
    import OpenImageIO as oiio  # noqa: PLC0415

    W = 3 * width + 2 * GAP
    H = len(rows) * (LABEL + height) + (len(rows) - 1) * GAP
    canvas = np.full((H, W, 3), 0.18, np.float32)   # mid grey gaps
    for i, row in enumerate(rows):
        y = i * (LABEL + height + GAP) + LABEL
        canvas[y - LABEL:y] = 0.0
        for j, panel in enumerate((row.test.display, row.reference.display, row.flip_map)):
            x = j * (width + GAP)
            canvas[y:y + height, x:x + width] = panel
    buf = oiio.ImageBuf(oiio.ImageSpec(W, H, 3, oiio.FLOAT))
    buf.set_pixels(oiio.ROI(0, W, 0, H, 0, 1, 0, 3), canvas)
    size = max(8, min(13, LABEL - 3))
    drawn = True
    for i, row in enumerate(rows):
        base = i * (LABEL + height + GAP) + LABEL - 4
        texts = (row.test.name, row.reference.name, f"FLIP {row.flip_mean:.3f}, {_db(row.psnr)} dB")
        for j, text in enumerate(texts):
            drawn &= _label(buf, j * (width + GAP) + 2, base, _fit(text, width, size), size)
    return buf, drawn


def _fit(text, width, size):
    chars = max(1, int(width / (0.55 * size)))
    return text if len(text) <= chars else text[:max(1, chars - 1)] + "…"


def _db(v):
    return "inf" if v == float("inf") else f"{v:.1f}"


def write_png(buf, path):
    import OpenImageIO as oiio  # noqa: PLC0415

    directory, name = os.path.split(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".png", dir=directory)
    os.close(fd)
    try:
        out = buf.copy(oiio.UINT8) if hasattr(buf, "copy") else buf
        out.specmod().attribute("oiio:ColorSpace", "srgb_rec709_scene")
        if not out.write(tmp, "uint8"):
            raise OSError(f"cannot write {path!r}: {out.geterror()}")
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)
        raise


def table(renders, rows):
    by_ref = {id(r.reference): r for r in rows}
    lines = [f"{'renderer':<34} {'time (s)':>8} {'PSNR (dB)':>10} {'mean FLIP':>10} {'SSIM':>7}"]
    for r in renders:
        row = by_ref.get(id(r))
        if row is None:
            lines.append(f"{r.name:<34} {r.seconds:8.2f} {'-':>10} {'-':>10} {'-':>7}")
        else:
            lines.append(f"{r.name:<34} {r.seconds:8.2f} {_db(row.psnr):>10} {row.flip_mean:10.4f} "
                         f"{row.ssim:7.4f}")
    return "\n".join(lines)


# ---------------------------------------------------------------- main

def build_parser():
    p = argparse.ArgumentParser(
        prog="tessera compare",
        description="Render a .blend with Tessera and with Workbench (and Eevee on request) at one size "
                    "with the Standard view transform; write one PNG with the images side by side and "
                    "FLIP error maps; print time, PSNR, FLIP and SSIM of each. The file is never saved. "
                    "Matching settings: Tessera UNLIT vs Workbench Flat lighting / Texture colour; "
                    "Tessera Blinn-Phong vs Eevee with shadows off (see tessera_blender/compare.py).")
    p.add_argument("file", metavar="FILE.blend")
    p.add_argument("-o", "--output", default="compare.png", help="PNG to write (default: %(default)s)")
    p.add_argument("--eevee", action="store_true",
                   help="also compare Tessera Blinn-Phong with Eevee, shadows off (5-20 s)")
    p.add_argument("--mode", choices=("unlit", "lit"), default="unlit",
                   help="unlit: Tessera UNLIT vs Workbench Flat (default); lit: only Tessera Blinn-Phong "
                        "vs Eevee")
    p.add_argument("--width", type=int, help="pixels (default: the file's resolution)")
    p.add_argument("--height", type=int, help="pixels (default: the file's resolution)")
    p.add_argument("--frame", type=int, help="frame to render (default: the file's current frame)")
    p.add_argument("--aa", choices=AA_MODES, help="Tessera's anti-aliasing (default: the file's)")
    p.add_argument("--texture-filter", choices=("NEAREST", "BILINEAR", "TRILINEAR", "ANISOTROPIC"),
                   help="Tessera's texture filter (default: the file's; lowered to BILINEAR with AA off)")
    p.add_argument("--aa-samples", type=int,
                   help="Tessera's samples (MSAA 1, 2, 4, 8, 16; SSAA 4, 9, 16; TAA 1-256); without --aa: "
                        "MSAA N, 0 = off; Workbench and Eevee follow (default: the file's)")
    p.add_argument("--eevee-samples", type=int, default=EEVEE_SAMPLES, help="Eevee samples (default: %(default)s)")
    p.add_argument("-v", "--verbose", action="store_true", help="print the Tessera render reports")
    return p


def _check_packages():
    missing = []
    for mod in ("flip_evaluator", "skimage"):
        try:
            __import__(mod)
        except ImportError:
            missing.append(mod)
    if missing:
        raise CompareError(f"{USAGE_PACKAGES}; missing: {', '.join(missing)}")


def run(args):
    for name in ("width", "height"):
        v = getattr(args, name)
        if v is not None and not 1 <= v <= 65536:
            raise CompareError(f"--{name} {v} must be between 1 and 65536")
    if args.eevee_samples < 1:
        raise CompareError(f"--eevee-samples {args.eevee_samples} must be at least 1")
    if not os.path.isfile(args.file):
        raise CompareError(f"{args.file!r}: no such file")
    out_dir = os.path.dirname(os.path.abspath(args.output))
    if not os.path.isdir(out_dir):
        raise CompareError(f"cannot write {args.output!r}: directory {out_dir!r} does not exist")
    if not args.output.lower().endswith(".png"):
        raise CompareError(f"cannot write {args.output!r}: the comparison is a .png")
    _check_packages()
    ensure_registered()
    scene = open_blend(args.file)
    width, height = apply_size_and_frame(scene, args.width, args.height, args.frame)
    common_settings(scene)
    props = scene.tessera
    set_tessera_aa(props, args.aa, args.aa_samples)
    if args.texture_filter is not None:
        props.texture_filter = args.texture_filter
    aa = AA(props)
    notes = sync_workbench_colors(scene) + unwrap_missing_uvs(scene)
    want_unlit = args.mode == "unlit"
    want_lit = args.eevee or args.mode == "lit"

    renders, rows = [], []
    tmp = tempfile.mkdtemp(prefix="tessera-compare-")
    try:
        def do(name, path_name, setup):
            setup()
            seconds, log = render_to_exr(scene, os.path.join(tmp, path_name), quiet=not args.verbose)
            r = Render(name, seconds, read_display(os.path.join(tmp, path_name)))
            if r.display.shape[:2] != (height, width):
                raise RenderFailed(f"{name} rendered {r.display.shape[1]}x{r.display.shape[0]}, "
                                   f"not {width}x{height}")
            renders.append(r)
            return r

        file_filter = props.texture_filter

        def tessera_as(lighting, texture_filter=file_filter):
            def setup():
                scene.render.engine = "TESSERA"
                props.lighting = lighting
                props.texture_filter = texture_filter
            return setup

        if want_unlit:
            # Workbench samples textures bilinearly, without mipmaps; with its AA off, so does Tessera.
            # With AA on, Workbench's samples average the texture and Tessera's own filter stands in.
            lowered = not aa.averages and args.texture_filter is None and file_filter in ("TRILINEAR", "ANISOTROPIC")
            unlit_filter = "BILINEAR" if lowered else file_filter
            if unlit_filter != file_filter:
                notes.append(f"{aa}: Tessera samples textures BILINEAR (as Workbench does) for the Workbench row")
            t = do(f"Tessera UNLIT, {aa}", "tessera_unlit.exr", tessera_as("UNLIT", unlit_filter))
            wb_aa = workbench_aa_for(aa)
            w = do(f"Workbench Flat/Texture, AA {wb_aa}", "workbench.exr",
                   lambda: workbench_settings(scene, aa))
            rows.append(Row(t, w))
        if want_lit:
            t = do(f"Tessera Blinn-Phong, {aa}", "tessera_lit.exr", tessera_as("BLINN_PHONG"))
            e = do(f"Eevee, {args.eevee_samples} samples, no shadows", "eevee.exr",
                   lambda: eevee_settings(scene, args.eevee_samples, aa))
            rows.append(Row(t, e))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    for row in rows:
        measure(row)
    buf, drawn = compose(rows, width, height)
    write_png(buf, args.output)

    print(f"compare {os.path.basename(args.file)}: {width}x{height}, frame {scene.frame_current}, "
          f"Standard view, metrics in display sRGB (over black), FLIP LDR")
    for note in notes:
        print(f"note: {note}")
    print(table(renders, rows))
    legend = "; ".join(f"row {i + 1}: {row.test.name} | {row.reference.name} | FLIP error"
                       for i, row in enumerate(rows))
    print(f"wrote {args.output}: {buf.spec().width}x{buf.spec().height}, {legend} "
          f"(magma: black = no difference, yellow = large){'' if drawn else ' [labels not drawn: no font]'}")
    return 0


def main(argv=None):
    return run_command("compare", run, build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
