"""The AA study's figures: error against time with its Pareto front, crops at equal cost with
their FLIP maps, and the temporal-stability bars (matplotlib, Agg backend)."""
from __future__ import annotations

import math
import os

import numpy as np

from .aa_results import CROP, FAMILY_COLORS, SceneReport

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


