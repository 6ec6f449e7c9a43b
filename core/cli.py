"""Command line: ``tessera render`` (more subcommands, e.g. compare and report, slot in beside it)."""
from __future__ import annotations

import argparse
import os
import sys
from typing import Optional, Sequence

from . import __version__, post
from .demo import demo_scene, demo_settings
from .pipeline import render
from .scene import AA_MODES, LIGHTING_MODES, MSAA_COUNTS, PASSES, SHADING_MODES, Scene
from .texture import FILTERS


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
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
    return parser


def _add_render(commands) -> None:
    p = commands.add_parser(
        "render", help="render a scene (the built-in demo by default) to an image",
        description="Render SCENE, or the built-in demo scene when SCENE is left out, and write the image. "
                    f"Output formats by extension: {', '.join(post.FORMATS)}.")
    p.add_argument("scene", nargs="?", metavar="SCENE", help="scene file (.blend needs the Blender add-on)")
    p.add_argument("-o", "--output", default="out.png", help="image to write (default: %(default)s)")
    p.add_argument("--width", type=int, default=640, help="pixels (default: %(default)s)")
    p.add_argument("--height", type=int, default=360, help="pixels (default: %(default)s)")
    p.add_argument("--lighting", choices=LIGHTING_MODES, default="BLINN_PHONG")
    p.add_argument("--shading", choices=SHADING_MODES, default="PHONG")
    p.add_argument("--aa", choices=AA_MODES, default=None,
                   help="anti-aliasing (default: MSAA if --aa-samples is given, else NONE)")
    p.add_argument("--aa-samples", type=int, choices=MSAA_COUNTS, default=None, help="MSAA samples per pixel")
    p.add_argument("--texture-filter", choices=FILTERS, default="TRILINEAR")
    p.add_argument("--threads", type=int, default=0, help="worker threads, 0 = all cores (default)")
    p.add_argument("--passes", type=_pass_list, default=(), metavar=",".join(PASSES),
                   help="extra passes, comma-separated; stored as channels of an .exr output")
    p.add_argument("--backface-culling", action="store_true")
    p.add_argument("--no-skip-unused", dest="skip_unused", action="store_false",
                   help="run every stage even when the scene does not need it (for benchmarks)")
    p.set_defaults(run=_run_render)


def _pass_list(text: str) -> tuple:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in PASSES]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown pass {unknown[0]!r}; known: {','.join(PASSES)}")
    return names


def load_scene_file(path: str) -> Scene:
    """The hook for scene files; none can be read without Blender yet."""
    if path.lower().endswith(".blend"):
        raise ValueError(f"rendering .blend files needs the Blender add-on (bpy); {path!r} cannot be read "
                         "by the command line yet. Render it from Blender with the add-on, or leave out "
                         "SCENE to render the built-in demo")
    raise ValueError(f"cannot read scene {path!r}: unsupported scene file (known: .blend via the Blender add-on)")


def _run_render(args) -> int:
    aa = args.aa or ("MSAA" if args.aa_samples is not None else "NONE")
    settings = demo_settings(
        args.width, args.height, lighting=args.lighting, shading=args.shading, aa=aa,
        aa_samples=args.aa_samples or 4, texture_filter=args.texture_filter, threads=args.threads,
        passes=args.passes, backface_culling=args.backface_culling, skip_unused=args.skip_unused)
    scene = load_scene_file(args.scene) if args.scene else demo_scene(args.width, args.height)
    # an unwritable output should fail before the render, not after it
    post.check_target(args.output, passes=bool(args.passes))
    frame = render(scene, settings)
    post.write_image(args.output, frame, passes=bool(args.passes))
    print(frame.report)
    print(f"wrote {args.output}: {settings.width}x{settings.height}, "
          f"channels {','.join(post.channel_names(args.output))}, {os.path.getsize(args.output)} bytes")
    return 0
