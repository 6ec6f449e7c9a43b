"""Render a .blend file with Tessera and write the image with Blender's own writer.

    python -m tessera_tools.render_blend FILE.blend -o out.png [--frame N] [--width W --height H]
        [--lighting ...] [--shading ...] [--aa ...] [--aa-samples N] [--texture-filter ...] [--threads N]

(``tessera render FILE.blend -o out.png`` runs this in a Python that has ``bpy``.)

The file is opened, the render engine set to TESSERA (the add-on is registered
first when it is not, as when this runs as a plain module), and rendered with
``bpy.ops.render.render(write_still=True)``: the scene's own settings
(``scene.tessera``, colour management, compositor) apply, with the options
given here on top. The file format comes from the output's extension (.png,
.exr, .tif/.tiff, .jpg/.jpeg); it is written to a temporary name, decoded in
full and renamed into place, so a failed or short write (a full disk) leaves
no file and exits 1. The .blend is never saved. The Tessera render report is
printed. Exit codes: 0 written, 1 the render failed, 2 bad input.
"""
from __future__ import annotations

import argparse
import os
import sys

import bpy

from tessera.cli import check_blend_size
from tessera_addon.session import InputError, ensure_registered, open_blend

from .common import AA_MODES, exit_process, run_command, set_image_output, set_tessera_aa
from .frame_output import blender_image
from .render_frames import IMAGE_FORMATS as FORMATS   # extension -> (Blender file format, colour mode)
from .render_frames import check_output
OVERRIDES = ("lighting", "shading", "texture_filter", "threads")


def build_parser():
    p = argparse.ArgumentParser(
        prog="tessera render",
        description="Render FILE.blend with Tessera and write the image (format by extension: "
                    f"{', '.join(FORMATS)}). The file is never saved.")
    p.add_argument("file", metavar="FILE.blend")
    p.add_argument("-o", "--output", default="out.png", help="image to write (default: %(default)s)")
    p.add_argument("--frame", type=int, help="frame to render (default: the file's current frame)")
    p.add_argument("--width", type=int, help="pixels (default: the file's resolution)")
    p.add_argument("--height", type=int, help="pixels (default: the file's resolution)")
    p.add_argument("--lighting", choices=("BLINN_PHONG", "UNLIT"))
    p.add_argument("--shading", choices=("FLAT", "GOURAUD", "PHONG"))
    p.add_argument("--aa", choices=AA_MODES)
    p.add_argument("--aa-samples", type=int, help="MSAA 1, 2, 4, 8, 16; SSAA 4, 9, 16; TAA 1-256 (alone: MSAA)")
    p.add_argument("--texture-filter", choices=("NEAREST", "BILINEAR", "TRILINEAR", "ANISOTROPIC"))
    p.add_argument("--threads", type=int, help="worker threads, 0 = all cores")
    return p


def run(args):
    ext = os.path.splitext(args.output)[1].lower()
    if ext not in FORMATS:
        raise InputError(f"cannot write {args.output!r}: unsupported extension {ext or '(none)'!r}; "
                           f"supported: {', '.join(FORMATS)}")
    out = os.path.abspath(args.output)
    if os.path.isdir(out):
        raise InputError(f"cannot write {args.output!r}: it is a directory")
    try:      # before the render, not after it; a missing folder is made, as --frames makes it
        check_output(args.output, [0], samples=False)
        check_blend_size(args)
    except ValueError as e:
        raise InputError(str(e)) from None
    ensure_registered()
    scene = open_blend(args.file)
    r = scene.render
    if args.width is not None or args.height is not None:
        r.resolution_x = args.width or r.resolution_x
        r.resolution_y = args.height or r.resolution_y
        r.resolution_percentage = 100
    if args.frame is not None:
        scene.frame_set(args.frame)
    props = scene.tessera
    for name in OVERRIDES:
        value = getattr(args, name)
        if value is not None:
            setattr(props, name, value)
    set_tessera_aa(props, args.aa, args.aa_samples)
    r.engine = "TESSERA"
    fmt, mode = FORMATS[ext]
    set_image_output(r, fmt, mode, "32" if fmt == "OPEN_EXR" else None)
    r.use_file_extension = False
    os.makedirs(os.path.dirname(out), exist_ok=True)
    try:
        blender_image(r, out, lambda: bpy.ops.render.render(write_still=True), f"frame {scene.frame_current}")
    except (RuntimeError, OSError) as e:      # OSError: the temporary file (tessera.post.DiskFull too)
        print(f"tessera render: render failed: {str(e).strip()}", file=sys.stderr)
        return 1
    w = r.resolution_x * r.resolution_percentage // 100
    h = r.resolution_y * r.resolution_percentage // 100
    print(f"wrote {args.output}: {w}x{h}, frame {scene.frame_current}, {fmt}, {os.path.getsize(out)} bytes")
    return 0


def main(argv=None):
    return run_command("render", run, build_parser().parse_args(argv))


if __name__ == "__main__":
    exit_process(main())
