"""Frames of a .blend: as data-set samples (``--passes``: per frame a multilayer EXR with
the conventions in its header, an ``.npz`` with the same arrays and a JSON sidecar,
tessera.dataset), or as images written by Blender's own writer (no ``--passes``: the
format by the extension, as F12's, colour-managed).

    python -m tessera_tools.render_frames FILE.blend [--passes depth,normal,instance]
        --frames 1-24 -o out/frame_####.exr [--passes-only] [--width W --height H] [--aa ...]
        [--report-file frames.jsonl]

(``tessera render FILE.blend --passes ... --frames ... -o ...`` runs this in a Python
that has ``bpy``.) From a script, in a process of its own (bpy wants the main thread)::

    from tessera_tools.render_frames import render_frames
    done = render_frames("scene.blend", range(1, 25), "out/frame_####.exr",
                         ("depth", "normal", "instance"), {"passes_only": True})
    for frame in done:
        print(frame.number, frame.paths, frame.seconds)
        print(frame.report)            # core's render report: what ran, what was left out

Each frame is rendered by Blender's F12 path with the engine TESSERA (so the file's
own settings, visibility and modifiers apply), with only the asked-for passes'
view-layer flags on; a sample's files are written from core's arrays, not read back
from Blender. Every file goes to a temporary name first and is renamed into place once
it is checked (frame_output); a full disk is an error naming the file.
Everything is checked before the first render: a bad pass name, frame range or
output pattern writes nothing. ``--report-file`` gets a JSON line per frame: where its
time went (frame change, export, core render, Blender's share, file write) and core's
render report. ``tessera render FILE.blend --frames`` runs FrameRenderer in a farm
worker's render child (tessera_farm.render_server), kept from chunk to chunk.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import sys
import time
from dataclasses import dataclass

from tessera.post import DiskFull, no_room

from . import frame_inputs, frame_records
from .frame_output import RenderError, digests, render_image, render_sample
from .pass_table import PASS_TABLE, flags_off_and_on, parse_passes, sample_passes

_HASHES = re.compile(r"#+")
# scene.tessera settings a caller may set; width, height and aa/aa_samples are handled apart
SETTINGS = ("lighting", "shading", "texture_filter", "threads", "passes_only", "memory_budget")
# how the files are written (tessera.dataset.write_sample), not scene settings
WRITING = ("exr_compression", "npz_compressed")
# an image sequence's extension -> (Blender's file format, colour mode)
IMAGE_FORMATS = {
    ".png": ("PNG", "RGBA"),
    ".exr": ("OPEN_EXR", "RGBA"),
    ".tif": ("TIFF", "RGBA"),
    ".tiff": ("TIFF", "RGBA"),
    ".jpg": ("JPEG", "RGB"),
    ".jpeg": ("JPEG", "RGB"),
}
SAMPLE_SUFFIXES = (".exr", ".npz", ".json")


@dataclass
class FrameDone:
    number: int
    paths: tuple        # (.exr, .npz, .json), or the image
    report: object      # tessera's RenderReport of the frame
    seconds: float      # the render and the writes, wall clock
    times: dict = dataclasses.field(default_factory=dict)   # seconds by step (frame_times)
    digests: dict = dataclasses.field(default_factory=dict)   # path -> size and SHA-256 as written
    inputs: dict = dataclasses.field(default_factory=dict)    # external file read -> SHA-256 (None: missing)


def parse_frames(text) -> tuple:
    """``"1-24"``, ``"7"`` (or an int, or a sequence of ints) -> the frame numbers; ValueError if bad."""
    if isinstance(text, int):
        return (text,)
    if not isinstance(text, str):
        frames = tuple(text)
        if not frames or not all(isinstance(f, int) for f in frames):
            raise ValueError(f"--frames {text!r}: expected frame numbers")
        return frames
    m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", text)
    if m is None:
        raise ValueError(f"--frames {text!r}: expected N or A-B (e.g. 1-24)")
    first = int(m.group(1))
    last = int(m.group(2)) if m.group(2) is not None else first
    if last < first:
        raise ValueError(f"--frames {text!r}: the range ends before it starts")
    return tuple(range(first, last + 1))


def frame_path(pattern: str, frame: int) -> str:
    """Blender's rule: the last run of ``#`` becomes the frame number, zero-padded to its length."""
    runs = list(_HASHES.finditer(pattern))
    if not runs:
        return pattern
    run = runs[-1]
    return pattern[:run.start()] + str(frame).zfill(run.end() - run.start()) + pattern[run.end():]


