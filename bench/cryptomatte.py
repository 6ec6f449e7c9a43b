"""What Cryptomatte costs: 15 spheres (547k triangles at --rings 96) on a floor, each its own
object and material, rendered without passes and with both Cryptomatte types, in one process,
median of several runs; then the ranking alone (CryptomatteSamples.layers) and the EXR write.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/cryptomatte.py [--runs 7] [--size 1920x1080] [--samples 8]
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import timeit

import numpy as np

import tessera
from tessera.shapes import grid_plane, uv_sphere


def spheres(size, rings):
    p, t, _ = uv_sphere(2 * rings, rings, 0.45)
    meshes, materials = [], []
    for i in range(5):
        for j in range(3):
            m = np.eye(4)
            m[:3, 3] = (i - 2, j * 0.6, j * 0.8 - 0.8)
            materials.append(tessera.Material(f"paint{i}{j}", kd=(0.2 + 0.15 * i, 0.5, 0.3 + 0.2 * j)))
            meshes.append(tessera.Mesh(p, t, name=f"sphere{i}{j}", matrix=m,
                                       material_indices=np.full(len(t), len(materials) - 1, np.int32)))
    fp, ft, _ = grid_plane(20, 8)
    floor = np.eye(4)
    floor[2, 3] = -1.3
    materials.append(tessera.Material("floor"))
    meshes.append(tessera.Mesh(fp, ft, name="floor", matrix=floor,
                               material_indices=np.full(len(ft), len(materials) - 1, np.int32)))
    cam = tessera.Camera(tessera.look_at((0, -5, 0.8), (0, 0, -0.2)),
                         tessera.perspective(0.9, size[0] / size[1], 0.1, 50))
    return tessera.Scene(meshes, materials, [tessera.PointLight((3, -4, 3), 30)], cam, ambient=(0.05,) * 3)


def median_time(fn, runs):
    """(median seconds of ``runs`` calls, the last call's result)."""
    out = []
    seconds = timeit.repeat(lambda: out.append(fn()), number=1, repeat=runs)
    return statistics.median(seconds), out[-1]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--size", default="1920x1080")
    parser.add_argument("--samples", type=int, default=8)
    parser.add_argument("--rings", type=int, default=96)
    args = parser.parse_args(argv)
    size = tuple(int(x) for x in args.size.split("x"))
    scene = spheres(size, args.rings)
    tris = sum(len(m.triangles) for m in scene.meshes)
    base = dict(width=size[0], height=size[1], aa="MSAA", aa_samples=args.samples)
    off = tessera.RenderSettings(**base)
    on = tessera.RenderSettings(**base, passes=("cryptomatte_object", "cryptomatte_material"))
    print(f"Cryptomatte cost, {size[0]}x{size[1]}, MSAA {args.samples}, {tris} triangles, median of {args.runs}")
    tessera.render(scene, on)   # warm: the workspace's buffers, the pool
    t_off, _ = median_time(lambda: tessera.render(scene, off), args.runs)
    t_on, frame = median_time(lambda: tessera.render(scene, on), args.runs)

    def rank():
        frame.cryptomatte.__dict__.pop("_layers", None)
        return frame.cryptomatte.layers()
    t_rank, layers = median_time(rank, args.runs)
    edge = np.mean(~(frame.cryptomatte.triangles == frame.cryptomatte.triangles[..., :1]).all(axis=2))
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "c.exr")
        t_exr, _ = median_time(lambda: tessera.post.write_image(path, frame, passes=True), max(1, args.runs // 2))
    print(f"render, no passes:                 {t_off * 1e3:8.1f} ms")
    print(f"render + per-sample triangles:     {t_on * 1e3:8.1f} ms  (+{(t_on - t_off) * 1e3:.1f} ms)")
    print(f"ranking both types (6 levels):     {t_rank * 1e3:8.1f} ms  ({edge:.1%} of pixels see two triangles)")
    print(f"EXR with both types (12 channels): {t_exr * 1e3:8.1f} ms  (ranking included)")
    print(f"per-sample buffer: {frame.cryptomatte.triangles.nbytes / 2**20:.1f} MiB; "
          f"names: {len(layers['CryptoObject'].names)} objects, {len(layers['CryptoMaterial'].names)} materials")


if __name__ == "__main__":
    main()
