"""What leaving out unused stages saves: each scene rendered with
skip_unused=True (the default) and skip_unused=False (every stage runs), in
the same process, median of several runs.

    .venv/bin/python bench/leave_out.py [--runs 7] [--size 1280x720]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import tessera
from tessera.shapes import checker, grid_plane, uv_sphere


def diffuse_spheres(size):
    """Many diffuse spheres (k_s = 0) under three lights: the specular term is left out."""
    p, t, _ = uv_sphere(48, 24, 0.45)
    meshes = []
    for i in range(5):
        for j in range(3):
            m = np.eye(4)
            m[:3, 3] = (i - 2, 0, j - 1)
            meshes.append(tessera.Mesh(p, t, name=f"sphere{i}{j}", matrix=m))
    lights = [tessera.PointLight((3, -4, 3), 30), tessera.PointLight((-3, -3, 2), 20), tessera.SunLight((0.2, 0.5, -1))]
    cam = tessera.Camera(tessera.look_at((0, -5, 0.5), (0, 0, 0)), tessera.perspective(0.9, size[0] / size[1], 0.1, 50))
    return tessera.Scene(meshes, [tessera.Material("matte", kd=(0.7, 0.6, 0.5))], lights, cam, ambient=(0.05,) * 3)


def bilinear_floor(size):
    """A textured floor filtered bilinearly: no UV derivatives are computed."""
    p, t, uv = grid_plane(40, 4, uv_repeat=20)
    tex = tessera.Texture.from_array(checker(512, 16), colorspace="linear")
    cam = tessera.Camera(tessera.look_at((0, -8, 2), (0, 0, 0)), tessera.perspective(0.9, size[0] / size[1], 0.1, 100))
    mat = tessera.Material("floor", kd=tex, filter="BILINEAR")
    return tessera.Scene([tessera.Mesh(p, t, uvs=uv)], [mat], [tessera.PointLight((0, 0, 4), 40)], cam)


def time_render(scene, settings, runs):
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        frame = tessera.render(scene, settings)
        times.append(time.perf_counter() - start)
    return statistics.median(times), frame


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--size", default="1280x720")
    args = parser.parse_args(argv)
    size = tuple(int(x) for x in args.size.split("x"))
    print(f"leave-out benchmark, {size[0]}x{size[1]}, median of {args.runs} runs")
    print(f"{'scene':<18} {'left out':<46} {'skip (ms)':>10} {'all (ms)':>10} {'saving':>8}  same image")
    for name, build in (("diffuse spheres", diffuse_spheres), ("bilinear floor", bilinear_floor)):
        scene = build(size)
        skip_t, skip_f = time_render(scene, tessera.RenderSettings(*size), args.runs)
        all_t, all_f = time_render(scene, tessera.RenderSettings(*size, skip_unused=False), args.runs)
        left_out = ", ".join(s.name for s in skip_f.report.stages if not s.ran and not s.name.endswith("pass"))
        same = np.array_equal(skip_f.color, all_f.color)
        print(f"{name:<18} {left_out:<46} {skip_t * 1e3:10.1f} {all_t * 1e3:10.1f} {1 - skip_t / all_t:8.1%}  {same}")


if __name__ == "__main__":
    main()
