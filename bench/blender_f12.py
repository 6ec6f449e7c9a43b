"""Blender's side of F12: ``bpy.ops.render.render()`` with TESSERA and with
BLENDER_WORKBENCH in one process, and where Tessera's time goes.

    .venv/bin/python bench/blender_f12.py [--runs 5] [--rows sphere,fill,sun_spot,...] [--out docs/perf/blender.md]

Rows: the 1M-triangle sphere and a fill-bound plane (10k triangles filling the
view), both built in bpy, and every ``sample_blends/*.blend``; each rendered at
1920x1080 (100 %) with AA off and with AA 8:

- AA off: Tessera ``aa = 'NONE'`` (one sample a pixel, at its centre);
  Workbench ``render_aa = 'OFF'`` (one sample a pixel, no FXAA).
- AA 8: Tessera ``aa = 'MSAA'``, 8 samples (coverage and depth at 8 sample
  positions, shaded once per pixel and triangle, box-resolved); Workbench
  ``render_aa = '8'`` (the whole scene drawn 8 times with sub-pixel jitter and
  accumulated through its ~2 px filter, so its cost grows with the count).

Everything else is the scene's own (the built scenes: the add-on's defaults and
Workbench's default studio lighting; the sample files: as saved, Workbench Flat
/ Texture). Each row renders once per engine first (not counted: GPU set-up,
Tessera's xatlas unwrap of a mesh without UVs, caches), then ``--runs`` times,
the two engines interleaved so that both see the same machine load; times are
medians (perf_counter, wall clock: Blender's render is what users wait for).

The target: Tessera / Workbench <= 1/3 for every row, on
``render()`` with no file written. Blender's own image write, the same for every
engine, is measured apart, as ``Image.save_render`` of the Render Result to a
PNG right after a render (what ``render(write_still=True)`` adds), and shown
apart.

Tessera's split comes from the engine's own record (``addon/timings.py``, on
the same perf_counter clock): Blender before the engine (render set-up, the
render depsgraph's build and evaluation), the memory budget check, the export
(``addon/export``), the core render (``tessera.render``), the result write
(``addon/result.py``), the engine's other Python (reports), and Blender after
the engine (result merge and freeing).
"""
from __future__ import annotations

import argparse
import contextlib
import glob
import io
import os
import platform
import statistics
import sys
import tempfile
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="tessera-bench-user-"))

import bpy  # noqa: E402
from mathutils import Matrix  # noqa: E402

import tessera  # noqa: E402
from tessera.shapes import grid_plane, uv_sphere  # noqa: E402

SIZE = (1920, 1080)
TARGET_RATIO = 1 / 3
AA_MODES = (0, 8)
ENGINES = ("TESSERA", "BLENDER_WORKBENCH")
SAMPLES = sorted(glob.glob(os.path.join(REPO, "sample_blends", "*.blend")))
BUILT = {"sphere": "1M-triangle sphere", "fill": "fill-bound plane (10k triangles)"}
# The engine's phases and what surrounds them, in the order they run
SPLIT = ("Blender before", "memory budget", "mesh evaluation", "export", "core render", "result write",
         "engine other", "Blender after")
# CPU seconds of the engine's thread: the add-on's own work, steady on a loaded machine
CPU = ("export", "result write")


# ------------------------------------------------------------------ scenes

def _mesh_object(scene, name, positions, triangles, smooth):
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(positions))
    me.vertices.foreach_set("co", np.asarray(positions, np.float32).ravel())
    me.loops.add(3 * len(triangles))
    me.loops.foreach_set("vertex_index", np.asarray(triangles, np.int32).ravel())
    me.polygons.add(len(triangles))
    me.polygons.foreach_set("loop_start", np.arange(0, 3 * len(triangles), 3, dtype=np.int32))
    me.update()
    if smooth:
        me.shade_smooth()
    obj = bpy.data.objects.new(name, me)
    scene.collection.objects.link(obj)
    return obj


def _material(obj, color):
    mat = bpy.data.materials.new(obj.name)
    if bpy.app.version < (5, 0, 0):
        mat.use_nodes = True
    mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (*color, 1.0)
    mat.diffuse_color = (*color, 1.0)
    obj.data.materials.append(mat)


def _camera(scene, eye, target, up, fov_y):
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.sensor_fit = "VERTICAL"
    cam.data.angle_y = fov_y
    cam.data.clip_start, cam.data.clip_end = 0.1, 100.0
    cam.matrix_world = Matrix(np.linalg.inv(tessera.look_at(eye, target, up)).tolist())
    scene.collection.objects.link(cam)
    scene.camera = cam


