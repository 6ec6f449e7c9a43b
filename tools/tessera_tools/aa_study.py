r"""The AA study: every anti-aliasing method and texture filter on the sample scenes, error against run time.

    python -m tessera_tools.aa_study [--out docs/report] [--runs 5]
        [--scenes thin_wires,horizon_plane,...] [--methods NONE,MSAA4,...] [--size WxH]
        [--pan-frames 12] [--pan-step 0.2] [--temporal-scenes thin_wires,horizon_plane]
        [--gt-per-axis 16] [--cache DIR] [--no-workbench]

(``tessera report`` runs this in a child process of a Python that has ``bpy``.)

For each sample scene (``sample_blends/<name>.blend``, or a path to any .blend):

1. The file is opened (never saved), sized (``--size``, default the file's own
   resolution), given the shared comparison settings of ``matching``
   (Standard view, no border/compositor), and exported ONCE with
   ``export.export_scene(depsgraph)``. Everything Tessera renders below is that
   one ``tessera.Scene``, rendered by ``tessera.render`` directly (no engine),
   with what the engine would render it with (``tessera_addon.settings``:
   the file's ``scene.tessera``, its ambient scale included, and the world as
   background); each method below replaces the AA mode, samples and filter.
2. Every method/setting is rendered once as a warm-up (that image is the one
   measured), then ``--runs`` more times, round-robin over the methods so that
   a burst of load from another process spreads over all of them;
   ``time.perf_counter`` around ``tessera.render``, median reported.
   Methods: NONE; SSAA 2x2, 3x3, 4x4; MSAA 2/4/8/16; FXAA; TAA 4/8/16/32
   sub-frames (all with the TRILINEAR texture filter); and on scenes with a
   texture, the filters NEAREST, BILINEAR, TRILINEAR, ANISOTROPIC with AA off.
3. Ground truth: ``tessera.aa.render_ground_truth`` (16 x 16 stratified jitter,
   box filter, texture lookups bilinear at level 0 so the supersampling
   integrates them), cached on disk (``--cache``, default
   ``$TMPDIR/tessera-report-cache``) under a key of the .blend's path, mtime and
   size, the render settings, the camera shift and the tessera build.
4. Error against ground truth on display-referred images: linear
   premultiplied RGB (i.e. over black; every sample scene has an opaque world)
   clamped to [0, 1] and sRGB-encoded with ``tessera.texture.linear_to_srgb``
   (Blender's Standard view). Mean FLIP (``flip_evaluator``, LDR, 67 ppd), PSNR
   and SSIM (``skimage.metrics``, data_range=1, channel_axis=-1).
5. Error against Workbench at matching settings (``--no-workbench`` leaves it
   out): Workbench is set up by ``matching``'s functions
   (``common_settings``, ``sync_workbench_colors``, ``unwrap_missing_uvs``,
   ``workbench_settings``: Flat light, Texture colour, no shadows / cavity /
   outline / specular, ``render_aa`` from ``matching.workbench_aa_for``: OFF for
   NONE and the filter rows, FXAA for FXAA, otherwise the Workbench count
   nearest to twice the samples per pixel, as measured in docs/compare.md) and
   rendered once per distinct ``render_aa`` to a temporary EXR
   (``matching.render_to_exr`` / ``read_display``). The Tessera side is the
   row's settings with ``lighting = 'UNLIT'`` (base colour only, the match of
   Workbench's Flat light), rendered once, untimed. PSNR in the table, FLIP
   and SSIM in the CSV.
6. Temporal stability (``--temporal-scenes``): a slow sub-pixel pan,
   ``--pan-frames`` frames of ``--pan-step`` pixels each in x, made by
   translating the exported camera's image (``tessera.pipeline.jittered``).
   Each method renders every frame with ``tessera.render`` (so TAA n is n
   jittered sub-frames accumulated per frame, what an animation render gets);
   one more row, "TAA history", is the real-time form built here from core's
   pieces (``aa.halton_jitter``, ``aa.taa_blend``): one jittered sub-frame per
   frame (8 Halton(2,3) phases), history moved by the pan's exact (uniform)
   motion with a bilinear shift, 3x3 YCoCg clip with strength = motion in
   pixels, current weight ``aa.CURRENT_WEIGHT``, after 16 warm-up frames of
   the same pan. Ground-truth frames R_t as in 3. Flicker =
   mean over t and pixels of |(I_t - I_{t-1}) - (R_t - R_{t-1})| on the
   display images.

Outputs in ``--out`` (created if missing): ``results.csv``, ``results.md``
(tables, the AA study's checks, temporal stability), ``<scene>_error_vs_time.png``
(mean FLIP against median time, log-log, Pareto front as a step line),
``<scene>_crops.png`` (the 64 x 64 window where no-AA errs most: ground truth,
then each family at the setting whose time is nearest SSAA 2x2's, and on
textured scenes the four filters, FLIP maps beneath) and
``temporal_stability.png``. Progress and the table go to stdout; the total
run time is printed last. Exit codes: 0 written, 1 a render failed, 2 bad input.

This module runs the study; ``aa_results`` holds its methods and results,
``aa_figures`` draws, ``aa_tables`` writes the CSV and Markdown, ``metrics``
measures and ``matching`` sets Workbench up.
"""
from __future__ import annotations

