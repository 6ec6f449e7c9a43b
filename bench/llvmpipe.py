"""Tessera against Mesa's llvmpipe (through moderngl), on the same work, in one run, with the speed targets.

    .venv/bin/python bench/llvmpipe.py [--quick] [--out docs/perf] [--runs N] [--only KEY[,KEY]]

Every scenario is rendered by Tessera's core (``tessera.render``) and by
llvmpipe (``moderngl.create_standalone_context(backend='egl')``) from the same
arrays: the same positions and triangles (GL draws them indexed, one draw per
mesh; Tessera gets the per-vertex normals and UVs as per-corner arrays, so it
averages nothing), the same materials (textures with Tessera's own mip
levels), point lights, camera (Tessera's ``Camera.projection @ Camera.view``
is the GL MVP: Tessera's clip space is OpenGL's), resolution, MSAA count,
background and Blinn-Phong formula

    L = k_a I_a + sum over lights [ k_d (I/r^2) max(0, n.l) + k_s (I/r^2) max(0, n.h)^p ]

evaluated per pixel in GLSL with the interpolated, renormalized world-space
normal, v = normalize(eye - P), 1/r^2 clamped as Tessera does
(LIGHT_MIN_DISTANCE), two-sided lighting and no culling, into an RGBA32F
target (linear float on both sides). MSAA on the GL side is a multisampled
RGBA32F renderbuffer resolved with ``ctx.copy_framebuffer``.

GL conventions matched to Tessera's:
- GL renders the image upside down (the MVP's y row negated, front faces
  clockwise, gl_FrontFacing read accordingly), so GL's bottom row is the
  image's top row and the read-back needs no flip. This also mirrors
  llvmpipe's 4x sample pattern into the one Tessera uses (D3D/Vulkan
  standard positions in image space): without the flip, (b) agrees to
  57 dB instead of 69 dB.
- Textures: Tessera's mip pyramid (``Texture.levels``, row 0 = v = 0, as in
  GL) uploaded level by level into a GL_RGBA32F texture, LINEAR_MIPMAP_LINEAR
  / LINEAR, REPEAT. The anisotropic row sets ``texture.anisotropy`` to
  Tessera's MAX_ANISOTROPY (or GL_MAX_TEXTURE_MAX_ANISOTROPY if lower) and
  Tessera's texture_filter to ANISOTROPIC; Mesa 22's llvmpipe filters that as
  an elliptical weighted average over the footprint, Tessera with up to
  MAX_ANISOTROPY trilinear probes along its major axis, so the PSNR check
  there compares two different filters.
- Both shade once per pixel and triangle: GL at the pixel centre (no sample
  shading), Tessera at the centroid of the triangle's samples (the pixel
  centre when it covers all of them).

Timing, median of the runs after one warm-up, Tessera and GL interleaved so
that both see the same machine load: Tessera's whole ``tessera.render`` call
from arrays in memory (the Scene built once); llvmpipe's clear + draws
(+ MSAA resolve) + ``ctx.finish()`` + the float32 read-back (shown apart).
Two threads against two: Tessera threads=0 (all cores) and llvmpipe's
default (all cores). One thread against one: Tessera threads=1 against
llvmpipe with LP_NUM_THREADS=1, which Mesa reads when the process's EGL
screen is created, so that side runs in a child process driven over a pipe
(llvmpipe_bench/gl_child.py); the four variants take turns frame by frame.

PSNR is over the display-encoded image (sRGB, RGB, [0, 1], peak 1); 35 dB or
more means both did the same work. The floor of (b) and (c), in cycles per
pixel and per triangle, follows the model in llvmpipe_bench/floor.py.

Also: scaling in triangles (10k -> 4M at 1080p) and pixels (640x360 ->
3840x2160 at 1M triangles) with least-squares log-log exponents, and Tessera's
peak RSS in a child process at 3840x2160 with 4x MSAA.
``bpy.ops.render.render()`` against Workbench (the Blender side of F12) has
moved out of this benchmark to bench/blender_f12.py.

``--only e,ea`` measures only the target rows of those keys (a, b, c1, c4, d,
e, ea, s, g1, g4): no scaling, thread, memory or floor sections, no --out.

``--out DIR`` writes DIR/results.md and DIR/scaling.png, and rewrites the
llvmpipe section of docs/perf/README.md, the current figures (between its
perf:begin / perf:end markers), from the same results; llvmpipe_bench/readme.py
redoes that alone.

The parts: llvmpipe_bench/scenes.py (the cases), gl.py and gl_child.py (the
llvmpipe side), measure.py, memory.py, floor.py, targets.py, report.py.
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ENTRY = os.path.abspath(__file__)

import tessera  # noqa: E402
from llvmpipe_bench import targets  # noqa: E402
from llvmpipe_bench.floor import Machine, floor_of  # noqa: E402
from llvmpipe_bench.gl import GL  # noqa: E402
from llvmpipe_bench.gl_child import GLChild, serve  # noqa: E402
from llvmpipe_bench.measure import fit_exponent, local_exponents, measure, measure_threads  # noqa: E402
from llvmpipe_bench.memory import measure_memory, memory_child  # noqa: E402
from llvmpipe_bench.report import HEADER, format_result, format_threads, machine_line, readme_section, \
    write_outputs  # noqa: E402
from llvmpipe_bench.scenes import W1080, donut_case, fill_case, sphere_case, textured_case  # noqa: E402

TARGET_EXPONENT = 1.0
# Others' CPU (in cores) above which a measurement is flagged as taken on a busy machine
BUSY_CORES = 0.25


def machine_info() -> dict:
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            text = f.read()
        cpu = next((line.split(":", 1)[1].strip() for line in text.splitlines() if line.startswith("model name")),
                   cpu)
        avx2 = "avx2" in text
    except OSError:
        avx2 = None
    so = tessera._kernels.__file__
    try:
        head = subprocess.run(["git", "-C", REPO, "log", "-1", "--format=%h %cd", "--date=format:%Y-%m-%d %H:%M"],
                              capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", REPO, "status", "--porcelain", "--", "core"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        head = f"{head}{', core/ modified' if dirty else ''}"
    except (OSError, subprocess.SubprocessError):
        head = "unknown"
    build = f"kernels built {time.strftime('%Y-%m-%d %H:%M', time.localtime(os.path.getmtime(so)))}, repo at {head}"
    return dict(cpu=cpu, cores=os.cpu_count(), avx2=avx2, python=platform.python_version(),
                numpy=np.__version__, tessera=tessera.__version__, build=build)


def warm_up(gl) -> None:
    """A throw-away 1M-triangle case, rendered twice by each and freed, so that (a), the first case
    measured, does not run on a heap and page cache no render has touched yet."""
    warm = sphere_case(key="warm-up", label="warm-up", rings=500)
    gs = gl.prepare(warm)
    for _ in range(2):
        tessera.render(warm.scene, warm.settings())
        gs.render()
    gs.release()


def scenarios(quick: bool, gl) -> list:
    """(key, builder) of the target rows, in the order they are measured (builders called lazily)."""
    d_rings = 707 if quick else 1000
    cases = [("a", lambda: sphere_case(key="a", label="(a) sphere 1M, no AA", rings=500)),
             ("b", lambda: sphere_case(key="b", label="(b) sphere 1M, MSAA 4", rings=500, samples=4)),
             ("c1", lambda: fill_case(key="c1", label="(c) fill 10k, no AA", samples=1)),
             ("c4", lambda: fill_case(key="c4", label="(c) fill 10k, MSAA 4", samples=4)),
             ("d", lambda: sphere_case(key="d", label=f"(d) sphere {'2M' if quick else '4M'}, no AA", rings=d_rings)),
             ("e", lambda: textured_case(key="e", label="(e) trilinear checker floor, no AA"))]
    if gl.max_anisotropy > 1.0:
        cases.append(("ea", lambda: textured_case(key="ea", label=f"(e) anisotropic {gl.anisotropy:g}x floor, no AA",
                                                  texture_filter="ANISOTROPIC")))
    cases += [("s", lambda: sphere_case(key="s", label="9.8k-triangle sphere, no AA", rings=50)),
              ("g1", lambda: donut_case(key="g1", label="(g) donut 51k, no AA")),
              ("g4", lambda: donut_case(key="g4", label="(g) donut 51k, MSAA 4", samples=4))]
    return cases


def scaling(by_key, gl, runs, quick):
    """(triangle series, pixel series, exponents), reusing the target rows' spheres where they coincide."""
    reuse = {50: by_key["s"], 500: by_key["a"], by_key["d"].case.spec[1]["rings"]: by_key["d"]}
    tri_rings = (50, 250, 500, 707) if quick else (50, 100, 250, 500, 707, 1000)
    tri_series = [reuse[rings] if rings in reuse else
                  measure(sphere_case(key="f", label=f"(f) sphere {4 * rings * (rings - 1):,}", rings=rings), gl,
                          runs, fmt=format_result) for rings in tri_rings]
    sizes = ((640, 360), (1920, 1080), (3840, 2160)) if quick else \
        ((640, 360), (1280, 720), (1920, 1080), (2560, 1440), (3840, 2160))
    px_series = [by_key["a"] if size == W1080 else
                 measure(sphere_case(key="f", label=f"(f) sphere 1M at {size[0]}x{size[1]}", rings=500, size=size),
                         gl, runs, fmt=format_result) for size in sizes]
    tri_x = [r.case.triangles for r in tri_series]
    px_x = [r.case.width * r.case.height for r in px_series]
    exps = dict(tri_tessera=fit_exponent(tri_x, [r.tessera_ms for r in tri_series]),
                tri_gl=fit_exponent(tri_x, [r.gl_ms for r in tri_series]),
                px_tessera=fit_exponent(px_x, [r.tessera_ms for r in px_series]),
                px_gl=fit_exponent(px_x, [r.gl_ms for r in px_series]))
    for name, series, xs in (("triangles", tri_series, tri_x), ("pixels", px_series, px_x)):
        key = "tri" if name == "triangles" else "px"
        print(f"  exponent of time against {name}: Tessera {exps[key + '_tessera']:.2f}  target <= "
              f"{TARGET_EXPONENT} {targets.verdict(exps[key + '_tessera'] <= TARGET_EXPONENT)}; "
              f"llvmpipe {exps[key + '_gl']:.2f}")
        for who, attr in (("Tessera", "tessera_ms"), ("llvmpipe", "gl_ms")):
            slopes = local_exponents(xs, [getattr(r, attr) for r in series])
            exps[f"local_{name}_{who}"] = slopes
            print(f"  local exponents against {name}, {who}: " + ", ".join(f"{v:.2f}" for v in slopes))
    return tri_series, px_series, exps


