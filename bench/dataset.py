"""Data-set frames: start-up to the first file, time per frame and peak memory, for Tessera's
``render_frames`` (all passes, and passes-only) against Cycles (1 sample, the same passes) and
Workbench (F12, its Depth), each in a process of its own.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/dataset.py [--runs 3] [--frames 4]
        [--rows sphere,room] [--peers cycles,workbench]

Rows: ``sphere``, a 1M-triangle sphere turning over ``--frames`` frames, and ``room``,
``sample_blends/camera_in_room.blend`` (a textured floor, two point lights), both at
1920x1080 with AA off. Each measurement is a fresh child process started here:

- start-up: from just before the child is started to the moment its first frame's
  files are all in place (the child stamps time.time() after the write; the same clock);
  Python, bpy and the add-on's import, the file's opening and the first render are in it;
- per frame: the median over the frames after the first (wall clock, in the child);
- peak memory: the child's peak RSS (resource.getrusage, RUSAGE_SELF);
- core ms, kernel ms (Tessera): the median core render (tessera.render's report total) and
  its raster+shade stage, where passes-only saves its work (the rest is export and writes).

Tessera writes per frame the multilayer EXR (zip, as Blender's; ``tessera-exr-none``:
uncompressed), the .npz and the JSON sidecar with depth, distance, normal, normal_camera,
uv, object_index, material_index, instance, alpha, vector and cryptomatte (object and
material, 6 levels); ``tessera-passes-only`` the same
with scene.tessera.passes_only (no light, texture or vertex colour, no image read).
Cycles renders 1 sample (no denoising, the adaptive sampler off) with Depth, Normal, UV,
Vector, Object and Material Index and both Cryptomatte layers on, and Workbench with Depth on; both write a multilayer EXR per frame
through ``render(write_still=True)``. Figures are medians over ``--runs`` children per
engine, the engines interleaved so that all see the same load.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SIZE = (1920, 1080)
PASSES = "depth,distance,normal,normal_camera,uv,object_index,material_index,instance,alpha,vector,cryptomatte"
ROOM = os.path.join(REPO, "sample_blends", "camera_in_room.blend")


def build_sphere(path: str, frames: int) -> None:
    """blender_f12's 1M-triangle sphere (uv_sphere 1000 x 500), turning about z over the frames."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import bpy  # noqa: PLC0415
    from blender_f12 import build_scene  # noqa: PLC0415 - the same scene as the F12 benchmark

    scene, _ = build_scene("sphere")
    obj = scene.objects["Sphere"]
    obj.data.uv_layers.new(name="UVMap")
    obj.pass_index, obj.data.materials[0].pass_index = 3, 5
    for f in range(1, frames + 1):
        obj.rotation_euler = (0.0, 0.0, 0.05 * f)
        obj.keyframe_insert("rotation_euler", frame=f)
    scene.frame_start, scene.frame_end = 1, frames
    bpy.ops.wm.save_as_mainfile(filepath=path, compress=False)


# ------------------------------------------------------------------ the child