import argparse
import copy
import hashlib
import json
import os
import pathlib
import shutil
import sys
import tempfile
import time
from types import SimpleNamespace
from typing import Optional

import numpy as np

import bpy
import tessera
from tessera import aa as taa
from tessera import pipeline
from tessera_addon.export import export_scene
from tessera_addon.session import InputError, ensure_registered, open_blend
from tessera_addon.settings import render_settings

from . import matching, metrics
from .aa_figures import chart, crops, temporal_chart
from .aa_results import (BY_KEY, DEFAULT_SCENES, DEFAULT_TEMPORAL, METHODS, TAA_HISTORY_PHASES, TAA_HISTORY_WARMUP,
                         Result, SceneReport, display, log, quiet_stdout, shift_image)
from .aa_tables import checks, print_table, write_csv, write_markdown
from .common import RenderFailed, apply_size_and_frame, run_command


def panned(scene: tessera.Scene, dx: float, dy: float, width: int, height: int) -> tessera.Scene:
    """The scene with its camera's image moved by (dx, dy) pixels: a sub-pixel pan."""
    if dx == 0 and dy == 0:
        return scene
    s = copy.copy(scene)
    s.camera = pipeline.jittered(scene.camera, dx, dy, width, height)
    return s


# ---------------------------------------------------------------- ground truth, cached

def _build_stamp() -> str:
    """Changes whenever the core that renders the ground truth does (taken once, at import: the code
    this process runs, even if the installed files are replaced meanwhile)."""
    root = pathlib.Path(tessera.__file__).parent
    parts = [tessera.__version__]
    for p in sorted(root.glob("*.py")) + sorted(root.glob("_kernels*")):
        st = p.stat()
        parts.append(f"{p.name}:{st.st_size}:{st.st_mtime_ns}")
    return hashlib.sha1("|".join(parts).encode()).hexdigest()[:16]


BUILD_STAMP = _build_stamp()


def _settings_key(s: tessera.RenderSettings) -> dict:
    return {"w": s.width, "h": s.height, "lighting": s.lighting, "shading": s.shading,
            "two_sided": s.two_sided, "cull": s.backface_culling, "bg": [float(c) for c in s.background]}


def ground_truth(scene, settings, blend: str, cache_dir: Optional[str], per_axis: int, shift=(0.0, 0.0)):
    """(linear RGBA ground truth, seconds, from cache?)."""
    st = os.stat(blend)
    key = json.dumps({"blend": os.path.abspath(blend), "mtime": st.st_mtime_ns, "size": st.st_size,
                      "settings": _settings_key(settings),
                      "ambient": [float(c) for c in scene.ambient], "per_axis": per_axis,
                      "shift": [round(float(v), 9) for v in shift], "build": BUILD_STAMP}, sort_keys=True)
    path = None
    if cache_dir:
        os.makedirs(cache_dir, exist_ok=True)
        name = f"{pathlib.Path(blend).stem}-{hashlib.sha1(key.encode()).hexdigest()[:20]}.npy"
        path = os.path.join(cache_dir, name)
        if os.path.isfile(path):
            try:
                return np.load(path), 0.0, True
            except (OSError, ValueError):
                pass
    t0 = time.perf_counter()
    frame = taa.render_ground_truth(panned(scene, *shift, settings.width, settings.height), settings,
                                    per_axis=per_axis)
    seconds = time.perf_counter() - t0
    if path:
        tmp = f"{path}.{os.getpid()}.tmp.npy"
        np.save(tmp, frame.color)
        os.replace(tmp, path)
    return frame.color, seconds, False


