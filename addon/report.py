r"""The anti-aliasing and texture-filtering report (issue 4, item 7): error against run time.

    python -m tessera_blender.report [--out docs/report] [--runs 5]
        [--scenes thin_wires,horizon_plane,...] [--methods NONE,MSAA4,...] [--size WxH]
        [--pan-frames 12] [--pan-step 0.2] [--temporal-scenes thin_wires,horizon_plane]
        [--gt-per-axis 16] [--cache DIR] [--no-workbench]

(``tessera report`` runs this in a child process of a Python that has ``bpy``.)

For each sample scene (``sample_blends/<name>.blend``, or a path to any .blend):

1. The file is opened (never saved), sized (``--size``, default the file's own
   resolution), given the shared comparison settings of ``compare.py``
   (Standard view, no border/compositor), and exported ONCE with
   ``export.export_scene(depsgraph)``. Everything Tessera renders below is that
   one ``tessera.Scene``, rendered by ``tessera.render`` directly (no engine),
   with the scene's ``scene.tessera`` lighting/shading/culling settings and the
   world as background.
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
   out): Workbench is set up by ``compare.py``'s own functions
   (``common_settings``, ``sync_workbench_colors``, ``unwrap_missing_uvs``,
   ``workbench_settings``: Flat light, Texture colour, no shadows / cavity /
   outline / specular, ``render_aa`` from ``compare.workbench_aa_for``: OFF for
   NONE and the filter rows, FXAA for FXAA, otherwise the Workbench count
   nearest to twice the samples per pixel, as measured in docs/compare.md) and
   rendered once per distinct ``render_aa`` to a temporary EXR
   (``compare.render_to_exr`` / ``read_display``). The Tessera side is the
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
(tables, the issue-4 checks, temporal stability), ``<scene>_error_vs_time.png``
(mean FLIP against median time, log-log, Pareto front as a step line),
``<scene>_crops.png`` (the 64 x 64 window where no-AA errs most: ground truth,
then each family at the setting whose time is nearest SSAA 2x2's, and on
textured scenes the four filters, FLIP maps beneath) and
``temporal_stability.png``. Progress and the table go to stdout; the total
run time is printed last. Exit codes: 0 written, 1 a render failed, 2 bad input.
"""
from __future__ import annotations

import argparse
import contextlib
import copy
import csv
import hashlib
import json
import math
import os
import pathlib
import shutil
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Optional

import numpy as np

import bpy
import tessera
from tessera import aa as taa
from tessera import pipeline
from tessera.texture import linear_to_srgb

from . import compare
from .export import export_scene

DEFAULT_SCENES = ("thin_wires", "horizon_plane", "sun_spot", "camera_in_room", "suzanne_two_lights",
                  "instanced_grid", "no_uv_textured")
DEFAULT_TEMPORAL = ("thin_wires", "horizon_plane")
TAA_HISTORY_PHASES = 8
TAA_HISTORY_WARMUP = 16
CROP = 64
FAMILY_COLORS = {"NONE": "#444444", "SSAA": "#1f77b4", "MSAA": "#2ca02c", "FXAA": "#d62728",
                 "TAA": "#9467bd", "FILTER": "#ff7f0e", "TAA history": "#8c564b"}


class ReportError(Exception):
    """Bad input (exit 2)."""


@dataclass(frozen=True)
class Method:
    key: str            # what --methods takes: NONE, SSAA4, MSAA8, FXAA, TAA16, NEAREST, ...
    family: str         # NONE, SSAA, MSAA, FXAA, TAA, FILTER
    setting: str        # as shown: "-", "2x2", "4x", "16 sub-frames", "ANISOTROPIC"
    aa: str
    samples: int
    texture_filter: str = "TRILINEAR"

    @property
    def label(self):
        if self.family == "NONE":
            return "no AA"
        if self.family == "FXAA":
            return "FXAA"
        if self.family == "FILTER":
            return self.texture_filter.lower()
        if self.family == "SSAA":
            return f"SSAA {self.setting}"
        if self.family == "MSAA":
            return f"MSAA {self.setting}"
        return f"TAA {self.samples}"

    @property
    def textured_only(self):
        return self.family == "FILTER"

    def settings(self, base: tessera.RenderSettings, **kw) -> tessera.RenderSettings:
        from dataclasses import replace  # noqa: PLC0415
        return replace(base, aa=self.aa, aa_samples=self.samples, texture_filter=self.texture_filter, **kw)


