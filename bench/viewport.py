"""Tessera's Rendered-mode viewport against Workbench's viewport, in one run.

    .venv/bin/python bench/viewport.py [--size 1280x720] [--frames 24] [--rows sphere,suzanne_two_lights,...]
                                       [--out docs/perf]

Every ``sample_blends/*.blend`` and the 1M-triangle sphere of bench/blender_f12.py,
each seen by ``--frames`` views orbiting the scene from its camera (the view
turns 0.5 degrees a frame, as when navigating). Per view, Tessera's time from
the view change to a drawn frame is the add-on's own path: the view's state
from region matrices (addon/viewport/camera.py), ``ViewportSession.request_view``
(the snapshot handed to the worker thread), the worker's render, the upload of
the frame into a GPU texture and its draw into an offscreen of the region's
size (addon/viewport/draw.py), ended by a one-pixel read that waits for the
GPU. Two cases:

- full resolution: one frame of the region's size, no AA (viewport samples 1);
- preview: while the view moves, the coarse frame at 1/2 of the resolution
  (Navigation Pixel Size 2x) is what is shown first.

The peer is Workbench's viewport drawing the same views at the same size
(bench/viewport_workbench.py: ``GPUOffScreen.draw_view3d``, Solid shading, no
overlays, the same one-pixel wait). Both draw through headless llvmpipe.

Also: the cost of moving one object in the 1M-triangle scene (the sync's
re-export, ``ViewportSync.update`` from the depsgraph's updates), and the
memory (RSS) after each of four rounds of 1,000 redraws and 100 resizes (the
verdict is on the slope: what a leak would add every round). Each figure is printed beside
its target with PASS or FAIL; ``--out`` writes ``viewport.md`` and a picture,
``viewport.png``: Tessera's viewport beside Workbench's for the same view.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import types

import numpy as np

BENCH = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(BENCH)
sys.path.insert(0, BENCH)

import viewport_workbench as workbench  # noqa: E402 - sets Blender's user folder before bpy

import bpy  # noqa: E402

import blender_f12  # noqa: E402
import tessera  # noqa: E402

TARGETS = {"full": 30.0, "preview": 60.0, "large": 10.0, "move_ms": 5.0, "memory_mb_per_round": 2.0}
LARGE = 100_000          # triangles above which the 10 fps target applies


def _addon():
    from tessera_addon.session import ensure_registered  # noqa: PLC0415 - after bpy
    ensure_registered()
    from tessera_addon.viewport import camera, session, sync  # noqa: PLC0415
    from tessera_addon.viewport.draw import FrameDrawer  # noqa: PLC0415
    return types.SimpleNamespace(camera=camera, session=session, sync=sync, FrameDrawer=FrameDrawer)


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def load_row(key: str):
    """Open or build a row's scene; (scene, triangles)."""
    if key == "sphere":
        return blender_f12.build_scene("sphere")
    return blender_f12.open_sample(os.path.join(REPO, "sample_blends", key + ".blend"))


class Viewport:
    """One 3D view in Rendered mode, driven as the engine's view_update and view_draw drive it."""

    def __init__(self, addon, gpu, width, height, samples=1, navigation=2):
        self.addon, self.gpu = addon, gpu
        scene = bpy.context.scene
        scene.render.engine = "TESSERA"
        scene.tessera.viewport_samples = samples
        scene.tessera.viewport_navigation = str(navigation)
        self.session = addon.session.ViewportSession()
        self.session.update(bpy.context.evaluated_depsgraph_get())
        self.drawer = addon.FrameDrawer()
        self.resize(width, height)
        self.clock = 1000.0

    def resize(self, width, height):
        if getattr(self, "offscreen", None) is not None:
            self.offscreen.free()
        self.width, self.height = width, height
        self.offscreen = self.gpu.types.GPUOffScreen(width, height)

    def state(self, view, projection):
        region = types.SimpleNamespace(width=self.width, height=self.height)
        data = types.SimpleNamespace(view_matrix=view, window_matrix=projection,
                                     perspective_matrix=projection @ view, view_perspective="PERSP",
                                     is_perspective=projection[3, 3] == 0)
        space = types.SimpleNamespace(use_render_border=False)
        return self.addon.camera.view_state(region, data, space, bpy.context.scene,
                                            bpy.context.evaluated_depsgraph_get(), 1.0)

    def draw(self, frame):
        with self.offscreen.bind():
            region = self.session.region(None)
            if frame is not region.drawn:
                self.drawer.update(frame.color, frame.peak)
                region.drawn = frame
            x, y, w, h = self.addon.session.draw_rect(frame, self._view)
            self.drawer.draw(bpy.context.scene, x, y, w, h)
            self.gpu.state.active_framebuffer_get().read_color(0, 0, 1, 1, 4, 0, "FLOAT")

    def show(self, view, projection, moving: bool):
        """Seconds from the view change to its first drawn frame (the coarse one when moving)."""
        start = time.perf_counter()
        self._view = self.state(view, projection)
        self.clock += 0.016 if moving else 1.0
        self.session.request_view(self._view, now=self.clock)
        frame = self.session.worker.wait(final=not moving, timeout=600)
        if frame is None or frame.generation != self.session.worker.generation:
            raise RuntimeError(f"no frame: {self.session.worker.error()}")
        self.draw(frame)
        return time.perf_counter() - start, frame

    def close(self):
        self.session.close()
        self.drawer.free()
        self.offscreen.free()


