"""Export benchmark: a 1M-triangle mesh through the add-on's export.export_scene.

    .venv/bin/python bench/export.py [--quads 708] [--runs 7]

Builds a (N x N)-quad grid with a bumpy height field (non-planar quads, so the
quad-split test runs on every face), smooth shaded, with a UV layer, and
exports it twice per run:

* plain    - a Principled material without texture: no UVs are exported,
* textured - its Base Color from an Image Texture: per-corner UVs too.

Prints the median of the runs (after one warm-up run, whose time is shown as
"first") against the 150 ms target, and the median time and share of each
export step (``Export.timings``).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

import bpy
from tessera_addon.export import export_scene   # the checkout's add-on (scripts/setup.sh: pip install -e tools)

TARGET_MS = 150.0


def build_grid(n: int):
    """(n x n) quads, (n+1)^2 vertices, 2 n^2 triangles; built with foreach_set."""
    xs = np.linspace(-4, 4, n + 1, dtype=np.float32)
    x, y = np.meshgrid(xs, xs, indexing="xy")
    z = 0.05 * np.sin(7.3 * x) * np.cos(5.1 * y) + 0.02 * np.sin(31 * x + 17 * y)
    co = np.stack([x, y, z], axis=-1).astype(np.float32).reshape(-1)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="xy")
    v0 = (j * (n + 1) + i).reshape(-1)
    corner_verts = np.stack([v0, v0 + 1, v0 + n + 2, v0 + n + 1], axis=-1).astype(np.int32).reshape(-1)
    nq = n * n
    me = bpy.data.meshes.new("bench_grid")
    me.vertices.add((n + 1) ** 2)
    me.vertices.foreach_set("co", co)
    me.loops.add(4 * nq)
    me.loops.foreach_set("vertex_index", corner_verts)
    me.polygons.add(nq)
    me.polygons.foreach_set("loop_start", np.arange(0, 4 * nq, 4, dtype=np.int32))
    me.update()
    uv = me.uv_layers.new(name="UVMap")
    corner_uv = np.stack([(co[0::3][corner_verts] + 4) / 8, (co[1::3][corner_verts] + 4) / 8], axis=-1)
    me.attributes[uv.name].data.foreach_set("vector", corner_uv.astype(np.float32).reshape(-1))
    me.shade_smooth()
    return me


def build_scene(n: int):
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    t = time.perf_counter()
    me = build_grid(n)
    obj = bpy.data.objects.new("grid", me)
    scene.collection.objects.link(obj)
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    cam.location = (0, -9, 6)
    cam.rotation_euler = (0.98, 0, 0)
    scene.collection.objects.link(cam)
    scene.camera = cam
    light = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    scene.collection.objects.link(light)
    mat = bpy.data.materials.new("grid")
    obj.data.materials.append(mat)
    print(f"built {len(me.polygons)} quads, {len(me.vertices)} vertices in {time.perf_counter() - t:.2f} s")
    return scene, obj, mat


def set_textured(mat, on: bool):
    tree = mat.node_tree
    bsdf = tree.nodes["Principled BSDF"]
    tex = tree.nodes.get("bench image")
    if tex is None:
        tex = tree.nodes.new("ShaderNodeTexImage")
        tex.name = "bench image"
        tex.image = bpy.data.images.new("bench", 256, 256)
    for link in list(bsdf.inputs["Base Color"].links):
        tree.links.remove(link)
    if on:
        tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])


def measure(runs: int):
    dg = bpy.context.evaluated_depsgraph_get()
    t = time.perf_counter()
    first = export_scene(dg)
    first_ms = (time.perf_counter() - t) * 1e3
    totals, steps = [], {}
    for _ in range(runs):
        e = export_scene(dg)
        totals.append(e.seconds * 1e3)
        for k, v in e.timings.items():
            steps.setdefault(k, []).append(v * 1e3)
    return first, first_ms, totals, steps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quads", type=int, default=708, help="grid size N (2 N^2 triangles; 708 -> 1.0M)")
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args(argv)
    scene, obj, mat = build_scene(args.quads)
    print(f"bpy {bpy.app.version_string}, numpy {np.__version__}, {os.cpu_count()} cores, "
          f"median of {args.runs} runs after one warm-up")
    rows = []
    for label, textured in (("plain", False), ("textured", True)):
        set_textured(mat, textured)
        first, first_ms, totals, steps = measure(args.runs)
        tris = sum(len(m.triangles) for m in first.scene.meshes)
        med = statistics.median(totals)
        verdict = "ok" if med <= TARGET_MS else "OVER"
        print(f"\n{label}: {tris} triangles, uvs {'yes' if first.scene.meshes[0].uvs is not None else 'no'}: "
              f"median {med:.1f} ms (min {min(totals):.1f}, max {max(totals):.1f}, first {first_ms:.1f}) "
              f"vs target {TARGET_MS:.0f} ms: {verdict}")
        for k, v in sorted(steps.items(), key=lambda kv: -statistics.median(kv[1])):
            m = statistics.median(v)
            print(f"  {k:32s} {m:7.1f} ms  {100 * m / med:5.1f} %")
        rows.append((label, med))
    return 0 if all(m <= TARGET_MS for _, m in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