def busy_note(measured: list, threads: list) -> str:
    busy = [x for x in measured + threads if x.others > BUSY_CORES]
    if not busy:
        return ""
    return (f"Other processes took more than {BUSY_CORES} cores during {len(busy)} of "
            f"{len(measured) + len(threads)} measurements (up to {max(x.others for x in busy):.2f} cores): those "
            "times are pessimistic, and a second thread's gain cannot show while another process holds a core.")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer sizes and runs: a check in a few minutes")
    parser.add_argument("--out", help="write OUT/results.md and OUT/scaling.png and update the figures' llvmpipe section")
    parser.add_argument("--readme", default=os.path.join(REPO, "docs", "perf", "README.md"),
                        help="the page whose llvmpipe section --out rewrites (default: the checkout's docs/perf/README.md)")
    parser.add_argument("--runs", type=int, help="timed runs per measurement (default 5, --quick 3)")
    parser.add_argument("--only", metavar="KEY[,KEY]",
                        help="measure only these target rows (keys: " + ", ".join(targets.ROW_ORDER) + "); "
                             "the scaling, thread, memory and floor sections are left out")
    parser.add_argument("--memory-child", metavar="NPZ", help=argparse.SUPPRESS)
    parser.add_argument("--gl-server", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.memory_child:
        return memory_child(args.memory_child)
    if args.gl_server:
        return serve()
    only = set(args.only.split(",")) if args.only else None
    if only is not None:
        unknown = only - set(targets.ROW_ORDER)
        if unknown:
            parser.error(f"--only: unknown keys {sorted(unknown)} (known: {', '.join(targets.ROW_ORDER)})")
        if args.out:
            parser.error("--only measures part of the targets: it cannot write --out")

    t_start = time.perf_counter()
    quick = args.quick
    runs = args.runs or (3 if quick else 5)
    info = machine_info()
    info["load_start"] = os.getloadavg()
    info["runs"] = runs
    info["machine"] = machine = Machine.measure()
    gl = GL()
    info.update(gl_renderer=gl.renderer, gl_version=gl.version, moderngl=gl.moderngl_version)
    print(f"Tessera {tessera.__version__} ({info['build']}) against {gl.renderer} ({gl.version}), "
          f"moderngl {gl.moderngl_version}")
    print(machine_line(info) + "; load average " + " ".join(f"{x:.2f}" for x in info["load_start"])
          + f"; LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS', 'unset (all cores)')}, {gl.threads} llvmpipe "
          "threads")
    aniso_note = ""
    if gl.max_anisotropy > 1.0:
        print(f"GL_MAX_TEXTURE_MAX_ANISOTROPY = {gl.max_anisotropy:g}: the anisotropic row gives both "
              f"{gl.anisotropy:g}x (Tessera's MAX_ANISOTROPY is {tessera.limits.MAX_ANISOTROPY})")
    else:
        aniso_note = (f"{gl.renderer} offers no anisotropic filtering (GL_MAX_TEXTURE_MAX_ANISOTROPY = "
                      f"{gl.max_anisotropy:g}): no anisotropic row")
        print(aniso_note)
    if gl.threads != 2:
        print(f"note: this process's llvmpipe runs {gl.threads} threads, not 2: the rows marked two against two "
              "are not")
    print(f"medians of {runs} runs after a warm-up, Tessera and llvmpipe interleaved; times in ms; "
          "llvmpipe includes the read-back (shown apart); PSNR in dB on sRGB\n")
    print(HEADER)
    warm_up(gl)
    results = [measure(make(), gl, runs, fmt=format_result) for key, make in scenarios(quick, gl)
               if only is None or key in only]
    by_key = {r.case.key: r for r in results}
    if "ea" in by_key:
        aniso_note = (f"llvmpipe's GL_MAX_TEXTURE_MAX_ANISOTROPY is {gl.max_anisotropy:g}; the row gives both "
                      f"{gl.anisotropy:g}x (Mesa filters with an elliptical weighted average, Tessera with "
                      f"trilinear probes along the major axis: PSNR {by_key['ea'].psnr:.1f} dB between them).")

    if only is not None:
        gl.release()
        rows = [r for r in targets.target_rows(by_key, {}, [], aniso_note) if r.ok is not None]
        print("\ntargets, the rows of --only")
        print(targets.format_text(rows))
        print(f"  {targets.summary(rows)}; whole run {time.perf_counter() - t_start:.0f} s")
        return None

    print("\n(f) scaling")
    tri_series, px_series, exps = scaling(by_key, gl, runs, quick)

    print("\none thread against one (llvmpipe LP_NUM_THREADS=1 in a child), two against two, interleaved")
    child = GLChild(ENTRY, threads=1)
    thread_keys = ("c1", "c4", "g1", "g4") if quick else ("a", "c1", "c4", "g1", "g4")
    threads = []
    try:
        for key in thread_keys:
            threads.append(measure_threads(by_key[key].case, gl, child, runs))
            print(format_threads(threads[-1]))
    finally:
        child.close()
    gl.release()

    print("\nmemory")
    memory = measure_memory(ENTRY)

    floors = [floor_of(by_key[k], machine, os.cpu_count() or 1) for k in ("b", "c1", "c4")]
    print("\nthe floor (model: bench/llvmpipe_bench/floor.py)")
    for f in floors:
        print(f"  {f.line()}  target >= 30 % {targets.verdict(f.ok)}")
    rows = targets.target_rows(by_key, {th.case.key: th for th in threads}, floors, aniso_note)
    print("\ntargets")
    print(targets.format_text(rows))
    print(f"  {targets.summary(rows)}")
    info["busy_note"] = busy_note(results + [r for r in tri_series + px_series if r not in results], threads)
    if info["busy_note"]:
        print("\nnote: " + info["busy_note"])
    info["load_end"] = os.getloadavg()
    elapsed = time.perf_counter() - t_start
    print(f"\nload average at the end " + " ".join(f"{x:.2f}" for x in info["load_end"]) +
          f"; whole run {elapsed:.0f} s")
    if args.out:
        section = readme_section(info, rows, threads, aniso_note, elapsed, quick, os.path.relpath(args.out, REPO))
        write_outputs(args.out, info, section, results, tri_series, px_series, exps, threads, floors, memory,
                      args.readme)
        print(f"wrote {os.path.join(args.out, 'results.md')}, {os.path.join(args.out, 'scaling.png')} and the "
              f"performance section of {args.readme}")


if __name__ == "__main__":
    main()
