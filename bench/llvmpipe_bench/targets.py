"""The speed targets against llvmpipe: one row each, with its target, what was measured and PASS/FAIL.

A ratio row passes when Tessera's time over llvmpipe's is at most its target;
every ratio row also carries the PSNR check (>= PSNR_MIN dB between the two
images: both did the same work), shown in its own column. The row's verdict is
PASS only when both hold. A floor row passes when the floor is at least
TARGET_FRACTION of Tessera's time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from .floor import TARGET_FRACTION

PSNR_MIN = 35.0
# Tessera / llvmpipe at most this, by scenario key (the same with one thread on each side)
TARGET_RATIO = {"a": 0.5, "b": 0.2, "c1": 0.5, "c4": 0.3, "d": 0.5, "e": 0.5, "ea": 0.5, "s": 0.5,
                "g1": 0.5, "g4": 0.3}
ROW_ORDER = ("a", "b", "c1", "c4", "d", "e", "ea", "s", "g1", "g4")
BLENDER_NOTE = "bpy.ops.render.render(), Tessera / Workbench <= 1/3: measured by bench/blender_f12.py"


def ratio_ok(ratio: Optional[float], target: float) -> bool:
    return ratio is not None and math.isfinite(ratio) and ratio <= target


def psnr_ok(psnr: Optional[float]) -> bool:
    return psnr is not None and psnr >= PSNR_MIN


def verdict(ok: Optional[bool]) -> str:
    return "-" if ok is None else ("PASS" if ok else "FAIL")


@dataclass
class TargetRow:
    name: str
    target: str
    measured: str
    ok: Optional[bool]              # the target itself; None: not measured here
    psnr: Optional[float] = None    # ratio rows only

    @property
    def passed(self) -> Optional[bool]:
        if self.ok is None:
            return None
        return self.ok and (self.psnr is None or psnr_ok(self.psnr))

    def cells(self) -> list:
        q = "" if self.psnr is None else f"{self.psnr:.1f} {verdict(psnr_ok(self.psnr))}"
        return [self.name, self.target, self.measured, q, verdict(self.passed)]


def ratio_row(name: str, key: str, tessera_ms: float, gl_ms: float, psnr: Optional[float]) -> TargetRow:
    target = TARGET_RATIO[key]
    ratio = tessera_ms / gl_ms if gl_ms else None
    shown = "-" if ratio is None else f"{ratio:.3f} ({tessera_ms:.1f} / {gl_ms:.1f} ms)"
    return TargetRow(name, f"<= {target}", shown, ratio_ok(ratio, target), psnr)


def target_rows(results: dict, threads: dict, floors: list, aniso_note: str = "") -> list:
    """results: Result by key (two threads on each side); threads: ThreadResult by key; floors: Floor
    objects; aniso_note: why there is no anisotropic result (empty when there is one)."""
    rows = []
    for key in ROW_ORDER:
        if key in results:
            r = results[key]
            rows.append(ratio_row(r.case.label, key, r.tessera_ms, r.gl_ms, r.psnr))
        elif key == "ea":
            rows.append(TargetRow("(e) anisotropic", f"<= {TARGET_RATIO['ea']}", aniso_note or "not run", None))
        if key in threads:
            th = threads[key]
            rows.append(ratio_row(f"{th.case.label}, 1 thread vs 1", key, th.tessera_ms[1], th.gl_ms[1],
                                  th.psnr_one))
    for f in floors:
        rows.append(TargetRow(f"{f.label}: floor / Tessera", f">= {100 * TARGET_FRACTION:.0f} %",
                              f"{100 * f.fraction:.1f} % ({f.floor_ms:.1f} / {f.tessera_ms:.1f} ms; "
                              f"{f.cycles_per_pixel:.1f} / {f.tessera_cycles_per_pixel:.0f} cycles a pixel, "
                              f"{f.cycles_per_triangle:.1f} / {f.tessera_cycles_per_triangle:.0f} a triangle)",
                              f.ok))
    rows.append(TargetRow(BLENDER_NOTE.split(":")[0], "<= 1/3", "bench/blender_f12.py", None))
    return rows


HEADINGS = ["row", "target", "measured", f"PSNR dB (>= {PSNR_MIN:.0f})", "verdict"]


def format_text(rows: list) -> str:
    table = [HEADINGS] + [r.cells() for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(HEADINGS))]
    return "\n".join("  " + "  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in table)


def format_markdown(rows: list) -> str:
    def line(cells):
        return "| " + " | ".join(c.replace("<=", "≤").replace(">=", "≥") or " " for c in cells) + " |"
    return "\n".join([line(HEADINGS), "| --- | --- | --- | --- | --- |"] + [line(r.cells()) for r in rows])


def summary(rows: list) -> str:
    judged = [r for r in rows if r.passed is not None]
    return f"{sum(r.passed for r in judged)} of {len(judged)} targets pass"