def _methods():
    out = [Method("NONE", "NONE", "-", "NONE", 1)]
    out += [Method(f"SSAA{n}", "SSAA", f"{k}x{k}", "SSAA", n) for k, n in ((2, 4), (3, 9), (4, 16))]
    out += [Method(f"MSAA{n}", "MSAA", f"{n}x", "MSAA", n) for n in (2, 4, 8, 16)]
    out += [Method("FXAA", "FXAA", "3.11 quality", "FXAA", 1)]
    out += [Method(f"TAA{n}", "TAA", f"{n} sub-frames", "TAA", n) for n in (4, 8, 16, 32)]
    out += [Method(f, "FILTER", f, "NONE", 1, f) for f in ("NEAREST", "BILINEAR", "TRILINEAR", "ANISOTROPIC")]
    return out


METHODS = _methods()
BY_KEY = {m.key: m for m in METHODS}


@dataclass
class Result:
    scene: str
    method: Method
    image: np.ndarray                 # display sRGB (H, W, 3) float32
    times: list = field(default_factory=list)
    flip: float = math.nan
    psnr: float = math.nan
    ssim: float = math.nan
    flip_map: Optional[np.ndarray] = None
    workbench_aa: str = ""
    psnr_wb: float = math.nan
    flip_wb: float = math.nan
    ssim_wb: float = math.nan

    @property
    def ms(self):
        return 1e3 * statistics.median(self.times) if self.times else math.nan


@dataclass
class SceneReport:
    name: str
    path: str
    width: int
    height: int
    triangles: int
    textured: bool
    gt_seconds: float
    gt_cached: bool
    gt_image: np.ndarray
    results: list
    notes: list
    gt_per_axis: int = 16
    temporal: Optional[dict] = None   # label -> flicker; plus "_truth" mean |R_t - R_{t-1}|


def log(msg=""):
    print(msg, flush=True)


@contextlib.contextmanager
def quiet_stdout():
    """Blender's own C-level chatter (file reads, "Saved: ...") off stdout while inside."""
    sys.stdout.flush()
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):   # captured stdout without a descriptor
        yield
        return
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, fd)
        os.close(saved)


# ---------------------------------------------------------------- images and metrics

def display(color) -> np.ndarray:
    """Linear premultiplied RGBA -> display sRGB RGB over black, clamped to [0, 1] (Standard view)."""
    return linear_to_srgb(np.asarray(color)[..., :3]).astype(np.float32)


