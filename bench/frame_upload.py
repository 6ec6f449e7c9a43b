"""What a Rendered-mode frame costs on its way to the screen (addon/viewport/draw.py), step by step.

    .venv/bin/python bench/frame_upload.py [--size 1280x720] [--runs 30]

Headless on bpy 5.3 (``gpu.init()``, llvmpipe here). For a float32 (H, W, 4) frame:
- prepare: FrameDrawer's CPU pass, the row flip fused with the clamp to +-65504, and the NaN check;
- buffer: wrapping the prepared array in a ``gpu.types.Buffer`` (shares its memory);
- upload RGBA16F / RGBA32F: ``GPUTexture((W, H), format=..., data=buffer)``, the GPU copy
  (the Python API has no call that writes into an existing texture: one per frame);
- draw: the texture drawn over a same-size RGBA16F offscreen (the viewport's colour buffer
  format), with the wait for the GPU (a one-pixel read);
- update + draw: FrameDrawer.update then draw, the whole cost of a new frame on screen.
Medians of --runs, in blocks of runs/3 per step that take turns (see main).
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import sys
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ROUNDS = 3

import bpy  # noqa: E402,F401 - gpu comes with it
from mathutils import Matrix  # noqa: E402


def _draw_module():
    # The module of the checkout as it is: it imports nothing from the add-on.
    spec = importlib.util.spec_from_file_location("viewport_draw", os.path.join(REPO, "addon", "viewport", "draw.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _timed(fn):
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", default="1280x720")
    parser.add_argument("--runs", type=int, default=30)
    args = parser.parse_args(argv)
    width, height = map(int, args.size.split("x"))

    import gpu  # noqa: PLC0415
    gpu.init()
    draw = _draw_module()
    rng = np.random.default_rng(1)
    frame = (rng.random((height, width, 4), np.float32) * 4.0).astype(np.float32)
    staging = np.empty_like(frame)
    buffer = gpu.types.Buffer('FLOAT', staging.shape, staging)
    offscreen = gpu.types.GPUOffScreen(width, height, format='RGBA16F')
    drawer = draw.FrameDrawer()
    projection = Matrix.Identity(4)
    projection[0][0], projection[1][1], projection[0][3], projection[1][3] = 2 / width, 2 / height, -1, -1

    def on_screen(update):
        with offscreen.bind():
            with gpu.matrix.push_pop(), gpu.matrix.push_pop_projection():
                gpu.matrix.load_identity()
                gpu.matrix.load_projection_matrix(projection)
                if update:
                    drawer.update(frame)
                drawer.draw(bpy.context.scene, 0, 0, width, height)
            gpu.state.active_framebuffer_get().read_color(0, 0, 1, 1, 4, 0, 'FLOAT')

    steps = {
        "prepare (flip + clamp + NaN check)": lambda: draw.texture_rows(frame, staging),
        "buffer (gpu.types.Buffer over it)": lambda: gpu.types.Buffer('FLOAT', staging.shape, staging),
        "upload RGBA16F": lambda: gpu.types.GPUTexture((width, height), format='RGBA16F', data=buffer),
        "upload RGBA32F": lambda: gpu.types.GPUTexture((width, height), format='RGBA32F', data=buffer),
        "draw (RGBA32F texture, + wait)": lambda: on_screen(update=False),
        "update + draw (+ wait)": lambda: on_screen(update=True),
    }
    drawer.update(frame)
    for fn in steps.values():   # warm-up: shader compilation, first allocations
        fn()
    times = {name: [] for name in steps}
    # Each step runs a block of frames in a row: a texture creation right after other GPU work
    # waits for it (llvmpipe converts RGBA16F asynchronously), which interleaving frame by frame
    # would charge to the wrong step. The blocks take turns, so all see the same machine load.
    for _ in range(ROUNDS):
        for name, fn in steps.items():
            times[name] += [_timed(fn) for _ in range(max(1, args.runs // ROUNDS))]
    print(f"frame {width}x{height} float32 RGBA, median of {args.runs} (ms); "
          f"{gpu.platform.renderer_get()}, {os.cpu_count()} cores")
    for name, values in times.items():
        print(f"  {name:<36} {statistics.median(values) * 1e3:8.2f}")
    drawer.free()
    offscreen.free()
    return 0


if __name__ == "__main__":
    sys.exit(main())