# ---------------------------------------------------------------- one scene

def resolve_blend(name: str, blends_dir: pathlib.Path) -> str:
    if name.lower().endswith(".blend"):
        path = pathlib.Path(name)
    else:
        path = blends_dir / f"{name}.blend"
    if not path.is_file():
        raise InputError(f"{name!r}: no such scene ({path} does not exist)")
    return str(path)


def default_blends_dir() -> pathlib.Path:
    for cand in (pathlib.Path(__file__).resolve().parents[2] / "sample_blends", pathlib.Path.cwd() / "sample_blends"):
        if cand.is_dir():
            return cand
    return pathlib.Path.cwd() / "sample_blends"


def time_methods(scene, runs, jobs):
    """jobs: [(Result, settings)]. The warm-up render is the measured image; then ``runs`` timed
    renders of each, round-robin."""
    for res, s in jobs:
        res.image = display(tessera.render(scene, s).color)
    for r in range(runs):
        for res, s in jobs:
            t0 = time.perf_counter()
            tessera.render(scene, s)
            res.times.append(time.perf_counter() - t0)


def workbench_column(bl_scene, scene, base, results, tmp):
    """Fill psnr_wb / flip_wb / ssim_wb: Tessera UNLIT at the row's settings vs Workbench at matching AA."""
    notes = matching.sync_workbench_colors(bl_scene) + matching.unwrap_missing_uvs(bl_scene)
    images = {}
    for res in results:
        m = res.method
        aa = matching.AA(SimpleNamespace(aa=m.aa, aa_samples=m.samples))
        wb_aa = matching.workbench_aa_for(aa)
        res.workbench_aa = wb_aa
        if wb_aa not in images:
            matching.workbench_settings(bl_scene, aa)
            path = os.path.join(tmp, f"workbench_{wb_aa}.exr")
            with quiet_stdout():
                matching.render_to_exr(bl_scene, path)
            images[wb_aa] = matching.read_display(path)
        unlit = m.settings(base, lighting="UNLIT")
        mine = display(tessera.render(scene, unlit).color)
        ref = images[wb_aa]
        if ref.shape != mine.shape:
            raise RenderFailed(f"Workbench rendered {ref.shape[1]}x{ref.shape[0]}, "
                                       f"Tessera {mine.shape[1]}x{mine.shape[0]}")
        e = metrics.errors(ref, mine)
        res.flip_wb, res.psnr_wb, res.ssim_wb = e.flip, e.psnr, e.ssim
    return notes, sorted(images)


def temporal_study(scene, base, methods, blend, args):
    """Flicker per method over a sub-pixel pan; returns {label: flicker, "_truth": mean |ΔR|}."""
    W, H = base.width, base.height
    n, step = args.pan_frames, args.pan_step
    offsets = [(t * step, 0.0) for t in range(n)]
    truth = []
    t0 = time.perf_counter()
    for off in offsets:
        color, _, _ = ground_truth(scene, base, blend, args.cache, args.gt_per_axis, off)
        truth.append(display(color).astype(np.float64))
    log(f"    pan ground truth: {n} frames in {time.perf_counter() - t0:.1f} s")
    d_truth = [truth[t] - truth[t - 1] for t in range(1, n)]

    def flicker(frames):
        return float(np.mean([np.mean(np.abs((frames[t] - frames[t - 1]) - d_truth[t - 1])) for t in range(1, n)]))

    out = {"_truth": float(np.mean([np.mean(np.abs(d)) for d in d_truth]))}
    t0 = time.perf_counter()
    for m in methods:
        s = m.settings(base)
        frames = [display(tessera.render(panned(scene, *off, W, H), s).color).astype(np.float64)
                  for off in offsets]
        out[m.label] = flicker(frames)
    # TAA across frames: one jittered sub-frame per frame, history reprojected by the pan.
    single = BY_KEY["NONE"].settings(base)
    jit = taa.halton_jitter(TAA_HISTORY_PHASES)
    warm = [(-(TAA_HISTORY_WARMUP - i) * step, 0.0) for i in range(TAA_HISTORY_WARMUP)]
    history, frames = None, []
    for k, off in enumerate(warm + offsets):
        cur = pipeline.render_pass(panned(scene, *off, W, H), single,
                                   jitter=tuple(float(v) for v in jit[k % TAA_HISTORY_PHASES])).color
        if history is None:
            history = cur
        else:
            history = taa.taa_blend(shift_image(history, step, 0.0), cur, taa.CURRENT_WEIGHT,
                                    motion_pixels=abs(step))
        if k >= len(warm):
            frames.append(display(history).astype(np.float64))
    out["TAA history"] = flicker(frames)
    log(f"    pan renders: {len(methods) + 1} methods x {n} frames in {time.perf_counter() - t0:.1f} s")
    return out


