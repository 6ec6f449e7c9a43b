"""What the benchmark prints and writes: scenario lines, results.md with the README's section, the plot."""
from __future__ import annotations

import os
import time
from typing import Optional

from . import floor as floor_model
from . import readme, scenes, targets
from .floor import LANES, VECTOR_OPS_PER_CYCLE
from .measure import STAGES
from .targets import PSNR_MIN, TARGET_RATIO, verdict

HEADER = (f"{'scenario':<38} {'tris':>9} {'size':>9} {'AA':>3} {'Tessera':>9} {'llvmpipe':>9} {'(read)':>7} "
          f"{'ratio':>6} {'target':>13} {'PSNR':>6}  | {'transf':>6} {'clip':>6} {'setup':>6} {'bin':>6} "
          f"{'r+shade':>7} {'other':>6}  load (others)")


def _ms(v: Optional[float], width: int = 0) -> str:
    """A stage's median ms, or '-' for a stage that was left out (skipped) in every run."""
    return f"{'-':>{width}}" if v is None else f"{v:{width}.0f}"


def _target(key: str, ratio) -> str:
    target = TARGET_RATIO.get(key)
    return "-" if target is None else f"<={target} {verdict(targets.ratio_ok(ratio, target))}"


def format_result(r) -> str:
    c = r.case
    q = f"{r.psnr:6.1f}" + ("!" if r.psnr < PSNR_MIN else "")
    st = " ".join(_ms(r.stages_ms[s], 7 if s == "raster+shade" else 6) for s in STAGES)
    return (f"{c.label:<38} {c.triangles:>9} {c.width:>4}x{c.height:<4} {c.samples:>3} {r.tessera_ms:9.1f} "
            f"{r.gl_ms:9.1f} {r.gl_read_ms:7.1f} {r.ratio:6.3f} {_target(c.key, r.ratio):>13} {q}  | {st} "
            f"{r.other_ms:6.0f}  {r.load[0]:.2f}->{r.load[1]:.2f} ({r.others:.2f})")


def format_threads(th) -> str:
    return (f"  {th.case.label}: 1 vs 1 thread: Tessera {th.tessera_ms[1]:.1f} ms, llvmpipe {th.gl_ms[1]:.1f} ms "
            f"(child's CPU/wall {th.gl_child_cpu:.2f}), ratio {th.ratio(1):.3f} {_target(th.case.key, th.ratio(1))}, "
            f"PSNR {th.psnr_one:.1f}; 2 vs 2: {th.tessera_ms[2]:.1f} / {th.gl_ms[2]:.1f} ms, ratio "
            f"{th.ratio(2):.3f}; second thread: Tessera {th.speedup('tessera'):.2f}x, llvmpipe "
            f"{th.speedup('llvmpipe'):.2f}x  [load {th.load[0]:.2f}->{th.load[1]:.2f}, others {th.others:.2f}]")


def machine_line(info: dict) -> str:
    m = info["machine"]
    return (f"{info['cpu']}, {info['cores']} cores at {m.clock_hz / 1e9:.2f} GHz (/proc/cpuinfo), AVX2 "
            f"{info['avx2']}, store bandwidth {m.bandwidth / 1e9:.1f} GB/s (NumPy fill, all cores)")


