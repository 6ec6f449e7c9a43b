r"""Tessera side by side with Workbench (and Eevee) on one .blend file.

    python -m tessera_tools.compare FILE.blend [-o compare.png] [--eevee] [--mode unlit|lit]
        [--width W --height H] [--frame N] [--aa MODE] [--aa-samples N] [--texture-filter F]
        [--eevee-samples N] [-v]

(``tessera compare FILE.blend`` runs this in a child process of a Python that
has ``bpy``.) The measurements behind each choice are in docs/compare.md.

The file is opened and changed in memory only (never saved), and each
renderer renders it at one size through Blender's own pipeline and writer into
a temporary linear EXR. The images are compared in *display* space: colour as
stored (premultiplied, i.e. over black), Standard view (sRGB curve, clamped to
[0, 1]); PSNR and SSIM (scikit-image, data range 1) and LDR FLIP on the sRGB
images (``flip-evaluator``, 67 pixels per degree), with the Blender renderer
as the reference and Tessera as the test image.

The matching settings of each row are ``matching``'s (Workbench Flat lighting with Texture
colour against Tessera UNLIT; Eevee with shadows off against Tessera Blinn-Phong), the
measures ``metrics``'.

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
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from tessera_addon.session import InputError, ensure_registered, open_blend

from . import metrics
from .common import AA_MODES, RenderFailed, apply_size_and_frame, run_command, set_tessera_aa
from .matching import (AA, common_settings, eevee_settings, read_display, render_to_exr, sync_workbench_colors,
                       unwrap_missing_uvs, workbench_aa_for, workbench_settings)

GAP = 2            # pixels between panels and rows
LABEL = 16         # height of the label strip above each row
EEVEE_SAMPLES = 16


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


def measure(row):
    e = metrics.errors(row.reference.display, row.test.display, magma=True)
    row.psnr, row.flip_mean, row.ssim, row.flip_map = e.psnr, e.flip, e.ssim, e.flip_map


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
                    "Tessera Blinn-Phong vs Eevee with shadows off (see docs/compare.md).")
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
    missing = metrics.missing()
    if missing:
        raise InputError("comparing needs flip-evaluator and scikit-image beside bpy "
                         f"(pip install -r requirements/blender.txt); missing: {', '.join(missing)}")


def run(args):
    for name in ("width", "height"):
        v = getattr(args, name)
        if v is not None and not 1 <= v <= 65536:
            raise InputError(f"--{name} {v} must be between 1 and 65536")
    if args.eevee_samples < 1:
        raise InputError(f"--eevee-samples {args.eevee_samples} must be at least 1")
    if not os.path.isfile(args.file):
        raise InputError(f"{args.file!r}: no such file")
    out_dir = os.path.dirname(os.path.abspath(args.output))
    if not os.path.isdir(out_dir):
        raise InputError(f"cannot write {args.output!r}: directory {out_dir!r} does not exist")
    if not args.output.lower().endswith(".png"):
        raise InputError(f"cannot write {args.output!r}: the comparison is a .png")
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