def tessera_times(vp, views, moving):
    vp.show(*views[0], moving=False)          # warm-up: the first export and caches
    if moving:
        vp.show(*views[1], moving=True)
    times = []
    for view, projection in views:
        seconds, _frame = vp.show(view, projection, moving)
        times.append(seconds)
    vp.session.worker.wait(timeout=600)
    return times


def move_cost(addon, runs=20):
    """ms of the sync's re-export when one small object moves in the current scene (and Blender's own update)."""
    bpy.ops.mesh.primitive_cube_add(size=0.2, location=(1.5, -1.5, 0.0))
    mover = bpy.context.object
    session = addon.session.ViewportSession()
    session.update(bpy.context.evaluated_depsgraph_get())
    seen = []

    @bpy.app.handlers.persistent
    def handler(_scene, depsgraph):
        session.update(depsgraph)
        seen.append(session.sync.stats)
    bpy.app.handlers.depsgraph_update_post.append(handler)
    blender = []
    try:
        for i in range(runs):
            mover.location.x = 1.5 + 0.01 * (i + 1)
            t = time.perf_counter()
            bpy.context.view_layer.update()
            blender.append(time.perf_counter() - t)
    finally:
        bpy.app.handlers.depsgraph_update_post.remove(handler)
        session.close()
    paths = {s.path for s in seen}
    sync_ms = [s.seconds * 1e3 for s in seen]
    return statistics.median(sync_ms), statistics.median(blender) * 1e3 - statistics.median(sync_ms), paths


def memory_run(addon, gpu, width, height, views, rounds=4):
    """RSS (MB) after each of ``rounds`` rounds of 1,000 redraws and 100 resizes. The
    allocator and the driver move a few tens of MB up and down from round to round;
    memory that leaks adds the same amount every round, so the verdict is on the
    least-squares slope over the rounds."""
    vp = Viewport(addon, gpu, width, height, samples=4)
    rng = np.random.default_rng(1)

    def one_round():
        frame = vp.session.worker.latest()
        for _ in range(1000):
            vp.draw(frame)
        for i in range(100):
            w, h = int(rng.integers(200, width + 1)), int(rng.integers(150, height + 1))
            vp.resize(w, h)
            view, projection = views[i % len(views)]
            projection = projection.copy()
            projection[0, 0] = projection[1, 1] * h / w
            vp.show(view, projection, moving=i % 2 == 0)
        vp.session.worker.wait(timeout=600)
        vp.resize(width, height)
        vp.show(*views[0], moving=False)
        vp.session.worker.wait(timeout=600)

    try:
        for view, projection in views[:4]:
            vp.show(view, projection, moving=False)
        readings = []
        for _ in range(rounds):
            one_round()
            readings.append(rss_mb())
        return readings
    finally:
        vp.close()


def percentile(values, q):
    return float(np.percentile(np.asarray(values), q))


