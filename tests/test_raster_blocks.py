"""The block rasterizer (core/kernels/raster_blocks.c) against the per-sample
path: bit-identical coverage, depth and colour.

The build is chosen once when the kernels load (TESSERA_RASTER=scalar: the
per-sample 64-bit path; TESSERA_SIMD=0: the block rasterizer's portable
build; otherwise its AVX2 build where the CPU has AVX2), so every build runs
in its own child process: this file run as a script renders the scenes below
and prints one digest per frame; the fuzz and stability suites run under
raster_digest_plugin, which digests every frame they render.

The scenes aim at what the block path decides differently: triangles exactly
on tile (64 px), coarse block (16 px) and fine block (4 and 8 px) edges and
on pixel corners (the top-left rule's ties), shared edges, duplicated faces
(the strict '>' keeps the first), slivers, sub-pixel and 16-pixel boxes (the
scalar path's side of SCALAR_BOX_PIXELS), edges longer than 1024 px (the
scalar path for the whole triangle) and up to the guard band, MSAA 1 to 16,
odd frame sizes, render regions starting off the tile grid."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import tessera  # noqa: E402
from tessera import Camera, Material, Mesh, PointLight, RenderSettings, Scene, look_at, perspective  # noqa: E402
from tessera.limits import SUBPIXEL_ONE  # noqa: E402
from tessera.samples import sample_offsets  # noqa: E402
from tessera.shapes import uv_sphere  # noqa: E402

from helpers import flat_mesh, pixel_camera  # noqa: E402
from raster_digest_plugin import frame_digest  # noqa: E402

BUILDS = {"scalar": {"TESSERA_RASTER": "scalar"},
          "avx2": {"TESSERA_RASTER": "blocks"},
          "baseline": {"TESSERA_RASTER": "blocks", "TESSERA_SIMD": "0"}}
PASSES = ("depth", "coverage", "cryptomatte_object")   # the last: every sample's visible triangle
SAMPLES = (1, 2, 4, 8, 16)


def _settings(W, H, samples, **kw):
    return RenderSettings(W, H, aa="MSAA" if samples > 1 else "NONE", aa_samples=samples if samples > 1 else 4,
                          passes=PASSES, **kw)


def _flat_scene(tris_xy, W, H, z=None):
    """Screen-space triangles (pixels, y up) under an orthographic pixel camera; z per vertex when given."""
    mesh = flat_mesh(tris_xy)
    if z is not None:
        pos = mesh.positions.copy()
        pos[:, 2] = np.asarray(z, np.float32).reshape(-1)
        mesh = Mesh(pos, mesh.triangles, name="tris")
    return Scene([mesh], [Material("white", kd=(0.8, 0.7, 0.6))], [PointLight((W / 2, H / 2, 50.0), 3000.0)],
                 pixel_camera(W, H))


def _grid(W, H, step, offset=(0.0, 0.0)):
    """Quads of `step` pixels covering the frame and a margin, split along alternating diagonals."""
    xs = np.arange(-step, W + 2 * step, step) + offset[0]
    ys = np.arange(-step, H + 2 * step, step) + offset[1]
    tris = []
    for i in range(len(xs) - 1):
        for j in range(len(ys) - 1):
            a, b, c, d = (xs[i], ys[j]), (xs[i + 1], ys[j]), (xs[i + 1], ys[j + 1]), (xs[i], ys[j + 1])
            tris += [[a, b, c], [a, c, d]] if (i + j) % 2 else [[a, b, d], [b, c, d]]
    return np.array(tris)


def _sphere_scene(W, H, rings):
    p, t, _ = uv_sphere(2 * rings, rings)
    cam = Camera(look_at((0.3, -2.6, 0.8), (0, 0, 0), (0, 0, 1)), perspective(np.radians(40), W / H, 0.1, 10))
    return Scene([Mesh(p, t, name="sphere")], [Material("m", kd=(0.7, 0.6, 0.5), ks=(0.3, 0.3, 0.3), shininess=20)],
                 [PointLight((2, -3, 3), 30.0)], cam)


def scenes():
    """(name, scene, settings) of every case the child renders."""
    rng = np.random.default_rng(12)
    for S in SAMPLES:
        for W, H in ((97, 61), (130, 67)):
            yield f"sphere 40 rings {W}x{H} S{S}", _sphere_scene(W, H, 40), _settings(W, H, S)
        yield f"sphere 6 rings S{S}", _sphere_scene(150, 90, 6), _settings(150, 90, S, threads=2)
        W, H = 131, 77
        # edges through pixel corners, through the first sample of every pixel (ties for the
        # top-left rule), and anywhere
        on_sample = tuple(float(v) for v in sample_offsets(S)[0] / SUBPIXEL_ONE)
        for step, offset in ((16, (0, 0)), (8, (0, 0)), (4, (0, 0)), (64, (0, 0)), (16, on_sample), (8, on_sample),
                             (27, (0.5, 0.25)), (13, (3, 5))):
            tris = _grid(W, H, step, offset)
            z = rng.uniform(-5, -2, (len(tris), 1)).repeat(3, 1)
            yield f"grid {step} {offset} S{S}", _flat_scene(tris, W, H, z), _settings(W, H, S)
        # the same grid twice (duplicated faces: the first submitted keeps each sample)
        tris = _grid(W, H, 16)
        yield f"duplicated grid S{S}", _flat_scene(np.concatenate([tris, tris[::-1]]), W, H), _settings(W, H, S)
        # random triangles of every size from sub-pixel to 200 px, overlapping, tilted in depth
        n = 300
        centre = rng.uniform(-20, 150, (n, 1, 2))
        size = 10.0 ** rng.uniform(-1.5, 2.3, (n, 1, 1))
        tris = centre + rng.normal(size=(n, 3, 2)) * size
        z = rng.uniform(-9, -1, (n, 3))
        yield f"soup S{S}", _flat_scene(tris, W, H, z), _settings(W, H, S)
        # vertices on pixel corners and sample positions (multiples of 1/16 px)
        tris = np.round(rng.uniform(-10, 140, (n, 3, 2)) * 16) / 16
        yield f"snapped soup S{S}", _flat_scene(tris, W, H, z), _settings(W, H, S)
        # slivers: a fan of 1e-4 px and 0.5-3 px wide triangles 110 px long
        gaps = np.where(np.arange(300) % 2 == 0, 1e-4, rng.uniform(0.5, 3.0, 300))
        rim_y = -40.0 + np.concatenate([[0.0], np.cumsum(gaps)])
        rim_y = rim_y[rim_y < 64 + 40]
        rim = np.stack([np.full_like(rim_y, 90.0), rim_y], axis=1)
        fan = np.stack([np.broadcast_to([-20.0, 30.0], (len(rim) - 1, 2)), rim[:-1], rim[1:]], axis=1)
        yield f"slivers S{S}", _flat_scene(fan, 64, 64), _settings(64, 64, S)
        # huge: a quad 1e7 px out (clipped), a band 8e6 px long, a triangle with 3000 px edges in the guard band
        big = 1e7
        quad = [[(-big, -big), (big, -big), (big, big)], [(-big, -big), (big, big), (-big, big)]]
        yield f"huge quad S{S}", _flat_scene(quad, 70, 50), _settings(70, 50, S)
        big = 4e6
        band = [[(-big, -big + 1.25), (big, big - 0.75), (big, big + 1.25)],
                [(-big, -big + 1.25), (big, big + 1.25), (-big, -big + 3.25)]]
        yield f"huge band S{S}", _flat_scene(band, 70, 50), _settings(70, 50, S)
        guard = [[(-1500.0, -900.0), (1700.0, 40.0), (30.0, 2100.0)], [(-3.0, 2.0), (1030.0, 60.0), (20.0, 61.0)]]
        yield f"long edges S{S}", _flat_scene(guard, 150, 100, [[-3, -2, -4], [-1, -5, -2]]), _settings(150, 100, S)
        # render regions starting off the tile and block grids
        for region in ((5, 3, 90, 60), (17, 33, 18, 34), (63, 0, 131, 77)):
            yield (f"region {region} S{S}", _sphere_scene(W, H, 30),
                   _settings(W, H, S, region=region))


def child():
    out = {"build": tessera._kernels.raster_build(), "frames": []}
    for name, scene, settings in scenes():
        frame = tessera.render(scene, settings)
        out["frames"].append([name, frame_digest(frame), frame.report.counters["samples_written"]])
    print(json.dumps(out))


def _run(env, args, **kw):
    return subprocess.run([sys.executable, *args], env={**os.environ, **env}, capture_output=True, text=True,
                          cwd=os.path.dirname(HERE), **kw)


def _builds():
    """The builds this machine runs: AVX2's only where the CPU has it (the child says which it ran)."""
    names = ["scalar", "baseline"]
    probe = _run(BUILDS["avx2"], ["-c", "import tessera; print(tessera._kernels.raster_build())"], check=True)
    if probe.stdout.strip() == "avx2":
        names.append("avx2")
    return names