def run_scene(name, args, selected):
    blend = resolve_blend(name, args.blends)
    short = pathlib.Path(blend).stem
    log(f"[{short}] opening {blend}")
    with quiet_stdout():
        bl_scene = open_blend(blend)
    if args.size:
        apply_size_and_frame(bl_scene, *args.size)
    matching.common_settings(bl_scene)
    t0 = time.perf_counter()
    exported = export_scene(bpy.context.evaluated_depsgraph_get())
    # the file's own scene.tessera, as the engine renders it (the methods below replace aa and filter)
    scene, base, _ = render_settings(bl_scene.tessera, exported)
    triangles = sum(len(m.triangles) for m in scene.meshes)
    textured = any(m.texture is not None for m in scene.materials)
    log(f"[{short}] exported in {time.perf_counter() - t0:.2f} s: {exported.width}x{exported.height}, "
        f"{triangles} triangles, {len(scene.materials)} materials{', textured' if textured else ''}")
    for w in exported.warnings:
        log(f"[{short}] export warning: {w}")
    notes = []

    gt, gt_seconds, cached = ground_truth(scene, base, blend, args.cache, args.gt_per_axis)
    gt_img = display(gt)
    log(f"[{short}] ground truth {args.gt_per_axis}x{args.gt_per_axis}: "
        + ("from cache" if cached else f"{gt_seconds:.1f} s"))

    methods = [m for m in selected if textured or not m.textured_only]
    results = [Result(short, m, None) for m in methods]
    t0 = time.perf_counter()
    time_methods(scene, args.runs, [(r, r.method.settings(base)) for r in results])
    log(f"[{short}] {len(results)} methods x (1 + {args.runs}) renders in {time.perf_counter() - t0:.1f} s")
    for r in results:
        e = metrics.errors(gt_img, r.image)
        r.flip, r.flip_map, r.psnr, r.ssim = e.flip, e.flip_map, e.psnr, e.ssim

    if not args.no_workbench:
        t0 = time.perf_counter()
        tmp = tempfile.mkdtemp(prefix="tessera-report-")
        try:
            wb_notes, used = workbench_column(bl_scene, scene, base, results, tmp)
            notes += wb_notes
        except RenderFailed as e:
            notes.append(f"Workbench column left empty: {e}")
            log(f"[{short}] Workbench failed: {e}")
            used = []
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        log(f"[{short}] Workbench ({', '.join(used)}) and Tessera UNLIT in {time.perf_counter() - t0:.1f} s")

    rep = SceneReport(short, blend, exported.width, exported.height, triangles, textured, gt_seconds, cached,
                      gt_img, results, notes, args.gt_per_axis)
    if short in args.temporal_scenes:
        log(f"[{short}] temporal stability: {args.pan_frames} frames, {args.pan_step} px per frame")
        temporal_methods = [m for m in methods if m.family != "FILTER" or m.texture_filter != "TRILINEAR"]
        rep.temporal = temporal_study(scene, base, temporal_methods, blend, args)
    return rep


# ---------------------------------------------------------------- main

def _csv_list(text):
    return [t.strip() for t in text.split(",") if t.strip()]


def _size(text):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not WIDTHxHEIGHT") from None
    if not (1 <= w <= 65536 and 1 <= h <= 65536):
        raise argparse.ArgumentTypeError(f"{text!r}: sizes must be 1 ... 65536")
    return w, h


