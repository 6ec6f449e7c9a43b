"""What the vector pass costs on top of a frame (core/motion.py), on CPU time.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/vector_pass.py [--size 1920x1080] [--runs 7]

Scenes: a UV sphere of about 1M triangles filling the frame (most pixels on their own small
triangle: the per-triangle tables are as many as the pixels), and a plane of 2 triangles
(every pixel on one of two triangles: the per-pixel work alone). Each moves (matrix and
deformed positions at the previous frame, a matrix at the next) under a moving camera.
Reported: the median CPU time of the frame with passes=("depth",) and with
("depth", "vector"), and of the "vector pass" stage alone, with its share of the frame.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import tessera
from tessera.shapes import uv_sphere


def scenes(width, height):
    camera = tessera.Camera(tessera.look_at((0, -3.2, 0.4), (0, 0, 0)), tessera.perspective(0.9, width / height,
                                                                                             0.1, 100))
    previous = tessera.Camera(tessera.look_at((0.05, -3.25, 0.42), (0.01, 0, 0)), camera.projection)
    following = tessera.Camera(tessera.look_at((-0.04, -3.15, 0.38), (0, 0.01, 0)), camera.projection)
    p, t, _ = uv_sphere(1000, 500, 1.3)
    p = p.astype(np.float32)
    shift = np.eye(4)
    shift[0, 3] = 0.02
    sphere = tessera.Mesh(p, t, name="sphere",
                          previous=tessera.MeshPose(shift, p * np.float32(1.01)), next=tessera.MeshPose(shift))
    s = 5.0
    quad = tessera.Mesh(np.array([(-s, 0, -s), (s, 0, -s), (s, 0, s), (-s, 0, s)], np.float32),
                        np.array([(0, 1, 2), (0, 2, 3)], np.int32), name="plane",
                        previous=tessera.MeshPose(shift), next=tessera.MeshPose(shift))
    material = [tessera.Material("m")]
    return {f"sphere {len(t)} triangles": tessera.Scene([sphere], material, [], camera, previous_camera=previous,
                                                        next_camera=following),
            "plane 2 triangles": tessera.Scene([quad], material, [], camera, previous_camera=previous,
                                               next_camera=following)}


def cpu_seconds(scene, settings):
    start = time.process_time()
    frame = tessera.render(scene, settings)
    return time.process_time() - start, frame


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", default="1920x1080")
    parser.add_argument("--runs", type=int, default=7)
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))
    for name, scene in scenes(width, height).items():
        base = tessera.RenderSettings(width, height, lighting="UNLIT", passes=("depth",), threads=1)
        with_vector = tessera.RenderSettings(width, height, lighting="UNLIT", passes=("depth", "vector"), threads=1)
        plain, vector, stage = [], [], []
        for _ in range(args.runs):      # alternating, so that the machine's load falls on both alike
            plain.append(cpu_seconds(scene, base)[0])
            seconds, frame = cpu_seconds(scene, with_vector)
            vector.append(seconds)
            stage.append(frame.report.seconds("vector pass"))
        covered = int(np.isfinite(frame.depth).sum())
        print(f"{name}, {width}x{height}, {covered} covered pixels, 1 thread: frame {statistics.median(plain) * 1e3:.0f}"
              f" ms CPU, with vector {statistics.median(vector) * 1e3:.0f} ms; vector pass stage "
              f"{statistics.median(stage) * 1e3:.0f} ms ({statistics.median(stage) * 1e9 / max(covered, 1):.0f} ns "
              f"per covered pixel)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