def readme_section(info, rows, threads, aniso_note, elapsed, quick, out_dir) -> str:
    """The README's performance section, markers included."""
    cmd = f".venv/bin/python bench/llvmpipe.py{' --quick' if quick else ''} --out {out_dir}"
    lines = [readme.BEGIN,
             f"`{cmd}` ({elapsed:.0f} s, {time.strftime('%Y-%m-%d %H:%M')}; {machine_line(info)}; load average "
             f"{info['load_start'][0]:.2f} at the start, {info['load_end'][0]:.2f} at the end; {info['gl_renderer']}, "
             f"{info['gl_version']}; Tessera {info['build']}) renders each scene with Tessera's core and with "
             "llvmpipe through moderngl from the same arrays (mesh, camera, Blinn-Phong in GLSL, textures with "
             f"Tessera's own mip levels, resolution, MSAA count). Medians of {info['runs']} runs after a warm-up, "
             "the two interleaved; two threads on each side unless the row says one; llvmpipe's time includes "
             "the float32 read-back. PSNR of the sRGB-encoded images. The whole tables, stage times and "
             f"scaling: `{out_dir}/results.md`.", "",
             targets.format_markdown(rows), "",
             f"{targets.summary(rows)}.", ""]
    lines.append(f"- (g): a {2 * scenes.DONUT_SEGMENTS * scenes.DONUT_SIDES:,}-triangle torus with a 1024x512 "
                 f"texture on a {2 * scenes.FLOOR_DIVISIONS ** 2}-triangle textured floor, two point lights, "
                 f"covering {100 * scenes.DONUT_COVERAGE[0]:.0f}-{100 * scenes.DONUT_COVERAGE[1]:.0f} % of the "
                 "frame (tests/test_bench_targets.py checks both).")
    if aniso_note:
        lines.append(f"- Anisotropic filtering: {aniso_note} Its target is (e)'s.")
    for th in threads:
        lines.append(f"- {th.case.label}: the second thread gives Tessera {th.speedup('tessera'):.2f}x and "
                     f"llvmpipe {th.speedup('llvmpipe'):.2f}x (LP_NUM_THREADS=1 in a child process: its CPU "
                     f"over wall time {th.gl_child_cpu:.2f}).")
    lines.append(f"- The floor: {LANES} float lanes at {VECTOR_OPS_PER_CYCLE} vector operations a cycle on every "
                 "core plus the frame written at the measured bandwidth; the model is in "
                 "`bench/llvmpipe_bench/floor.py`.")
    if info.get("busy_note"):
        lines.append(f"- {info['busy_note']}")
    lines.append(readme.END)
    return "\n".join(lines)