def metrics(reference: np.ndarray, test: np.ndarray):
    """(mean FLIP, FLIP map (H, W), PSNR dB, SSIM) of display images in [0, 1]."""
    import flip_evaluator as flip  # noqa: PLC0415
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity  # noqa: PLC0415

    ref = np.ascontiguousarray(reference, np.float32)
    tst = np.ascontiguousarray(test, np.float32)
    fmap, mean, _ = flip.evaluate(ref, tst, "LDR", inputsRGB=True, applyMagma=False)
    fmap = np.asarray(fmap, np.float32).reshape(ref.shape[:2])
    mse = float(np.mean((ref.astype(np.float64) - tst) ** 2))
    psnr = math.inf if mse == 0 else float(peak_signal_noise_ratio(ref, tst, data_range=1.0))
    win = min(7, (min(ref.shape[:2]) - 1) // 2 * 2 + 1)
    ssim = float(structural_similarity(ref, tst, data_range=1.0, channel_axis=-1, win_size=max(3, win)))
    return float(mean), fmap, psnr, ssim


def shift_image(img: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """The image content moved by (dx, dy) pixels (x right, y up; rows top first), bilinear, edges clamped."""
    H, W = img.shape[:2]
    xs = np.arange(W) - dx
    ys = np.arange(H) + dy            # y up: content moving up comes from the row below
    x0 = np.floor(xs).astype(int)
    y0 = np.floor(ys).astype(int)
    fx = (xs - x0)[None, :, None]
    fy = (ys - y0)[:, None, None]
    cx0, cx1 = np.clip(x0, 0, W - 1), np.clip(x0 + 1, 0, W - 1)
    cy0, cy1 = np.clip(y0, 0, H - 1), np.clip(y0 + 1, 0, H - 1)
    top = img[cy0][:, cx0] * (1 - fx) + img[cy0][:, cx1] * fx
    bottom = img[cy1][:, cx0] * (1 - fx) + img[cy1][:, cx1] * fx
    return (top * (1 - fy) + bottom * fy).astype(img.dtype)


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
                      "settings": _settings_key(settings), "per_axis": per_axis,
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
        raise ReportError(f"{name!r}: no such scene ({path} does not exist)")
    return str(path)


def default_blends_dir() -> pathlib.Path:
    for cand in (pathlib.Path(__file__).resolve().parents[1] / "sample_blends", pathlib.Path.cwd() / "sample_blends"):
        if cand.is_dir():
            return cand
    return pathlib.Path.cwd() / "sample_blends"


def base_settings(bl_scene, exported) -> tessera.RenderSettings:
    props = getattr(bl_scene, "tessera", None)
    kw = {}
    if props is not None:
        kw = dict(lighting=props.lighting, shading=props.shading,
                  backface_culling=bool(props.backface_culling), two_sided=bool(props.two_sided))
    return tessera.RenderSettings(exported.width, exported.height, background=exported.background, **kw)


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
    notes = compare.sync_workbench_colors(bl_scene) + compare.unwrap_missing_uvs(bl_scene)
    images = {}
    for res in results:
        m = res.method
        aa = compare.AA(SimpleNamespace(aa=m.aa, aa_samples=m.samples))
        wb_aa = compare.workbench_aa_for(aa)
        res.workbench_aa = wb_aa
        if wb_aa not in images:
            compare.workbench_settings(bl_scene, aa)
            path = os.path.join(tmp, f"workbench_{wb_aa}.exr")
            with quiet_stdout():
                compare.render_to_exr(bl_scene, path)
            images[wb_aa] = compare.read_display(path)
        unlit = m.settings(base, lighting="UNLIT")
        mine = display(tessera.render(scene, unlit).color)
        ref = images[wb_aa]
        if ref.shape != mine.shape:
            raise compare.RenderFailed(f"Workbench rendered {ref.shape[1]}x{ref.shape[0]}, "
                                       f"Tessera {mine.shape[1]}x{mine.shape[0]}")
        res.flip_wb, _, res.psnr_wb, res.ssim_wb = metrics(ref, mine)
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
        bl_scene = compare.open_blend(blend)
    if args.size:
        compare.apply_size_and_frame(bl_scene, *args.size)
    compare.common_settings(bl_scene)
    t0 = time.perf_counter()
    exported = export_scene(bpy.context.evaluated_depsgraph_get())
    scene = exported.scene
    triangles = sum(len(m.triangles) for m in scene.meshes)
    textured = any(m.texture is not None for m in scene.materials)
    log(f"[{short}] exported in {time.perf_counter() - t0:.2f} s: {exported.width}x{exported.height}, "
        f"{triangles} triangles, {len(scene.materials)} materials{', textured' if textured else ''}")
    for w in exported.warnings:
        log(f"[{short}] export warning: {w}")
    base = base_settings(bl_scene, exported)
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
        r.flip, r.flip_map, r.psnr, r.ssim = metrics(gt_img, r.image)

    if not args.no_workbench:
        t0 = time.perf_counter()
        tmp = tempfile.mkdtemp(prefix="tessera-report-")
        try:
            wb_notes, used = workbench_column(bl_scene, scene, base, results, tmp)
            notes += wb_notes
        except compare.RenderFailed as e:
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


# ---------------------------------------------------------------- figures

def _plt():
    import matplotlib  # noqa: PLC0415
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415
    return plt


def _save(fig, path):
    """PNG written atomically, as a 256-colour palette image (no dithering): a third of the bytes of
    full colour for these charts and crops, with no visible change at this size."""
    import io  # noqa: PLC0415
    from PIL import Image  # noqa: PLC0415  (a matplotlib dependency)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    buf.seek(0)
    img = Image.open(buf).convert("RGB").quantize(256, method=Image.Quantize.MEDIANCUT,
                                                 dither=Image.Dither.NONE)
    tmp = f"{path}.tmp.png"
    img.save(tmp, optimize=True)
    os.replace(tmp, path)


def pareto(points):
    """The points (t, e) not beaten by a cheaper-or-equal one, sorted by time."""
    front, best = [], math.inf
    for t, e, lab in sorted(points, key=lambda p: (p[0], p[1])):
        if e < best:
            front.append((t, e, lab))
            best = e
    return front


def _place_labels(ax, fig, pts, fontsize=7):
    """Labels beside their points without overlapping each other, the points or the legend: for each
    point (in order of time) the first free spot, measured with the renderer, from rings of candidate
    offsets; a leader line joins a label that had to move away from its point."""
    from matplotlib.transforms import offset_copy  # noqa: PLC0415
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    to_px = ax.transData.transform
    boxes = []
    for t, e, _ in pts:
        x, y = to_px((t, e))
        boxes.append((x - 4, y - 4, x + 4, y + 4))                  # the markers themselves
    legend = ax.get_legend()
    if legend is not None:
        ext = legend.get_window_extent(renderer)
        boxes.append((ext.x0, ext.y0, ext.x1, ext.y1))
    rings = [(5, 3), (5, -10), (-5, 3), (-5, -10)]
    rings += [(dx, dy) for r in (10, 16, 24, 34, 46) for dx, dy in
              ((r, r), (r, -r - 6), (-r, r), (-r, -r - 6), (0, r + 4), (0, -r - 10), (r + 4, -3), (-r - 4, -3))]

    frame = ax.get_window_extent(renderer)

    def free(b):
        if b[0] < frame.x0 or b[2] > frame.x1 or b[1] < frame.y0 or b[3] > frame.y1:
            return False
        return not any(b[0] < c[2] and c[0] < b[2] and b[1] < c[3] and c[1] < b[3] for c in boxes)

    for t, e, text in pts:
        label = None
        for i, (dx, dy) in enumerate(rings):
            if label is not None:
                label.remove()
            label = ax.text(t, e, text, fontsize=fontsize, va="bottom",
                            ha="left" if dx > 0 else "right" if dx < 0 else "center",
                            transform=offset_copy(ax.transData, fig=fig, x=dx, y=dy, units="points"))
            ext = label.get_window_extent(renderer)
            box = (ext.x0 - 1, ext.y0 - 1, ext.x1 + 1, ext.y1 + 1)
            if free(box):
                break
        boxes.append(box)
        if i >= 4:
            ax.annotate("", (t, e), textcoords="offset points", xytext=(dx, dy),
                        arrowprops=dict(arrowstyle="-", lw=0.5, color="#888888", shrinkA=0, shrinkB=3))


def chart(rep: SceneReport, path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.6, 5.2), dpi=110)
    pts = [(r.ms, max(r.flip, 1e-5), r) for r in rep.results if math.isfinite(r.ms) and math.isfinite(r.flip)]
    seen = set()
    for t, e, r in pts:
        fam = r.method.family
        ax.scatter([t], [e], color=FAMILY_COLORS[fam], s=28, zorder=3,
                   label=None if fam in seen else ("texture filter, AA off" if fam == "FILTER" else fam))
        seen.add(fam)
    ts, es = [p[0] for p in pts], [p[1] for p in pts]
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(min(ts) / 1.3, max(ts) * 1.6)
    ax.set_ylim(min(es) / 1.6, max(es) * 1.6)
    front = pareto([(t, e, r.method.label) for t, e, r in pts])
    if front:
        xs = [p[0] for p in front] + [max(ts) * 1.6]
        ys = [p[1] for p in front] + [front[-1][1]]
        ax.step(xs, ys, where="post", color="black", lw=1, alpha=0.6, zorder=2, label="Pareto front")
    _plain_ticks(ax)
    ax.set_xlabel("median render time (ms, log)")
    ax.set_ylabel("mean FLIP vs ground truth (log; sRGB display image)")
    ax.set_title(f"{rep.name}: error against time, {rep.width}x{rep.height}\n"
                 f"ground truth {rep.gt_per_axis}x{rep.gt_per_axis} stratified, box filter", fontsize=10)
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    _place_labels(ax, fig, sorted([(t, e, r.method.label) for t, e, r in pts]))
    _save(fig, path)
    plt.close(fig)


def _plain_ticks(ax):
    """Log axes labelled 10, 20, 50, 100 ... (0.01, 0.02, 0.05 ...) instead of powers of ten."""
    from matplotlib.ticker import FuncFormatter  # noqa: PLC0415

    def minor(v, _):
        if v <= 0:
            return ""
        mantissa = v / 10 ** math.floor(math.log10(v) + 1e-9)
        return f"{v:g}" if round(mantissa, 6) in (2.0, 5.0) else ""

    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        axis.set_minor_formatter(FuncFormatter(minor))


def best_window(err: np.ndarray, size: int):
    """(row, col) of the size x size window with the largest summed error."""
    H, W = err.shape
    size = min(size, H, W)
    c = np.pad(np.cumsum(np.cumsum(err.astype(np.float64), 0), 1), ((1, 0), (1, 0)))
    sums = c[size:, size:] - c[:-size, size:] - c[size:, :-size] + c[:-size, :-size]
    r, q = np.unravel_index(np.argmax(sums), sums.shape)
    return int(r), int(q), size


def equal_cost_selection(rep: SceneReport):
    """No AA, FXAA, and per sampled family the setting whose time is nearest SSAA 2x2's (or MSAA 4x's)."""
    by = {r.method.key: r for r in rep.results}
    budget_row = by.get("SSAA4") or by.get("MSAA4") or rep.results[0]
    budget = budget_row.ms
    chosen = [by[k] for k in ("NONE", "FXAA") if k in by]
    for fam in ("MSAA", "SSAA", "TAA"):
        rows = [r for r in rep.results if r.method.family == fam]
        if rows:
            chosen.append(min(rows, key=lambda r: abs(math.log(r.ms / budget))))
    chosen += [r for r in rep.results if r.method.family == "FILTER"]
    return chosen, budget_row


def crops(rep: SceneReport, path):
    plt = _plt()
    chosen, budget_row = equal_cost_selection(rep)
    ref_err = next((r.flip_map for r in rep.results if r.method.key == "NONE"), chosen[0].flip_map)
    y, x, size = best_window(ref_err, CROP)
    cols = [("ground truth", rep.gt_image, None, "")] + [
        (r.method.label, r.image, r.flip_map, f"{r.ms:.0f} ms, FLIP {r.flip:.3f}") for r in chosen]
    fig, axes = plt.subplots(2, len(cols), figsize=(1.45 * len(cols), 3.5), dpi=100, squeeze=False)
    for j, (name, img, fmap, sub) in enumerate(cols):
        a, b = axes[0, j], axes[1, j]
        a.imshow(img[y:y + size, x:x + size], interpolation="nearest", vmin=0, vmax=1)
        a.set_title(f"{name}\n{sub}" if sub else f"{name}\n{rep.gt_seconds:.1f} s" if rep.gt_seconds else name,
                    fontsize=7)
        if fmap is not None:
            b.imshow(fmap[y:y + size, x:x + size], cmap="magma", vmin=0, vmax=1, interpolation="nearest")
        else:
            b.text(0.5, 0.5, "FLIP error\nbelow\n(magma:\nblack 0,\nyellow 1)", ha="center", va="center",
                   fontsize=7, transform=b.transAxes)
        for ax_ in (a, b):
            ax_.set_xticks([])
            ax_.set_yticks([])
    fig.suptitle(f"{rep.name}: {size}x{size} crop at x={x}, y={y} (where no AA errs most); methods at about "
                 f"the cost of {budget_row.method.label} ({budget_row.ms:.0f} ms)"
                 + ("; texture filters with AA off" if rep.textured else ""), fontsize=8)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def temporal_chart(reports, path, pan_desc):
    plt = _plt()
    reps = [r for r in reports if r.temporal]
    fig, axes = plt.subplots(1, max(1, len(reps)), figsize=(5.2 * max(1, len(reps)), 5.2), dpi=100,
                             squeeze=False)
    for ax, rep in zip(axes[0], reps):
        items = [(k, v) for k, v in rep.temporal.items() if not k.startswith("_")]
        labels = [k for k, _ in items]
        vals = [v for _, v in items]
        fam = {r.method.label: r.method.family for r in rep.results}
        colors = [FAMILY_COLORS.get(fam.get(k, "TAA history"), "#888888") for k in labels]
        ypos = np.arange(len(items))[::-1]
        ax.barh(ypos, vals, color=colors)
        ax.set_yticks(ypos)
        ax.set_yticklabels(labels, fontsize=7)
        ax.set_xlim(0, max(vals) * 1.18)
        for yy, v in zip(ypos, vals):
            ax.text(v, yy, f" {v:.4f}", va="center", fontsize=6)
        ax.set_xlabel("flicker: mean |(I_t - I_t-1) - (R_t - R_t-1)| (sRGB)", fontsize=8)
        ax.set_title(f"{rep.name}: pan of {pan_desc}\n"
                     f"true change mean |R_t - R_t-1| = {rep.temporal['_truth']:.4f}", fontsize=9)
        ax.grid(True, axis="x", which="both", alpha=0.25)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


# ---------------------------------------------------------------- tables

def _f(v, digits=4):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return f"{v:.{digits}f}"


CSV_FIELDS = ("scene", "method", "setting", "key", "aa", "aa_samples", "texture_filter", "runs", "median_ms",
              "min_ms", "flip", "psnr_db", "ssim", "workbench_aa", "psnr_vs_workbench_db", "flip_vs_workbench",
              "ssim_vs_workbench")


def write_csv(reports, path):
    tmp = f"{path}.tmp"
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_FIELDS)
        for rep in reports:
            for r in rep.results:
                m = r.method
                w.writerow([rep.name, m.family, m.setting, m.key, m.aa, m.samples, m.texture_filter,
                            len(r.times), _f(r.ms, 3), _f(1e3 * min(r.times), 3) if r.times else "",
                            _f(r.flip, 5), _f(r.psnr, 3), _f(r.ssim, 5), r.workbench_aa, _f(r.psnr_wb, 3),
                            _f(r.flip_wb, 5), _f(r.ssim_wb, 5)])
    os.replace(tmp, path)