def frame_files(pattern: str, frame: int, samples: bool = True) -> tuple:
    """The files frame ``frame`` writes: a sample's .exr, .npz and .json, or the one image."""
    path = frame_path(pattern, frame)
    if not samples:
        return (path,)
    stem = os.path.splitext(path)[0]
    return tuple(stem + suffix for suffix in SAMPLE_SUFFIXES)


def check_output(pattern: str, frames, samples: bool = True) -> list:
    """Each frame's path without its extension; ValueError naming what is wrong. ``samples``:
    data-set samples (an .exr pattern), else images (IMAGE_FORMATS' extensions)."""
    ext = os.path.splitext(pattern)[1].lower()
    if samples and ext != ".exr":
        raise ValueError(f"-o {pattern!r}: the output must be an .exr file pattern (e.g. out/frame_####.exr)")
    if not samples and ext not in IMAGE_FORMATS:
        raise ValueError(f"-o {pattern!r}: unsupported extension {ext or '(none)'!r}; supported: "
                         f"{', '.join(IMAGE_FORMATS)}")
    if len(frames) > 1 and "#" not in os.path.basename(pattern):
        raise ValueError(f"-o {pattern!r}: {len(frames)} frames need #### in the file name for the frame number")
    folder = os.path.dirname(os.path.abspath(pattern))
    existing = folder
    while not os.path.exists(existing):     # a missing folder is made at the first write, as Blender does
        existing = os.path.dirname(existing)
    if not os.path.isdir(existing):
        raise ValueError(f"-o {pattern!r}: {existing!r} is a file, not a folder")
    if not os.access(existing, os.W_OK):
        raise ValueError(f"-o {pattern!r}: folder {existing!r} is not writable")
    return [os.path.splitext(frame_path(pattern, f))[0] for f in frames]


def render_frames(blend, frames, output_pattern, passes, settings=None, log=None, report_file=None) -> list:
    """Render ``frames`` of ``blend`` into ``output_pattern`` (``####``: the frame number) with
    ``passes`` (names of pass_table.PASS_TABLE; none: images by the pattern's extension, written
    by Blender); ``settings``: scene.tessera overrides (SETTINGS), ``width``, ``height``, ``aa``,
    ``aa_samples``, and how the files are written (WRITING: ``exr_compression``,
    ``npz_compressed``). Returns a FrameDone per frame (picklable: a worker process can send
    them back). Needs bpy, on the thread that imported it (a Dask job: a child process per
    chunk of frames); ``log(text)`` hears a line per frame; ``report_file`` (a path) gets each
    frame's record as a JSON line (frame_record)."""
    frames = parse_frames(frames)
    check_output(os.fspath(output_pattern), frames, samples=bool(passes))
    return FrameRenderer(blend, output_pattern, passes, settings).render(frames, log=log, report_file=report_file)