def write_outputs(out_dir, info, section, results, tri_series, px_series, exps, threads, floors, memory,
                  readme_path) -> None:
    os.makedirs(out_dir, exist_ok=True)
    md = ["# Tessera against llvmpipe\n", section, "",
          f"## Scenarios\n\nllvmpipe: clear, draw, MSAA resolve, `ctx.finish()` and the float32 read-back (shown "
          "apart); buffers created once. Stage times are Tessera's `frame.report` (medians); '-' is a stage the "
          "report lists as skipped; *other* is the rest of the call. *load* is the 1-minute load average before "
          "and after the scenario (it counts this benchmark's own threads); *others* is the CPU, in cores, that "
          "other processes took meanwhile (/proc/stat less this benchmark's own CPU time).\n",
          "| scenario | triangles | size | MSAA | Tessera ms | llvmpipe ms (read-back) | Tessera/llvmpipe | "
          "target | PSNR dB | transform | clip | setup | bin | raster+shade | other | load (others) |",
          "| --- | ---: | --- | ---: | ---: | ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"]
    for r in results:
        c = r.case
        st = " | ".join(_ms(r.stages_ms[s]) for s in STAGES)
        md.append(f"| {c.label} | {c.triangles:,} | {c.width}x{c.height} | {c.samples if c.samples > 1 else '-'} | "
                  f"{r.tessera_ms:.1f} | {r.gl_ms:.1f} ({r.gl_read_ms:.1f}) | {r.ratio:.3f} | "
                  f"{_target(c.key, r.ratio)} | {r.psnr:.1f} | {st} | {r.other_ms:.0f} | "
                  f"{r.load[0]:.2f}->{r.load[1]:.2f} ({r.others:.2f}) |")
    md.append("\n## One thread against one, two against two\n")
    md.append("| scenario | Tessera 1 | llvmpipe 1 | ratio 1 vs 1 | PSNR | Tessera 2 | llvmpipe 2 | ratio 2 vs 2 | "
              "Tessera 2nd thread | llvmpipe 2nd thread | llvmpipe child CPU/wall |")
    md.append("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for th in threads:
        md.append(f"| {th.case.label} | {th.tessera_ms[1]:.1f} | {th.gl_ms[1]:.1f} | {th.ratio(1):.3f} | "
                  f"{th.psnr_one:.1f} | {th.tessera_ms[2]:.1f} | {th.gl_ms[2]:.1f} | {th.ratio(2):.3f} | "
                  f"{th.speedup('tessera'):.2f}x | {th.speedup('llvmpipe'):.2f}x | {th.gl_child_cpu:.2f} |")
    md.append("\n## The floor\n")
    md += [f"- {f.line()}" for f in floors]
    md.append("\nThe model, from `bench/llvmpipe_bench/floor.py`:\n\n```\n" + floor_model.__doc__.strip() + "\n```\n")
    md.append("## Scaling\n")
    md.append("![Time against triangles and pixels, log-log](scaling.png)\n")
    md.append("| series | point | Tessera ms | llvmpipe ms | ratio |")
    md.append("| --- | --- | ---: | ---: | ---: |")
    for name, series in (("triangles, 1920x1080", tri_series), ("pixels, 1M triangles", px_series)):
        for r in series:
            point = f"{r.case.triangles:,} triangles" if series is tri_series else f"{r.case.width}x{r.case.height}"
            md.append(f"| {name} | {point} | {r.tessera_ms:.1f} | {r.gl_ms:.1f} | {r.ratio:.3f} |")
    md.append("\nLeast-squares exponents of time against size on log-log (target <= 1.0 for Tessera): triangles "
              f"{exps['tri_tessera']:.2f} (llvmpipe {exps['tri_gl']:.2f}), pixels {exps['px_tessera']:.2f} "
              f"(llvmpipe {exps['px_gl']:.2f}).\n")
    md.append(f"## Memory\n\nPeak RSS of a child process rendering 3840x2160 with 4x MSAA, 1M triangles: "
              f"**{memory['peak'] / 2**20:.0f} MiB** (the process held {memory['before'] / 2**20:.0f} MiB before "
              "the render); target <= 1 GiB.\n")
    md.append(f"`bpy.ops.render.render()` against Workbench: {targets.BLENDER_NOTE.split(': ')[1]}.\n")
    results_path = os.path.join(out_dir, "results.md")
    with open(results_path, "w", encoding="utf-8") as f:
        f.write("\n".join(md))
    plot(os.path.join(out_dir, "scaling.png"), tri_series, px_series, exps)
    readme.update_readme(results_path, readme_path)


def _short(n: int) -> str:
    return f"{n / 1e6:.0f}M" if n >= 950_000 else f"{n / 1e3:.0f}k"


def plot(path, tri_series, px_series, exps):
    import matplotlib  # noqa: PLC0415
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415
    import matplotlib.ticker  # noqa: PLC0415,F401
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, series, xlab, key, title in (
            (axes[0], tri_series, "triangles", "tri", "1920x1080, no AA"),
            (axes[1], px_series, "pixels", "px", "1M triangles, no AA")):
        xs = [r.case.triangles if key == "tri" else r.case.width * r.case.height for r in series]
        ax.loglog(xs, [r.tessera_ms for r in series], "o-", label=f"Tessera (exponent {exps[key + '_tessera']:.2f})")
        ax.loglog(xs, [r.gl_ms for r in series], "s--", label=f"llvmpipe (exponent {exps[key + '_gl']:.2f})")
        names = [_short(r.case.triangles) if key == "tri" else f"{r.case.width}x{r.case.height}" for r in series]
        ax.xaxis.set_major_locator(matplotlib.ticker.FixedLocator(xs))
        ax.xaxis.set_major_formatter(matplotlib.ticker.FixedFormatter(names))
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
        ax.yaxis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.yaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        if key == "px":
            plt.setp(ax.get_xticklabels(), rotation=20)
        ax.set_xlabel(xlab)
        ax.set_ylabel("time (ms, median)")
        ax.set_title(f"time against {xlab} ({title})")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