def child(engine: str, blend: str, frames: int, out: str, stamps: str) -> None:
    """One measured process: render ``frames`` frames, stamp each file's time, peak RSS last."""
    import resource  # noqa: PLC0415

    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="tessera-bench-user-"))
    record = {"written": []}
    if engine.startswith("tessera"):
        import bpy  # noqa: PLC0415, F401 - imported first, as the peers do
        from tessera_tools.render_frames import render_frames  # noqa: PLC0415
        settings = {"width": SIZE[0], "height": SIZE[1], "aa": "NONE",
                    "passes_only": engine == "tessera-passes-only",
                    "exr_compression": "none" if engine == "tessera-exr-none" else "zip"}
        record["ready"] = time.time()
        done = render_frames(blend, range(1, frames + 1), os.path.join(out, "frame_####.exr"), PASSES, settings,
                             log=lambda _text: record["written"].append(time.time()))
        # core's own time per frame and that of its kernel stage, from the render reports
        record["core_ms"] = statistics.median(f.report.total_seconds * 1e3 for f in done[1:] or done)
        record["kernel_ms"] = statistics.median(f.report.seconds("raster+shade") * 1e3 for f in done[1:] or done)
    else:
        import bpy  # noqa: PLC0415
        record["ready"] = time.time()
        bpy.ops.wm.open_mainfile(filepath=blend, load_ui=False)
        scene = bpy.context.scene
        r = scene.render
        r.resolution_x, r.resolution_y, r.resolution_percentage = *SIZE, 100
        layer = bpy.context.view_layer
        layer.use_pass_z = True
        if engine == "cycles":
            r.engine = "CYCLES"
            scene.cycles.samples, scene.cycles.use_adaptive_sampling, scene.cycles.use_denoising = 1, False, False
            scene.cycles.device = "CPU"
            layer.use_pass_normal = layer.use_pass_uv = layer.use_pass_vector = True
            layer.use_pass_object_index = layer.use_pass_material_index = True
            layer.use_pass_cryptomatte_object = layer.use_pass_cryptomatte_material = True
        else:
            r.engine = "BLENDER_WORKBENCH"
            scene.display.render_aa = "OFF"
        settings = r.image_settings
        if hasattr(settings, "media_type"):
            settings.media_type = "MULTI_LAYER_IMAGE"
        settings.file_format, settings.color_depth = "OPEN_EXR_MULTILAYER", "32"
        r.use_file_extension = False
        for f in range(1, frames + 1):
            scene.frame_set(f)
            r.filepath = os.path.join(out, f"frame_{f:04d}.exr")
            bpy.ops.render.render(write_still=True)
            record["written"].append(time.time())
    record["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    with open(stamps, "w") as f:
        json.dump(record, f)


# ------------------------------------------------------------------ the parent

def measure(engine: str, blend: str, frames: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="tessera-bench-dataset-") as tmp:
        stamps = os.path.join(tmp, "stamps.json")
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
        start = time.time()
        done = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", engine, blend, str(frames),
                               tmp, stamps], capture_output=True, text=True, env=env)
        if done.returncode != 0 or not os.path.isfile(stamps):
            raise RuntimeError(f"{engine} on {blend}: exit {done.returncode}\n{done.stderr[-3000:]}")
        with open(stamps) as f:
            record = json.load(f)
    written = record["written"]
    steps = [b - a for a, b in zip(written, written[1:])]
    return {"startup": written[0] - start, "import": record["ready"] - start,
            "per_frame": statistics.median(steps) if steps else float("nan"), "peak": record["peak_rss_mib"],
            "core_ms": record.get("core_ms", float("nan")), "kernel_ms": record.get("kernel_ms", float("nan"))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--frames", type=int, default=4)
    parser.add_argument("--rows", default="sphere,room")
    parser.add_argument("--peers", default="cycles,workbench")
    parser.add_argument("--child", nargs=5, metavar=("ENGINE", "BLEND", "FRAMES", "OUT", "STAMPS"))
    parser.add_argument("--build-sphere", nargs=2, metavar=("PATH", "FRAMES"))
    args = parser.parse_args(argv)
    if args.child:
        engine, blend, frames, out, stamps = args.child
        child(engine, blend, int(frames), out, stamps)
        return 0
    if args.build_sphere:
        build_sphere(args.build_sphere[0], int(args.build_sphere[1]))
        return 0
    engines = ["tessera", "tessera-passes-only", "tessera-exr-none"] + [p for p in args.peers.split(",") if p]
    with tempfile.TemporaryDirectory(prefix="tessera-bench-scenes-") as scenes:
        blends = {}
        for row in args.rows.split(","):
            if row == "sphere":
                blends[row] = os.path.join(scenes, "sphere.blend")
                subprocess.run([sys.executable, os.path.abspath(__file__), "--build-sphere", blends[row],
                                str(args.frames)], check=True, capture_output=True)
            elif row == "room":
                blends[row] = ROOM
            else:
                parser.error(f"unknown row {row!r}: sphere, room")
        print(f"{SIZE[0]}x{SIZE[1]}, AA off, {args.frames} frames a process, medians of {args.runs} processes; "
              f"Tessera passes {PASSES}")
        for row, blend in blends.items():
            results = {e: [] for e in engines}
            for _ in range(args.runs):
                for engine in engines:        # interleaved: every engine sees the same load
                    results[engine].append(measure(engine, blend, args.frames))
            keys = ("startup", "import", "per_frame", "peak", "core_ms", "kernel_ms")
            med = {e: {k: statistics.median(r[k] for r in rs) for k in keys} for e, rs in results.items()}
            base = med["tessera"]
            print(f"\n{row}: {'engine':<20} {'start-up s':>10} {'(bpy import)':>12} {'per frame s':>11} "
                  f"{'peak MiB':>9} {'core ms':>8} {'kernel ms':>9}   ratios to Tessera (start-up, per frame, peak)")
            for engine, m in med.items():
                ratios = ", ".join(f"{m[k] / base[k]:.2f}" for k in ("startup", "per_frame", "peak"))
                print(f"{row}: {engine:<20} {m['startup']:10.2f} {m['import']:12.2f} {m['per_frame']:11.3f} "
                      f"{m['peak']:9.0f} {m['core_ms']:8.0f} {m['kernel_ms']:9.0f}   {ratios}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
