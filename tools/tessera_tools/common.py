"""What the tools share: their exit codes, and the command-line overrides of a scene's size,
frame and anti-aliasing (``--width``, ``--height``, ``--frame``, ``--aa``, ``--aa-samples``).

Exit codes: 0 success, 1 a render failed, 2 bad input, 130 interrupted.
"""
from __future__ import annotations

import os
import sys

from tessera_addon.properties import AA_COUNTS
from tessera_addon.session import InputError

AA_MODES = ("NONE", "SSAA", "MSAA", "FXAA", "TAA")


class RenderFailed(Exception):
    """A renderer produced no image (exit 1)."""


def run_command(prog: str, run, args) -> int:
    """``run(args)`` for the command ``tessera <prog>``, its errors as one line
    on stderr and an exit code: 2 bad input, 1 a render failed, 130 interrupted."""
    try:
        return run(args)
    except InputError as e:
        print(f"tessera {prog}: error: {e}", file=sys.stderr)
        return 2
    except RenderFailed as e:
        print(f"tessera {prog}: render failed: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"tessera {prog}: interrupted", file=sys.stderr)
        return 130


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
        raise InputError(f"{mode} takes {shown} samples, not {samples}")
    props.aa = mode
    if allowed is not None:
        props.aa_samples = samples


def set_image_output(render, file_format: str, color_mode: str, color_depth=None) -> None:
    """Write still images of ``file_format`` whatever the file's output was: from Blender 5.0
    a video (or multilayer) output must first be switched to the image media type, and
    setting an image format on a video output raises there."""
    fmt = render.image_settings
    if hasattr(fmt, "media_type") and fmt.media_type != "IMAGE":
        fmt.media_type = "IMAGE"
    fmt.file_format = file_format
    fmt.color_mode = color_mode
    if color_depth is not None:
        fmt.color_depth = color_depth


def exit_process(code: int) -> None:
    """End a tool's process with ``code``, skipping the interpreter's teardown: bpy 4.2 LTS
    segfaults there once the add-on's scene settings were registered (exit 139 after a
    good run, checked with bpy 4.2.23; 5.3 exits cleanly)."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