TABLE_HEAD = ("| scene | method | setting | median ms | FLIP ↓ | PSNR dB ↑ | SSIM ↑ | PSNR vs Workbench dB "
              "(Workbench AA) |\n| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |")


def markdown_table(reports):
    lines = [TABLE_HEAD]
    for rep in reports:
        for r in rep.results:
            wb = f"{_f(r.psnr_wb, 2)} ({r.workbench_aa})" if r.workbench_aa and math.isfinite(r.psnr_wb) else ""
            method = "texture filter" if r.method.family == "FILTER" else r.method.family
            lines.append(f"| {rep.name} | {method} | {r.method.setting} | {_f(r.ms, 1)} | {_f(r.flip, 4)} | "
                         f"{_f(r.psnr, 2)} | {_f(r.ssim, 4)} | {wb} |")
    return "\n".join(lines)


def checks(reports):
    """The issue-4 'done when' checks that the report can decide: [(text, passed or None)]."""
    out = []
    for rep in reports:
        by = {r.method.key: r for r in rep.results}
        if rep.name not in ("thin_wires", "horizon_plane"):
            continue
        if "NONE" in by and "MSAA4" in by:
            n, m = by["NONE"], by["MSAA4"]
            ratio = m.ms / n.ms
            ok = m.flip < n.flip and ratio <= 1.6
            out.append((f"{rep.name}: MSAA 4x FLIP {m.flip:.4f} vs no AA {n.flip:.4f} "
                        f"(PSNR {m.psnr:.2f} vs {n.psnr:.2f} dB), time {m.ms:.1f} / {n.ms:.1f} ms = "
                        f"{ratio:.2f}x (limit 1.6x)", ok))
        if "TAA16" in by and "SSAA16" in by:
            t, s = by["TAA16"], by["SSAA16"]
            d = t.psnr - s.psnr
            out.append((f"{rep.name}: TAA 16 sub-frames PSNR {t.psnr:.2f} dB vs SSAA 4x4 {s.psnr:.2f} dB: "
                        f"{d:+.2f} dB (passes at ≥ −1 dB)", d >= -1.0))
        if rep.name == "horizon_plane" and all(k in by for k in ("NEAREST", "BILINEAR", "TRILINEAR")):
            tri, bi, ne = by["TRILINEAR"], by["BILINEAR"], by["NEAREST"]
            ok = tri.flip < bi.flip and tri.flip < ne.flip and tri.psnr > bi.psnr and tri.psnr > ne.psnr
            out.append((f"horizon_plane: trilinear FLIP {tri.flip:.4f} / PSNR {tri.psnr:.2f} dB vs bilinear "
                        f"{bi.flip:.4f} / {bi.psnr:.2f} dB and nearest {ne.flip:.4f} / {ne.psnr:.2f} dB", ok))
            if "ANISOTROPIC" in by:
                an = by["ANISOTROPIC"]
                ok = an.flip < tri.flip and an.psnr > tri.psnr
                out.append((f"horizon_plane: anisotropic FLIP {an.flip:.4f} / PSNR {an.psnr:.2f} dB / SSIM "
                            f"{an.ssim:.4f} vs trilinear {tri.flip:.4f} / {tri.psnr:.2f} dB / {tri.ssim:.4f}",
                            ok))
    return out


