"""Command line: ``tessera render`` and ``tessera compare``.

``tessera render`` without a scene renders the built-in demo here. A .blend
file (``tessera render FILE.blend``, ``tessera compare FILE.blend``) needs
Blender: this module never imports bpy; it checks that the interpreter could
(``importlib.util.find_spec``) and runs the Blender-side command in a separate
process of the same interpreter (``python -m``: render-blend, render-frames,
compare, report), whose output and exit code pass through; the tools' package
names each command's module (entry points ``tessera.blender_commands``), so this
module names none. ``--frames`` of a .blend goes to the farm (``tessera_farm``,
also the ``tessera-farm`` command) with the command line as given, so the farm's
own options (SLURM's, listed by ``tessera-farm --help``) pass through too.
"""
from __future__ import annotations

import argparse
import importlib.metadata
import importlib.util
import os
import subprocess
import sys
from typing import Optional, Sequence

from . import __version__, post
from .demo import demo_scene, demo_settings
from .renderer import render
from .scene import AA_MODES, LIGHTING_MODES, PASSES, SHADING_MODES
from .texture import FILTERS


def main(argv: Optional[Sequence[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        if argv[:1] == ["report"]:
            # every option is the report's own (it answers --help too): pass them through
            args = argparse.Namespace(run=_run_report, report_args=argv[1:])
        else:
            args, unknown = parser.parse_known_args(argv)
            if unknown and not (args.command == "render" and _goes_to_farm(args)):
                parser.parse_args(argv)     # the usual "unrecognized arguments" error, exit 2
            args.raw = argv[1:]
    except SystemExit as e:  # --help, --version and usage errors: return the code instead of exiting
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    try:
        return args.run(args)
    except (ValueError, OSError) as e:
        print(f"tessera: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tessera: interrupted", file=sys.stderr)
        return 130


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tessera", description="Tessera, a software rasterizer.")
    parser.add_argument("--version", action="version", version=f"tessera {__version__}")
    commands = parser.add_subparsers(title="commands", dest="command", required=True, metavar="COMMAND")
    _add_render(commands)
    _add_compare(commands)
    _add_report(commands)
    return parser


def _add_render(commands) -> None:
    p = commands.add_parser(
        "render", help="render a scene (the built-in demo by default, or a .blend) to an image",
        description="Render SCENE, or the built-in demo scene when SCENE is left out, and write the image. "
                    f"Output formats by extension: {', '.join(post.FORMATS)}. A .blend SCENE is rendered "
                    "through Blender (bpy) with the Tessera add-on and its own settings (scene.tessera); "
                    "the options given here override them.")
    p.add_argument("scene", nargs="?", metavar="SCENE", help="a .blend file (needs bpy); default: the demo")
    p.add_argument("-o", "--output", default="out.png", help="image to write (default: %(default)s)")
    p.add_argument("--width", type=int, default=None, help="pixels (default: 640, or the .blend's)")
    p.add_argument("--height", type=int, default=None, help="pixels (default: 360, or the .blend's)")
    p.add_argument("--frame", type=int, default=None, help="frame of a .blend to render (default: its current)")
    p.add_argument("--frames", default=None, metavar="A-B",
                   help="frames of a .blend (N or A-B): the -o pattern's #### becomes the frame number; images "
                        "by its extension, or with --passes data-set samples (.exr, .npz, .json). Rendered by "
                        "local worker processes, or a Dask cluster (tessera_farm); the same command "
                        "again resumes")
    p.add_argument("--workers", type=int, default=None,
                   help="--frames on this many local worker processes (default: cores / 2)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="--frames on an existing Dask cluster instead")
    p.add_argument("--slurm-jobs", type=int, default=None, metavar="N",
                   help="--frames on N SLURM jobs (dask-jobqueue; more options: tessera-farm --help)")
    p.add_argument("--chunk", type=int, default=None, help="frames per task (default: 4)")
    p.add_argument("--lighting", choices=LIGHTING_MODES, default=None, help="(default: BLINN_PHONG)")
    p.add_argument("--shading", choices=SHADING_MODES, default=None, help="(default: PHONG)")
    p.add_argument("--aa", choices=AA_MODES, default=None,
                   help="anti-aliasing (default: MSAA if --aa-samples is given, else NONE)")
    p.add_argument("--aa-samples", type=int, default=None,
                   help="samples per pixel: MSAA 1, 2, 4, 8, 16; SSAA 4, 9, 16 (k x k); TAA sub-frames")
    p.add_argument("--texture-filter", choices=FILTERS, default=None, help="(default: TRILINEAR)")
    p.add_argument("--threads", type=int, default=None, help="worker threads, 0 = all cores (default)")
    p.add_argument("--passes", default=None, metavar="NAMES",
                   help="passes, comma-separated. The demo: extra channels of an .exr output "
                        f"({','.join(PASSES)}). A .blend: the data-set passes (depth, distance, normal, "
                        "normal_camera, uv, object_index, material_index, instance, alpha), written per frame "
                        "as .exr + .npz + .json")
    p.add_argument("--exr-compression", choices=("zip", "zips", "piz", "rle", "none"), default=None,
                   help="the data-set EXRs' lossless compression (.blend with --passes; default zip)")
    p.add_argument("--passes-only", action="store_true",
                   help="render the passes without lighting, textures or vertex colours (Combined: flat colour)")
    p.add_argument("--backface-culling", action="store_true", help="(demo only)")
    p.add_argument("--no-skip-unused", dest="skip_unused", action="store_false",
                   help="run every stage even when the scene does not need it (for benchmarks; demo only)")
    p.set_defaults(run=_run_render)


def _add_compare(commands) -> None:
    p = commands.add_parser(
        "compare", help="render a .blend with Tessera and Workbench (and Eevee) side by side, with errors",
        description="Render FILE.blend with Tessera and with Workbench (and Eevee with --eevee) at one size "
                    "with the Standard view transform; write one PNG with the images side by side and FLIP "
                    "error heat maps, and print the time, PSNR, mean FLIP and SSIM of each against Tessera. "
                    "Matching settings: Tessera UNLIT vs Workbench Flat lighting with Texture colour; Tessera "
                    "Blinn-Phong vs Eevee with shadows off (see docs/compare.md). The file is never saved. "
                    "Needs bpy, flip-evaluator and scikit-image.")
    p.add_argument("scene", metavar="FILE.blend")
    p.add_argument("-o", "--output", default="compare.png", help="PNG to write (default: %(default)s)")
    p.add_argument("--eevee", action="store_true",
                   help="also compare Tessera Blinn-Phong with Eevee, shadows off (5-20 s more)")
    p.add_argument("--mode", choices=("unlit", "lit"), default=None,
                   help="unlit: Tessera UNLIT vs Workbench Flat (default); lit: only Tessera Blinn-Phong vs Eevee")
    p.add_argument("--width", type=int, default=None, help="pixels (default: the file's resolution)")
    p.add_argument("--height", type=int, default=None, help="pixels (default: the file's resolution)")
    p.add_argument("--frame", type=int, default=None, help="frame to render (default: the file's current)")
    p.add_argument("--aa", choices=AA_MODES, default=None, help="Tessera's anti-aliasing (default: the file's)")
    p.add_argument("--aa-samples", type=int, default=None,
                   help="Tessera's samples (MSAA 1, 2, 4, 8, 16; SSAA 4, 9, 16; TAA 1-256); without --aa: MSAA N, "
                        "0 = off; Workbench and Eevee follow (default: the file's)")
    p.add_argument("--texture-filter", choices=FILTERS, default=None,
                   help="Tessera's texture filter (default: the file's; lowered to BILINEAR with AA off)")
    p.add_argument("--eevee-samples", type=int, default=None, help="Eevee's samples (default: 16)")
    p.add_argument("-v", "--verbose", action="store_true", help="print the Tessera render reports")
    p.set_defaults(run=_run_compare)


def _run_report(args) -> int:
    return run_blender_command("report", args.report_args)


def _add_report(commands) -> None:
    # Listed for `tessera --help`; main() passes the report's arguments through
    # untouched (the report command parses them and answers --help).
    commands.add_parser(
        "report", add_help=False,
        help="anti-aliasing and texture filtering on the sample scenes: error against run time",
        description="Render every AA method and texture filter on the sample scenes and write a CSV, a "
                    "Markdown table, error-against-time charts, crops with FLIP maps and a temporal-stability "
                    "figure (default folder docs/report). Options: tessera report --help.")


def _pass_list(text: str) -> tuple:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in PASSES]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown pass {unknown[0]!r}; known: {','.join(PASSES)}")
    return names


BLENDER_NEEDED = ("comparing/rendering .blend files needs Blender as a Python module (pip install bpy==5.3.0 "
                  "in Python 3.13, or bpy 4.2 LTS in Python 3.11); see README")


def _find(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None   # finds, never imports
    except (ImportError, ValueError):
        return False


def blender_available() -> bool:
    """Whether this interpreter could import bpy (checked without importing it)."""
    return _find("bpy")


# The Blender-side commands are a plugin table: the tools' package names the module of each
# (its entry points "tessera.blender_commands"), so the core names none of them.
COMMANDS_GROUP = "tessera.blender_commands"


def blender_command_module(command: str) -> str:
    """The module that runs Blender-side ``command`` (compare, report, render-blend,
    render-frames, farm), from the installed tools' entry points; ValueError if none is."""
    found = importlib.metadata.entry_points(group=COMMANDS_GROUP, name=command)
    if not found:
        raise ValueError(f"the Blender-side commands (tessera_tools, tessera_farm) are not installed beside "
                         f"tessera, so {command!r} is not available; install them from the checkout: "
                         "pip install -e tools (scripts/setup.sh does)")
    return next(iter(found)).value


def run_blender_command(command: str, argv: Sequence[str], replace: bool = False) -> int:
    """Blender-side ``command`` (blender_command_module) in a child process of this interpreter
    (``python -m``); its exit code.

    The child's output and errors go straight to this process's stdout and stderr.
    ``replace``: this process becomes the command (exec), so that a signal sent to it (Ctrl-C,
    a kill) reaches the command itself, which handles it (the farm cancels its job)."""
    if not blender_available():
        raise ValueError(BLENDER_NEEDED)
    module = blender_command_module(command)
    sys.stdout.flush()
    sys.stderr.flush()
    if replace:
        os.execv(sys.executable, [sys.executable, "-m", module, *argv])
    return subprocess.run([sys.executable, "-m", module, *argv]).returncode


def option_flags(args, names) -> list:
    """The command line that gives ``args``' values of ``names`` again (None and False left out,
    True a bare flag)."""
    out = []
    for name in names:
        value = getattr(args, name, None)
        if value is None or value is False:
            continue
        flag = "--" + name.replace("_", "-")
        out += [flag] if value is True else [flag, str(value)]
    return out


def _is_blend(path: str) -> bool:
    return path.lower().endswith(".blend")


FARM_OPTIONS = ("workers", "scheduler", "slurm_jobs", "chunk")


def _goes_to_farm(args) -> bool:
    return bool(args.scene) and _is_blend(args.scene) and (
        args.frames is not None or any(getattr(args, name) is not None for name in FARM_OPTIONS))


# Blender's bounds of scene.render.resolution_x / _y: it clamps anything outside them silently.
BLENDER_MIN_SIZE, BLENDER_MAX_SIZE = 4, 65536


def blend_size_error(flag: str, value: int) -> str:
    """What is wrong with a --width or --height Blender cannot render."""
    bound = (f"below Blender's minimum of {BLENDER_MIN_SIZE}" if value < BLENDER_MIN_SIZE
             else f"above Blender's maximum of {BLENDER_MAX_SIZE}")
    return f"--{flag} {value}: {bound} pixels a side (Blender renders {BLENDER_MIN_SIZE} to {BLENDER_MAX_SIZE})"


def check_blend_size(args) -> None:
    """--width/--height of a .blend within what Blender renders, refused before Blender starts
    (it would clamp 1 to 4 and write a 4 x 4 image without a word)."""
    for flag in ("width", "height"):
        value = getattr(args, flag, None)
        if value is not None and not BLENDER_MIN_SIZE <= value <= BLENDER_MAX_SIZE:
            raise ValueError(blend_size_error(flag, value))


def _run_blend(args) -> int:
    check_blend_size(args)
    if _goes_to_farm(args):
        return _run_farm(args)
    if args.passes is not None:
        return _run_frames(args)
    if args.passes_only:
        raise ValueError("--passes-only: name the passes too (--passes depth,normal,...)")
    _demo_only(args)
    argv = ["-o", args.output, *option_flags(
        args, ("frame", "width", "height", "lighting", "shading", "aa", "aa_samples", "texture_filter", "threads")),
        "--", args.scene]
    return run_blender_command("render-blend", argv)


def _demo_only(args) -> None:
    used = [flag for flag, on in (("--backface-culling", args.backface_culling),
                                  ("--no-skip-unused", not args.skip_unused)) if on]
    if used:
        raise ValueError(f"{', '.join(used)}: not available for a .blend (set them in the file)")


def _run_frames(args) -> int:
    """--passes on a .blend's one frame: a data-set sample (the render-frames command)."""
    _demo_only(args)
    argv = ["-o", args.output, "--passes", args.passes, *option_flags(
        args, ("frame", "passes_only", "exr_compression", "width", "height", "lighting", "shading", "aa",
               "aa_samples", "texture_filter", "threads")), "--", args.scene]
    return run_blender_command("render-frames", argv)


def _run_farm(args) -> int:
    """--frames of a .blend: the farm with the command line as given."""
    _demo_only(args)
    if args.frames is None:
        raise ValueError("--workers, --scheduler, --slurm-jobs, --chunk: only with --frames A-B")
    if "-o" not in args.raw and "--output" not in args.raw and not any(a.startswith("--output=") for a in args.raw):
        raise ValueError("--frames: give the output pattern, -o out/frame_####.png (#### = the frame number)")
    return run_blender_command("farm", args.raw, replace=True)


def _run_compare(args) -> int:
    if not _is_blend(args.scene):
        raise ValueError(f"cannot compare {args.scene!r}: not a .blend file")
    check_blend_size(args)
    names = ("eevee", "mode", "width", "height", "frame", "aa", "aa_samples", "texture_filter", "eevee_samples",
             "verbose")
    argv = ["-o", args.output, *option_flags(args, names), "--", args.scene]
    return run_blender_command("compare", argv)


def _run_render(args) -> int:
    if args.scene:
        if not _is_blend(args.scene):
            raise ValueError(f"cannot read scene {args.scene!r}: unsupported scene file (known: .blend, "
                             "rendered through Blender)")
        return _run_blend(args)
    if args.frames is not None:
        raise ValueError("--frames: only for a .blend (the demo has one frame)")
    if any(getattr(args, name) is not None for name in FARM_OPTIONS):
        raise ValueError("--workers, --scheduler, --slurm-jobs, --chunk: only for --frames of a .blend")
    try:
        passes = _pass_list(args.passes) if args.passes is not None else ()
    except argparse.ArgumentTypeError as e:
        raise ValueError(f"--passes: {e}") from None
    width = 640 if args.width is None else args.width
    height = 360 if args.height is None else args.height
    aa = args.aa or ("MSAA" if args.aa_samples is not None else "NONE")
    settings = demo_settings(
        width, height, lighting=args.lighting or "BLINN_PHONG", shading=args.shading or "PHONG", aa=aa,
        aa_samples=args.aa_samples or 4, texture_filter=args.texture_filter or "TRILINEAR",
        threads=0 if args.threads is None else args.threads, passes=passes, backface_culling=args.backface_culling,
        skip_unused=args.skip_unused, color=not args.passes_only)
    scene = demo_scene(width, height)
    # an unwritable output should fail before the render, not after it
    post.check_target(args.output, passes=bool(passes))
    frame = render(scene, settings)
    post.write_image(args.output, frame, passes=bool(passes))
    print(frame.report)
    print(f"wrote {args.output}: {settings.width}x{settings.height}, "
          f"channels {','.join(post.channel_names(args.output))}, {os.path.getsize(args.output)} bytes")
    return 0