def picture(addon, gpu, width, height, views, path):
    """Tessera's viewport (16 samples, at rest, the Standard view transform) beside Workbench's
    (its 8 samples, colour-managed by Blender) for the same view, as a PNG."""
    view, projection = views[len(views) // 2]
    vp = Viewport(addon, gpu, width, height, samples=16)
    try:
        vp._view = vp.state(view, projection)
        vp.session.request_view(vp._view, now=0.0)
        ours = _display(vp.session.worker.wait(timeout=600).color)
    finally:
        vp.close()
    offscreen = gpu.types.GPUOffScreen(width, height)
    system = bpy.context.preferences.system
    saved, system.viewport_aa = system.viewport_aa, "8"     # Workbench settled too: its default 8 samples
    try:
        view3d, region = workbench.view3d_and_region()
        workbench._use_solid_shading(view3d, bpy.context.scene)
        from mathutils import Matrix  # noqa: PLC0415
        offscreen.draw_view3d(bpy.context.scene, bpy.context.view_layer, view3d, region, Matrix(view.tolist()),
                              Matrix(projection.tolist()), do_color_management=True)
        with offscreen.bind():
            pixels = gpu.state.active_framebuffer_get().read_color(0, 0, width, height, 4, 0, "FLOAT")
        theirs = np.array(pixels.to_list(), np.float32).reshape(height, width, 4)[::-1]
    finally:
        system.viewport_aa = saved
        offscreen.free()
    side = np.concatenate([ours, np.clip(theirs[..., :3], 0, 1)], axis=1)
    import OpenImageIO as oiio  # noqa: PLC0415
    out = oiio.ImageBuf(np.ascontiguousarray((side * 255 + 0.5).astype(np.uint8)))
    out.write(path)


def _display(linear_rgba):
    """Scene-linear premultiplied RGBA to sRGB-encoded RGB (Blender's Standard view transform)."""
    c = np.clip(linear_rgba[..., :3], 0, None)
    return np.clip(np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055), 0, 1)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", default="1280x720")
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--rows", default="", help="comma-separated: sphere and/or sample file names")
    parser.add_argument("--out", default="", help="folder for viewport.md and viewport.png")
    args = parser.parse_args(argv)
    width, height = map(int, args.size.split("x"))
    keys = [os.path.splitext(os.path.basename(p))[0] for p in workbench.SAMPLES] + ["sphere"]
    if args.rows:
        keys = [k for k in keys if k in args.rows.split(",")]
    gpu = workbench._gpu()
    addon = _addon()
    lines = [f"Viewport at {width}x{height}, {args.frames} orbiting views a row; ms from a view change to a "
             "drawn frame (median / 95th percentile); Tessera through the add-on's viewport path, Workbench "
             "through draw_view3d (Solid), both on headless llvmpipe",
             "",
             f"| row | triangles | Tessera full | fps | target | Tessera preview | fps | target | "
             f"Workbench | Tessera / Workbench |",
             "| --- | ---: | ---: | ---: | --- | ---: | ---: | --- | ---: | ---: |"]
    print(lines[0], flush=True)
    verdicts = []
    for key in keys:
        scene, triangles = load_row(key)
        views = workbench.camera_orbit(scene, width, height, args.frames)
        vp = Viewport(addon, gpu, width, height)
        try:
            full = tessera_times(vp, views, moving=False)
            preview = tessera_times(vp, views, moving=True)
        finally:
            vp.close()
        path = None if key == "sphere" else os.path.join(REPO, "sample_blends", key + ".blend")
        build = (lambda: blender_f12.build_scene("sphere")) if key == "sphere" else None
        peer = workbench.workbench_frame_times(path, width, height, views, build=build)
        fps_full, fps_preview = 1 / statistics.median(full), 1 / statistics.median(preview)
        # the targets: >= 30 (full) and >= 60 (preview) up to 100k triangles, >= 10 for 1M
        want_full = TARGETS["large"] if triangles > LARGE else TARGETS["full"]
        want_preview = TARGETS["large"] if triangles > LARGE else TARGETS["preview"]
        ok_full, ok_preview = fps_full >= want_full, fps_preview >= want_preview
        ratio = statistics.median(full) / statistics.median(peer)
        verdicts += [ok_full, ok_preview, ratio < 1]
        row = (f"| {key} | {triangles} | {statistics.median(full) * 1e3:.1f} / {percentile(full, 95) * 1e3:.1f} | "
               f"{fps_full:.0f} | >= {want_full:.0f} {'PASS' if ok_full else 'FAIL'} | "
               f"{statistics.median(preview) * 1e3:.1f} / {percentile(preview, 95) * 1e3:.1f} | {fps_preview:.0f} | "
               f">= {want_preview:.0f} {'PASS' if ok_preview else 'FAIL'} | "
               f"{statistics.median(peer) * 1e3:.1f} / {percentile(peer, 95) * 1e3:.1f} | "
               f"{ratio:.2f} {'PASS' if ratio < 1 else 'FAIL'} |")
        lines.append(row)
        print(row, flush=True)
        if key == "sphere":
            load_row("sphere")
            sync_ms, blender_ms, paths = move_cost(addon)
            ok = sync_ms <= TARGETS["move_ms"] and paths == {"moved"}
            verdicts.append(ok)
            lines += ["", f"Moving one object in the 1M-triangle scene: the sync re-exports in {sync_ms:.2f} ms "
                      f"(median of 20; path {sorted(paths)}), target <= {TARGETS['move_ms']:.0f} ms: "
                      f"{'PASS' if ok else 'FAIL'}; Blender's own depsgraph update besides: {blender_ms:.2f} ms"]
            print(lines[-1], flush=True)
    load_row(keys[0])
    views = workbench.camera_orbit(bpy.context.scene, width, height, args.frames)
    readings = memory_run(addon, gpu, width, height, views)
    slope = float(np.polyfit(np.arange(len(readings)), readings, 1)[0])
    ok = slope <= TARGETS["memory_mb_per_round"]
    verdicts.append(ok)
    lines += ["", f"Memory ({keys[0]}): RSS after each round of 1,000 redraws and 100 resizes: "
              f"{', '.join(f'{r:.0f}' for r in readings)} MB; slope {slope:+.1f} MB a round, "
              f"target <= {TARGETS['memory_mb_per_round']:.0f} MB a round (flat): {'PASS' if ok else 'FAIL'}",
              "", f"{sum(verdicts)} of {len(verdicts)} targets met"]
    print("\n".join(lines[-3:]), flush=True)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "viewport.md"), "w") as f:
            f.write("\n".join(lines) + "\n")
        scene, _ = load_row("suzanne_two_lights" if "suzanne_two_lights" in keys else keys[0])
        views = workbench.camera_orbit(scene, width, height, args.frames)
        picture(addon, gpu, width, height, views, os.path.join(args.out, "viewport.png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