def write_markdown(reports, path, args, seconds, check_rows):
    scenes = ", ".join(f"`{r.name}` ({r.width}x{r.height}, {r.triangles} triangles)" for r in reports)
    lines = [
        "# Anti-aliasing and texture filtering: error against time",
        "",
        f"Generated by `python -m tessera_blender.report{_argv_text(args)}` (or `tessera report`) "
        f"in {seconds:.0f} s on {os.cpu_count()} cores (load average 1/5/15 min: {args.load_start} at the "
        f"start, {args.load_end} at the end; timings are medians because other work shares the machine); "
        f"scenes: {scenes}.",
        "",
        "Each scene is exported once from its .blend and rendered by `tessera.render` (Blinn-Phong, the "
        "file's Tessera shading settings). Time: median of "
        f"{args.runs} runs after a warm-up, `time.perf_counter` around `tessera.render`, methods "
        "interleaved. AA rows use the TRILINEAR texture filter; texture-filter rows have AA off.",
        "",
        "**All errors are measured on display-referred sRGB images** (linear colour over black, clamped "
        "to [0, 1], sRGB-encoded: Blender's Standard view). FLIP: mean LDR FLIP (`flip-evaluator`, 67 ppd), "
        "PSNR and SSIM: scikit-image, data range 1, against the ground truth "
        f"(`tessera.aa.render_ground_truth`: {args.gt_per_axis}x{args.gt_per_axis} stratified samples, box "
        "filter, texture lookups supersampled). *PSNR vs Workbench*: Tessera UNLIT at the row's settings "
        "against Workbench (Flat light, Texture colour, no shadows/cavity/outline/specular) at the matching "
        "`render_aa` shown in brackets (`compare.workbench_aa_for`: OFF, FXAA, or the count nearest twice "
        "the samples per pixel).",
        "",
        markdown_table(reports),
        "",
        "## Issue 4 checks",
        "",
    ]
    for text, ok in check_rows:
        lines.append(f"- {'PASS' if ok else 'FAIL'}: {text}")
    temporal = [r for r in reports if r.temporal]
    if temporal:
        lines += ["", "## Temporal stability", "",
                  f"A sub-pixel pan of {args.pan_frames} frames, {args.pan_step} px per frame in x (the "
                  "exported camera's image translated with `tessera.pipeline.jittered`), rendered with each "
                  f"method and as ground truth R_t ({args.gt_per_axis}x{args.gt_per_axis}). Flicker = mean "
                  "over frames and pixels of |(I_t − I_{t−1}) − (R_t − R_{t−1})| on the sRGB display images "
                  "(lower is steadier). TAA n renders each frame with `tessera.render` (n jittered sub-frames "
                  "accumulated per frame). *TAA history* is the real-time form, built in the report from "
                  f"`aa.halton_jitter` and `aa.taa_blend`: one sub-frame per frame ({TAA_HISTORY_PHASES} "
                  "Halton(2,3) phases), history shifted by the pan's exact motion (bilinear), YCoCg clip "
                  f"with strength = motion in pixels, current weight {taa.CURRENT_WEIGHT}, after "
                  f"{TAA_HISTORY_WARMUP} warm-up frames.", "",
                  "| scene | method | flicker ↓ | flicker / true change |", "| --- | --- | ---: | ---: |"]
        for rep in temporal:
            truth = rep.temporal["_truth"]
            for k, v in rep.temporal.items():
                if not k.startswith("_"):
                    lines.append(f"| {rep.name} | {k} | {v:.5f} | {v / truth:.3f} |")
            lines.append(f"| {rep.name} | *(true change, mean \\|R_t − R_{{t−1}}\\|)* | {truth:.5f} | 1 |")
        lines += ["", "![temporal stability](temporal_stability.png)"]
    lines += ["", "## Charts and crops", ""]
    for rep in reports:
        lines += [f"### {rep.name}", "", f"![{rep.name}: error against time]({rep.name}_error_vs_time.png)", "",
                  f"![{rep.name}: crops at equal cost]({rep.name}_crops.png)", ""]
        gt = "from the cache" if rep.gt_cached else f"{rep.gt_seconds:.1f} s"
        lines.append(f"Ground truth: {gt}.")
        for n in rep.notes:
            lines.append(f"Note: {n}")
        lines.append("")
    tmp = f"{path}.tmp"
    with open(tmp, "w") as fh:
        fh.write("\n".join(lines).rstrip() + "\n")
    os.replace(tmp, path)