def _point_light(scene, location, watts):
    light = bpy.data.objects.new("Light", bpy.data.lights.new("Light", "POINT"))
    light.data.energy = watts
    light.location = location
    scene.collection.objects.link(light)


def build_scene(key: str):
    """The scene of a built row in a fresh, empty file; its triangle count."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    if key == "sphere":     # 4 * 500^2 triangles seen from 3.4 m: mesh-bound
        p, t, _ = uv_sphere(1000, 500)
        obj = _mesh_object(scene, "Sphere", p, t, smooth=True)
        _material(obj, (0.8, 0.3, 0.2))
        _camera(scene, (0.0, -3.2, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.8)
        _point_light(scene, (2.0, -3.0, 3.0), 1000.0)
    else:                   # a 71 x 71-quad plane filling the whole view: fill-bound
        p, t, _ = grid_plane(3.6, 71)
        obj = _mesh_object(scene, "Wall", p, t, smooth=False)
        _material(obj, (0.6, 0.65, 0.7))
        _camera(scene, (0.0, 0.0, 2.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 0.8)
        _point_light(scene, (0.4, 0.3, 1.2), 120.0)
    world = bpy.data.worlds.new("World")
    world.color = (0.05, 0.05, 0.05)
    scene.world = world
    return scene, len(t)


def open_sample(path: str):
    from tessera_addon.session import open_blend  # noqa: PLC0415 - after bpy and the add-on
    scene = open_blend(path)
    dg = bpy.context.evaluated_depsgraph_get()
    triangles = 0
    for inst in dg.object_instances:
        if inst.object.type == "MESH" and inst.show_self:
            me = inst.object.data
            me.calc_loop_triangles()
            triangles += len(me.loop_triangles)
    return scene, triangles


# ------------------------------------------------------------------ measuring

def configure(scene, engine: str, aa: int):
    scene.render.engine = engine
    scene.render.resolution_x, scene.render.resolution_y = SIZE
    scene.render.resolution_percentage = 100
    if engine == "TESSERA":
        scene.tessera.aa = "MSAA" if aa else "NONE"
        if aa:
            scene.tessera.aa_samples = aa
    else:
        scene.display.render_aa = str(aa) if aa else "OFF"


def render_once(scene, engine: str, aa: int, image_path: str) -> dict:
    """One ``render()``: its time, the engine's split (Tessera) and Blender's image write after it."""
    from tessera_addon import timings  # noqa: PLC0415
    from tessera_addon.export import EVALUATION_STEP  # noqa: PLC0415

    configure(scene, engine, aa)
    with contextlib.redirect_stdout(io.StringIO()):   # the engine prints its render report
        start = time.perf_counter()
        bpy.ops.render.render()
        end = time.perf_counter()
        image = scene.render.image_settings   # the same file for every engine and scene
        image.file_format, image.color_mode, image.color_depth, image.compression = "PNG", "RGBA", "8", 15
        bpy.data.images["Render Result"].save_render(image_path, scene=scene)
        saved = time.perf_counter()
    run = {"total": end - start, "image write": saved - end}
    if engine == "TESSERA":
        records = timings.last_render()
        if not records or not all(r.completed for r in records):
            raise RuntimeError(f"Tessera's render did not complete ({records})")
        split = dict.fromkeys(SPLIT, 0.0)
        before = start
        for r in records:   # one record per view layer; Blender's work in between is "before" the next
            split["Blender before"] += r.started - before
            for name, seconds in r.phases.items():
                split[name] += seconds
            evaluation = r.export_steps.get(EVALUATION_STEP, 0.0)   # Blender's, inside the export
            split["mesh evaluation"] += evaluation
            split["export"] -= evaluation
            split["engine other"] += r.seconds - sum(r.phases.values())
            for name in CPU:
                split[f"{name} CPU"] = split.get(f"{name} CPU", 0.0) + r.phases_cpu.get(name, 0.0)
            split["core CPU"] = split.get("core CPU", 0.0) + sum(   # its worker threads' raster and shade
                r.core_counters.get(k, 0.0) for k in ("raster_cpu_ms", "shade_cpu_ms")) / 1e3
            before = r.finished
        split["Blender after"] = end - before
        run.update(split)
    return run


def load() -> float:
    with open("/proc/loadavg") as f:
        return float(f.read().split()[0])


def measure_row(scene, runs: int, image_dir: str, log, engines=ENGINES) -> list:
    out = []
    for aa in AA_MODES:
        load_before = load()
        png = {e: os.path.join(image_dir, f"{e.lower()}_{aa}.png") for e in engines}
        first = {e: render_once(scene, e, aa, png[e])["total"] for e in engines}
        times = {e: [] for e in engines}
        for _ in range(runs):
            for e in engines:
                times[e].append(render_once(scene, e, aa, png[e]))
        med = {e: {k: statistics.median(r[k] for r in times[e]) for k in times[e][0]} for e in engines}
        nan = {"total": float("nan"), "image write": float("nan")}
        first.setdefault("BLENDER_WORKBENCH", float("nan"))
        row = dict(aa=aa, tessera=med["TESSERA"], workbench=med.get("BLENDER_WORKBENCH", nan), first=first,
                   runs=runs, load=(load_before, load()))
        row["ratio"] = row["tessera"]["total"] / row["workbench"]["total"]
        out.append(row)
        log(format_row(row))
    return out


# ------------------------------------------------------------------ output

def aa_label(aa: int) -> str:
    return "off" if aa == 0 else f"{aa}"


def verdict(ratio: float) -> str:
    if ratio != ratio:   # Workbench left out
        return "n/a"
    return "PASS" if ratio <= TARGET_RATIO else "FAIL"


def format_row(row) -> str:
    t, w = row["tessera"], row["workbench"]
    split = ", ".join(f"{k} {t[k] * 1e3:.0f}" for k in SPLIT + tuple(f"{k} CPU" for k in CPU + ("core",)))
    return (f"  AA {aa_label(row['aa'])}: Tessera {t['total'] * 1e3:.0f} ms, Workbench {w['total'] * 1e3:.0f} ms, "
            f"ratio {row['ratio']:.3f} (target <= 1/3: {verdict(row['ratio'])}); Tessera's split (ms): {split}; "
            f"image write {t['image write'] * 1e3:.0f} / {w['image write'] * 1e3:.0f} ms; first renders "
            f"{row['first']['TESSERA'] * 1e3:.0f} / {row['first']['BLENDER_WORKBENCH'] * 1e3:.0f} ms; "
            f"load {row['load'][0]:.2f} -> {row['load'][1]:.2f}")


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    with contextlib.suppress(OSError), open("/proc/cpuinfo") as f:
        cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    try:
        import gpu  # noqa: PLC0415
        renderer = gpu.platform.renderer_get()
    except Exception:  # noqa: BLE001 - informational only
        renderer = "unknown"
    return (f"Blender {bpy.app.version_string}, {cpu}, {os.cpu_count()} cores, Workbench on {renderer}, "
            f"NumPy {np.__version__}")


def markdown(results: list, runs: int, info: str) -> str:
    ms = lambda s: f"{s * 1e3:.0f}"  # noqa: E731
    md = ["# `bpy.ops.render.render()`: Tessera against Workbench", "",
          f"`.venv/bin/python bench/blender_f12.py --out docs/perf/blender.md` ({info}). Every row at "
          f"{SIZE[0]}x{SIZE[1]}, `render()` with no file written, wall-clock medians of {runs} runs after one "
          "warm-up render per engine, the engines interleaved. AA off: Tessera `NONE` against Workbench `OFF` "
          "(one sample a pixel each). AA 8: Tessera MSAA 8 (8 coverage and depth samples, shaded once per pixel "
          "and triangle) against Workbench's 8 render samples (the scene drawn 8 times, jittered, accumulated). "
          "Target: Tessera / Workbench <= 1/3.", "",
          "| scene | triangles | AA | Tessera ms | Workbench ms | ratio | target | |",
          "| --- | ---: | --- | ---: | ---: | ---: | --- | --- |"]
    for res in results:
        for row in res["rows"]:
            md.append(f"| {res['label']} | {res['triangles']:,} | {aa_label(row['aa'])} "
                      f"| {ms(row['tessera']['total'])} | {ms(row['workbench']['total'])} | {row['ratio']:.3f} "
                      f"| <= 0.333 | {verdict(row['ratio'])} |")
    md += ["", "## Where Tessera's render goes (ms, medians)", "",
           "Blender before: render set-up and the render depsgraph's build and evaluation, until the engine is "
           "called; the engine's phases from its own record (`addon/timings.py`); mesh evaluation: Blender's "
           "modifier evaluation that it defers until the export first asks for a mesh (a last Subdivision "
           "Surface, with GPU subdivision on), Blender's work though inside the export; export: the rest of "
           "`addon/export`; engine other: its reports and prints; Blender after: the result merge and freeing, "
           "until `render()` returns. Export and result write CPU: CPU time of the engine's thread in those "
           "phases (they run there alone; the export's includes Blender's mesh evaluation on that thread), the "
           "steady figure on a loaded machine; core CPU: the core's raster and shade CPU time summed over its "
           "threads (its report's raster_cpu_ms + shade_cpu_ms).", "",
           "| scene | AA | " + " | ".join(SPLIT) + " | total | " + " | ".join(f"{k} CPU" for k in CPU)
           + " | core CPU |",
           "| --- | --- |" + " ---: |" * (len(SPLIT) + 2 + len(CPU))]
    for res in results:
        for row in res["rows"]:
            t = row["tessera"]
            md.append(f"| {res['label']} | {aa_label(row['aa'])} | " + " | ".join(ms(t[k]) for k in SPLIT)
                      + f" | {ms(t['total'])} | " + " | ".join(ms(t[f"{k} CPU"]) for k in CPU + ("core",)) + " |")
    md += ["", "## Blender's image write, apart (ms, medians)", "",
           "`Image.save_render` of the Render Result to an 8-bit RGBA PNG right after the render: what "
           "`render(write_still=True)` adds, Blender's work and the same for every engine.", "",
           "| scene | AA | after Tessera | after Workbench |", "| --- | --- | ---: | ---: |"]
    for res in results:
        for row in res["rows"]:
            md.append(f"| {res['label']} | {aa_label(row['aa'])} | {ms(row['tessera']['image write'])} "
                      f"| {ms(row['workbench']['image write'])} |")
    md += ["", "First renders (not counted; ms, Tessera / Workbench): " + "; ".join(
        f"{res['label']} AA {aa_label(row['aa'])} {ms(row['first']['TESSERA'])} / "
        f"{ms(row['first']['BLENDER_WORKBENCH'])}" for res in results for row in res["rows"]) + ".", ""]
    return "\n".join(md)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="timed renders per engine and AA setting (median)")
    keys = list(BUILT) + [os.path.splitext(os.path.basename(p))[0] for p in SAMPLES]
    ap.add_argument("--rows", default=",".join(keys), help=f"comma-separated, of {', '.join(keys)}")
    ap.add_argument("--tessera-only", action="store_true",
                    help="leave Workbench out (Tessera's split alone, e.g. before and after a change); no ratios")
    ap.add_argument("--out", help="write the results as markdown to this file (e.g. docs/perf/blender.md)")
    args = ap.parse_args(argv)
    rows = [k.strip() for k in args.rows.split(",") if k.strip()]
    unknown = sorted(set(rows) - set(keys))
    if unknown:
        ap.error(f"unknown rows {unknown}: expected some of {keys}")
    if args.runs < 1:
        ap.error("--runs must be at least 1")
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    from tessera_addon.session import ensure_registered  # noqa: PLC0415 - the checkout's add-on
    ensure_registered()
    results = []
    with tempfile.TemporaryDirectory(prefix="tessera-f12-") as images:
        for key in rows:
            if key in BUILT:
                scene, triangles = build_scene(key)
                label = BUILT[key]
            else:
                scene, triangles = open_sample(os.path.join(REPO, "sample_blends", key + ".blend"))
                label = key + ".blend"
            print(f"{label}: {triangles:,} triangles")
            results.append(dict(key=key, label=label, triangles=triangles,
                                rows=measure_row(scene, args.runs, images, print,
                                                 ("TESSERA",) if args.tessera_only else ENGINES)))
    info = machine()   # after the renders: Blender's GPU module answers once Workbench has drawn
    print(info)
    failed = [(r["label"], row["aa"]) for r in results for row in r["rows"] if verdict(row["ratio"]) == "FAIL"]
    if args.tessera_only:
        print("\nWorkbench left out (--tessera-only): no ratios")
    else:
        print(f"\n{sum(len(r['rows']) for r in results) - len(failed)} of {sum(len(r['rows']) for r in results)} rows "
              f"within Tessera / Workbench <= 1/3" + (f"; FAIL: {failed}" if failed else ""))
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as f:
            f.write(markdown(results, args.runs, info))
        print(f"wrote {args.out}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