def build_parser():
    p = argparse.ArgumentParser(
        prog="tessera report",
        description="Render every anti-aliasing method and texture filter on the sample scenes, measure "
                    "time and error against a 16x16 supersampled ground truth and against Workbench, and "
                    "write a CSV, a Markdown table, charts, crops and a temporal-stability figure.")
    p.add_argument("--out", default="docs/report", help="output folder (default: %(default)s)")
    p.add_argument("--runs", type=int, default=5, help="timed runs per method, median reported (default: 5)")
    p.add_argument("--scenes", type=_csv_list, default=list(DEFAULT_SCENES),
                   help="comma-separated sample names or .blend paths (default: %(default)s)")
    p.add_argument("--methods", type=_csv_list, default=[m.key for m in METHODS],
                   help=f"comma-separated subset of {', '.join(BY_KEY)} (default: all)")
    p.add_argument("--size", type=_size, help="WIDTHxHEIGHT instead of each file's resolution")
    p.add_argument("--blends", type=pathlib.Path, default=None, help="folder of the sample .blend files")
    p.add_argument("--temporal-scenes", type=_csv_list, default=list(DEFAULT_TEMPORAL),
                   help="scenes that get the temporal-stability pan (default: %(default)s; '' for none)")
    p.add_argument("--pan-frames", type=int, default=12, help="frames in the pan (default: 12)")
    p.add_argument("--pan-step", type=float, default=0.2, help="pixels per frame (default: 0.2)")
    p.add_argument("--gt-per-axis", type=int, default=16, help="ground-truth samples per axis (default: 16)")
    p.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "tessera-report-cache"),
                   help="ground-truth cache folder, '' for none (default: %(default)s)")
    p.add_argument("--no-workbench", action="store_true", help="leave out the Workbench column")
    return p


def _load():
    try:
        return "/".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "?"


def run(args):
    start = time.perf_counter()
    args.load_start = _load()
    unknown = [k for k in args.methods if k.upper() not in BY_KEY]
    if unknown:
        raise InputError(f"unknown method(s) {', '.join(unknown)}; known: {', '.join(BY_KEY)}")
    selected = [BY_KEY[k] for k in dict.fromkeys(k.upper() for k in args.methods)]
    selected.sort(key=METHODS.index)
    if args.runs < 1:
        raise InputError("--runs must be at least 1")
    if args.pan_frames < 2 and args.temporal_scenes:
        raise InputError("--pan-frames must be at least 2")
    if args.gt_per_axis < 1:
        raise InputError("--gt-per-axis must be at least 1")
    if not args.scenes:
        raise InputError("--scenes is empty")
    args.blends = args.blends or default_blends_dir()
    for name in args.scenes:
        resolve_blend(name, args.blends)
    args.temporal_scenes = {pathlib.Path(n).stem for n in args.temporal_scenes}
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    missing = metrics.missing(("matplotlib",))
    if missing:
        raise InputError("the report needs flip-evaluator, scikit-image and matplotlib "
                         f"(pip install -r requirements/blender.txt); missing: {', '.join(missing)}")
    ensure_registered()
    log(f"tessera report: {len(args.scenes)} scenes, {len(selected)} methods, {args.runs} runs each, "
        f"{tessera.pipeline.available_threads()} threads -> {out}")

    reports = []
    for name in args.scenes:
        t0 = time.perf_counter()
        rep = run_scene(name, args, selected)
        chart(rep, out / f"{rep.name}_error_vs_time.png")
        crops(rep, out / f"{rep.name}_crops.png")
        reports.append(rep)
        log(f"[{rep.name}] done in {time.perf_counter() - t0:.1f} s")
    if any(r.temporal for r in reports):
        temporal_chart(reports, out / "temporal_stability.png",
                       f"{args.pan_frames} frames x {args.pan_step} px")
    write_csv(reports, out / "results.csv")
    check_rows = checks(reports)
    seconds = time.perf_counter() - start
    args.load_end = _load()
    write_markdown(reports, out / "results.md", args, seconds, check_rows)
    log("")
    print_table(reports)
    if any(r.temporal for r in reports):
        log("")
        log("temporal stability (flicker, lower is steadier):")
        for rep in reports:
            if rep.temporal:
                for k, v in rep.temporal.items():
                    log(f"  {rep.name:<16} {'(true change)' if k == '_truth' else k:<22} {v:.5f}")
    if check_rows:
        log("")
        log("anti-aliasing checks:")
        for text, ok in check_rows:
            log(f"  {'PASS' if ok else 'FAIL'}: {text}")
    log("")
    log(f"wrote {out}/results.csv, results.md and {len(list(out.glob('*.png')))} PNGs")
    log(f"total {time.perf_counter() - start:.1f} s (load average {args.load_start} at the start, "
        f"{args.load_end} at the end)")
    return 0


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    return run_command("report", run, args)


if __name__ == "__main__":
    sys.exit(main())