class FrameRenderer:
    """A .blend opened once with the settings applied, then frames rendered on request
    (render_server keeps one in a farm worker's child for chunk after chunk). Every frame is
    rendered on its own: TAA history is never carried from the frame before (a frame is the
    same image whichever frames a process rendered first, as a one-frame range renders it)."""

    def __init__(self, blend, output_pattern, passes, settings=None):
        started = time.perf_counter()
        import bpy  # noqa: PLC0415 - the names above are checked without Blender

        from tessera import dataset  # noqa: PLC0415
        from tessera_addon.session import InputError, ensure_registered, open_blend  # noqa: PLC0415

        from .common import set_tessera_aa  # noqa: PLC0415

        self.names = names = parse_passes(passes) if passes else ()
        self.pattern = os.fspath(output_pattern)
        check_output(self.pattern, (1,), samples=bool(names))
        settings = dict(settings or {})
        unknown = set(settings) - set(SETTINGS) - set(WRITING) - {"width", "height", "aa", "aa_samples"}
        if unknown:
            raise ValueError(f"render_frames: unknown settings {sorted(unknown)}; known: "
                             f"{', '.join(SETTINGS + WRITING)}, width, height, aa, aa_samples")
        self.writing = {name: settings[name] for name in WRITING if settings.get(name) is not None}
        if self.writing.get("exr_compression", "zip") not in dataset.EXR_COMPRESSIONS:
            raise ValueError(f"EXR compression {self.writing['exr_compression']!r}: expected one of "
                             f"{', '.join(dataset.EXR_COMPRESSIONS)}")
        if settings.get("passes_only") and not names:
            raise ValueError("--passes-only: name the passes too (--passes depth,normal,...)")
        ensure_registered()
        ready = time.perf_counter()
        try:
            self.scene = scene = open_blend(os.fspath(blend))
            _apply(scene, settings, set_tessera_aa)
        except InputError as e:
            raise ValueError(str(e)) from None
        opened = time.perf_counter()
        self.layer = layer = bpy.context.view_layer
        for flag, on in flags_off_and_on(names).items():
            owner, _, attr = flag.rpartition(".")
            setattr(getattr(layer, owner) if owner else layer, attr, on)
        scene.tessera.taa_carry_history = False
        r = scene.render
        r.engine = "TESSERA"
        r.use_single_layer = True          # the active view layer only
        r.use_multiview = False            # one camera: the files hold one view
        if names:
            r.use_compositing = False      # the files come from core's arrays: Blender's post is wasted
            r.use_sequencer = False
        else:
            from .common import set_image_output  # noqa: PLC0415 - as set_tessera_aa above
            fmt, mode = IMAGE_FORMATS[os.path.splitext(self.pattern)[1].lower()]
            set_image_output(r, fmt, mode, "32" if fmt == "OPEN_EXR" else None)
            r.use_file_extension = False
        # the process's start-up, stated with the first frame it renders
        self.process = {"startup": frame_records.since_launch(started), "add-on register": ready - started,
                        "file open": opened - ready}
        self.rendered = 0
        self.inputs = frame_inputs.InputDigests()

    def render(self, frames, log=None, report_file=None) -> list:
        import bpy  # noqa: PLC0415

        from tessera import dataset  # noqa: PLC0415
        from tessera_addon.session import registered_engine  # noqa: PLC0415

        frames = parse_frames(frames)
        stems = check_output(self.pattern, frames, samples=bool(self.names))
        names, scene, r = self.names, self.scene, self.scene.render
        caught = []

        def listen(frame, core_scene, exported, layer_name, view):
            if layer_name == self.layer.name and not view:
                caught.append((frame, core_scene, exported))
                return bool(names)   # a sample's files come from core's arrays: Blender's result is never read
            return False

        done = []
        records = open(report_file, "a") if report_file else None   # noqa: SIM115 - closed below
        listeners = registered_engine("TESSERA").frame_listeners   # the engine Blender runs
        listeners.append(listen)
        try:
            for number, stem in zip(frames, stems):
                t0 = time.perf_counter()
                caught.clear()
                scene.frame_set(number)
                t_set = time.perf_counter()
                if names:
                    paths, written = render_sample(bpy, dataset, names, stem, caught, self.writing, number,
                                                   sample_passes)
                else:
                    paths, written = render_image(bpy, r, frame_path(self.pattern, number), caught, number)
                t_end = time.perf_counter()
                times = frame_records.frame_times(t_set - t0, written - t_set, t_end - written)
                done.append(FrameDone(number, paths, caught[-1][0].report, t_end - t0, times, digests(paths),
                                      self.inputs.digests(bpy, number)))
                self.rendered += 1
                if records is not None:
                    first = self.process if self.rendered == 1 else None
                    try:
                        records.write(json.dumps(frame_records.frame_record(done[-1], first)) + "\n")
                        records.flush()
                    except OSError as e:
                        raise no_room(report_file, e) or RenderError(f"cannot write {report_file!r}: {e}") from None
                if log is not None:
                    log(f"frame {number}: wrote {', '.join(paths)} in {done[-1].seconds:.2f} s")
        finally:
            listeners.remove(listen)
            if records is not None:
                try:
                    records.close()
                except OSError:
                    pass    # every line was flushed as it was written: a failure there has been raised
        return done


