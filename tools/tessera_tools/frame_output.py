"""How a rendered frame's files reach their names (render_frames, render_blend): Blender's
image is written to a temporary name beside its path, decoded in full (Blender's writers say
"Saved" after a short write) and only then renamed into place; a data-set sample's files are
written by tessera.dataset, which checks their sizes. Each file's size and SHA-256 go into the
frame's record (``digests``), against which a resumed job checks what is on disk
(tessera_farm.resume).

A write that runs out of room raises tessera.post.DiskFull naming the file; any other
failure to render or to write is a RenderError. Needs bpy only where it renders.
"""
from __future__ import annotations

import os
import time

from tessera.post import DiskFull, _remove_quietly, _reserve_temp, check_complete, no_room

from .frame_records import file_state


class RenderError(RuntimeError):
    """A frame did not render, or its file was not written (exit 1)."""


def digests(paths) -> dict:
    """path -> file_state of the files just written, for the frame's record."""
    return {path: file_state(path) for path in paths}


def blender_image(render, path: str, run, what: str):
    """``run()`` renders with Blender writing to ``render.filepath``, pointed at a temporary
    name beside ``path``; the file is renamed to ``path`` once every pixel of it decodes.
    ``what`` names the render in errors ("frame 3"). ``run``'s result."""
    folder = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as e:
        raise no_room(path, e) or RenderError(f"{what}: cannot make the folder {folder!r}: {e.strerror}") from None
    tmp = _reserve_temp(path, os.path.splitext(path)[1])
    try:
        os.truncate(tmp, 0)
        render.filepath = tmp
        result = run()
        if os.path.getsize(tmp) == 0:
            raise no_room(path) or RenderError(f"{what}: Blender wrote no image (see the messages above)")
        try:
            check_complete(tmp, path)
        except ValueError as e:
            raise RenderError(f"{what}: {e}") from None
        os.replace(tmp, path)
    except BaseException:
        _remove_quietly(tmp)
        raise
    return result


def render_operator(bpy, number, caught, write_still=False):
    try:
        bpy.ops.render.render(write_still=write_still)
    except RuntimeError as e:
        raise RenderError(f"frame {number}: {str(e).strip()}") from None
    if not caught:
        raise RenderError(f"frame {number}: the engine rendered no frame (see the messages above)")


def render_image(bpy, render, path, caught, number):
    """The frame rendered and written by Blender (its colour management and file settings);
    ((path,), when the render ended)."""
    rendered = []

    def run():
        render_operator(bpy, number, caught, write_still=True)
        rendered.append(time.perf_counter())

    blender_image(render, path, run, f"frame {number}")
    # Blender writes the file after the engine returns: in frame_times it is Blender's share
    return (path,), rendered[0]


def render_sample(bpy, dataset, names, stem, caught, writing, number, sample_passes):
    """The frame's data-set sample (.exr, .npz, .json) written from core's arrays."""
    render_operator(bpy, number, caught)
    frame, core_scene, exported = caught[-1]
    from tessera_addon.cryptomatte import name_as_blender  # noqa: PLC0415 - needs bpy
    name_as_blender(frame, core_scene, exported)
    rendered = time.perf_counter()
    core, extra = sample_passes(names, frame, core_scene, exported)
    folder = os.path.dirname(os.path.abspath(stem))
    try:
        os.makedirs(folder, exist_ok=True)
        paths = dataset.write_sample(stem, frame, core_scene.camera, extra=extra, only=core, **writing)
    except DiskFull:
        raise
    except (OSError, ValueError) as e:
        raise no_room(stem, e if isinstance(e, OSError) else None) or RenderError(f"frame {number}: {e}") from None
    return paths, rendered