def _argv_text(args):
    return "".join(f" {a}" for a in args.argv) if args.argv else ""


def print_table(reports):
    log(f"{'scene':<16} {'method':<14} {'setting':<14} {'ms':>8} {'FLIP':>8} {'PSNR':>7} {'SSIM':>7} "
        f"{'PSNR/WB':>8} {'WB AA':>5}")
    for rep in reports:
        for r in rep.results:
            log(f"{rep.name:<16} {r.method.family:<14} {r.method.setting:<14} {_f(r.ms, 1):>8} "
                f"{_f(r.flip, 4):>8} {_f(r.psnr, 2):>7} {_f(r.ssim, 4):>7} {_f(r.psnr_wb, 2):>8} "
                f"{r.workbench_aa:>5}")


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
        raise ReportError(f"unknown method(s) {', '.join(unknown)}; known: {', '.join(BY_KEY)}")
    selected = [BY_KEY[k] for k in dict.fromkeys(k.upper() for k in args.methods)]
    selected.sort(key=METHODS.index)
    if args.runs < 1:
        raise ReportError("--runs must be at least 1")
    if args.pan_frames < 2 and args.temporal_scenes:
        raise ReportError("--pan-frames must be at least 2")
    if args.gt_per_axis < 1:
        raise ReportError("--gt-per-axis must be at least 1")
    if not args.scenes:
        raise ReportError("--scenes is empty")
    args.blends = args.blends or default_blends_dir()
    for name in args.scenes:
        resolve_blend(name, args.blends)
    args.temporal_scenes = {pathlib.Path(n).stem for n in args.temporal_scenes}
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for mod in ("flip_evaluator", "skimage", "matplotlib"):
        try:
            __import__(mod)
        except ImportError:
            raise ReportError(f"the report needs flip-evaluator, scikit-image and matplotlib "
                              f"(pip install -r requirements/blender.txt); missing: {mod}") from None
    compare.ensure_registered()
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
        log("issue 4 checks:")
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
    return compare.run_command("report", run, args, input_errors=(ReportError,))


if __name__ == "__main__":
    sys.exit(main())