def test_each_build_is_chosen_as_asked():
    got = {name: _run(env, ["-c", "import tessera; print(tessera._kernels.raster_build())"], check=True).stdout.strip()
           for name, env in BUILDS.items()}
    assert got["scalar"] == "scalar" and got["baseline"] == "baseline"
    assert got["avx2"] in ("avx2", "baseline")
    bad = _run({"TESSERA_RASTER": "fast"}, ["-c", "import tessera"])
    assert bad.returncode != 0 and "TESSERA_RASTER must be 'scalar'" in bad.stderr


def test_block_builds_render_the_scalar_paths_buffers():
    runs = {}
    for name in _builds():
        run = _run(BUILDS[name], [__file__, "--child"], check=True)
        runs[name] = json.loads(run.stdout.strip().splitlines()[-1])
        assert runs[name]["build"] == name
    reference = runs.pop("scalar")["frames"]
    assert len(reference) == 105
    for name, run in runs.items():
        assert len(run["frames"]) == len(reference)
        differ = [want[0] for want, got in zip(reference, run["frames"]) if want != got]
        assert not differ, f"{name}: {len(differ)} frames differ from the scalar path's: {differ[:10]}"


@pytest.mark.slow
def test_fuzz_and_stability_suites_render_the_same_frames_in_every_build(tmp_path):
    digests = {}
    for name in _builds():
        path = tmp_path / f"{name}.txt"
        run = _run({**BUILDS[name], "TESSERA_RASTER_DIGESTS": str(path), "PYTHONPATH": HERE},
                   ["-m", "pytest", "-q", "-p", "raster_digest_plugin", "-p", "no:cacheprovider",
                    os.path.join(HERE, "test_fuzz.py"), os.path.join(HERE, "test_stability.py")])
        assert run.returncode == 0, run.stdout[-3000:]
        digests[name] = path.read_text().splitlines()
    reference = digests.pop("scalar")
    assert len(reference) > 1000
    for name, lines in digests.items():
        assert len(lines) == len(reference)
        differ = [i for i, (a, b) in enumerate(zip(reference, lines)) if a != b]
        assert not differ, f"{name}: frames {differ[:10]} (of {len(reference)}) differ from the scalar path's"


if __name__ == "__main__" and "--child" in sys.argv:
    child()