def _apply(scene, settings, set_tessera_aa) -> None:
    r = scene.render
    if settings.get("width") is not None or settings.get("height") is not None:
        for name in ("width", "height"):
            v = settings.get(name)
            if v is not None and not (isinstance(v, int) and 1 <= v <= 65536):
                raise ValueError(f"{name} {v!r} must be an integer between 1 and 65536")
        r.resolution_x = settings.get("width") or r.resolution_x
        r.resolution_y = settings.get("height") or r.resolution_y
        r.resolution_percentage = 100
    props = scene.tessera
    for name in SETTINGS:
        if settings.get(name) is not None:
            setattr(props, name, settings[name])
    set_tessera_aa(props, settings.get("aa"), settings.get("aa_samples"))


def build_parser():
    p = argparse.ArgumentParser(
        prog="tessera render",
        description="Render frames of FILE.blend with Tessera: with --passes as data-set samples (per frame an "
                    "EXR, an .npz and a JSON sidecar), without as images written by Blender (format by the "
                    f"extension: {', '.join(IMAGE_FORMATS)}). The file is never saved.")
    p.add_argument("file", metavar="FILE.blend")
    p.add_argument("-o", "--output", required=True, help="file pattern, #### = the frame number")
    p.add_argument("--passes", help=f"comma-separated: {','.join(PASS_TABLE)}")
    p.add_argument("--frames", help="N or A-B (default: --frame, or the file's current frame)")
    p.add_argument("--frame", type=int, help="one frame")
    p.add_argument("--passes-only", action="store_true", help="no lighting, textures or vertex colours")
    p.add_argument("--width", type=int)
    p.add_argument("--height", type=int)
    p.add_argument("--lighting", choices=("BLINN_PHONG", "UNLIT"))
    p.add_argument("--shading", choices=("FLAT", "GOURAUD", "PHONG"))
    p.add_argument("--aa", choices=("NONE", "SSAA", "MSAA", "FXAA", "TAA"))
    p.add_argument("--aa-samples", type=int)
    p.add_argument("--texture-filter", choices=("NEAREST", "BILINEAR", "TRILINEAR", "ANISOTROPIC"))
    p.add_argument("--threads", type=int)
    p.add_argument("--exr-compression", choices=("zip", "zips", "piz", "rle", "none"),
                   help="lossless EXR compression (default: zip; none writes about ten times faster)")
    p.add_argument("--report-file", help="append a JSON line per frame: its files, time split and render report")
    return p


def settings_from_args(args) -> dict:
    """render_frames' settings from the command line's options."""
    settings = {name: getattr(args, name) for name in ("width", "height", "lighting", "shading", "aa", "aa_samples",
                                                       "texture_filter", "threads")}
    settings["passes_only"] = args.passes_only or None
    settings["exr_compression"] = args.exr_compression
    return settings


def run(args) -> int:
    from .common import InputError  # noqa: PLC0415

    try:
        names = parse_passes(args.passes) if args.passes else ()
        if args.passes_only and not names:
            raise ValueError("--passes-only: name the passes too (--passes depth,normal,...)")
        if args.frames is not None and args.frame is not None:
            raise ValueError("give --frames or --frame, not both")
        frames = parse_frames(args.frames) if args.frames is not None else None
        if frames is None and args.frame is not None:
            frames = (args.frame,)
        if frames is not None:
            check_output(args.output, frames, samples=bool(names))
        if not os.path.isfile(args.file):
            raise ValueError(f"{args.file!r}: no such file")
        renderer = FrameRenderer(args.file, args.output, names, settings_from_args(args))
        if frames is None:      # the file's current frame, known once it is open
            frames = (renderer.scene.frame_current,)
            check_output(args.output, frames, samples=bool(names))
        done = renderer.render(frames, log=print, report_file=args.report_file)
    except ValueError as e:
        raise InputError(str(e)) from None
    except (RenderError, DiskFull) as e:
        print(f"tessera render: render failed: {e}", file=sys.stderr)
        return 1
    seconds = [f.seconds for f in done]
    print(f"wrote {len(done)} frames ({sum(len(f.paths) for f in done)} files), {sum(seconds):.2f} s")
    return 0


def main(argv=None):
    from .common import run_command  # noqa: PLC0415
    return run_command("render", run, build_parser().parse_args(argv))


if __name__ == "__main__":
    from .common import exit_process
    exit_process(main())
