"""``tessera report`` (``tessera_tools.aa_study``): the AA / texture-filter study, run as a user runs it, small.

The study runs in a child process of this interpreter (which has bpy) on one
sample scene at 96x72 with five methods, one timed run and a three-frame pan,
into a temporary folder, so nothing here touches this session's Blender state
or docs/report/. The tools are installed editable from this checkout, so the
child runs the code under review.
"""
import csv
import math
import pathlib
import subprocess
import sys

import numpy as np
import OpenImageIO as oiio
import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
METHODS = ("NONE", "MSAA4", "SSAA4", "TAA4", "FXAA")
COLUMNS = ("scene", "method", "setting", "median_ms", "flip", "psnr_db", "ssim", "workbench_aa",
           "psnr_vs_workbench_db")
STUDY = (sys.executable, "-m", "tessera_tools.aa_study")
pytestmark = pytest.mark.slow   # the module's fixture runs the study (about 10 s)

# the report's own dependencies, pinned in requirements/blender.txt: a missing one is a failure
import flip_evaluator  # noqa: E402,F401
import matplotlib  # noqa: E402,F401
import skimage  # noqa: E402,F401


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    cache = tmp_path_factory.mktemp("cache")
    args = ["--scenes", "thin_wires", "--size", "96x72", "--runs", "1", "--methods", ",".join(METHODS),
            "--pan-frames", "3", "--temporal-scenes", "thin_wires", "--out", str(out / "docs"),
            "--cache", str(cache)]
    proc = subprocess.run([*STUDY, *args], cwd=REPO, capture_output=True,
                          text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    return out / "docs", proc.stdout


def _rows(folder):
    with open(folder / "results.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_csv_has_one_row_per_method_with_finite_values(report):
    folder, _ = report
    rows = _rows(folder)
    assert sorted(r["key"] for r in rows) == sorted(METHODS)   # one row each, in the report's own order
    assert all(r["scene"] == "thin_wires" for r in rows)
    for col in COLUMNS:
        assert col in rows[0], col
    for r in rows:
        for col in ("median_ms", "flip", "psnr_db", "ssim", "psnr_vs_workbench_db"):
            v = float(r[col])
            assert math.isfinite(v), (r["key"], col, r[col])
        assert float(r["median_ms"]) > 0
        assert 0 <= float(r["flip"]) <= 1
        assert -1 <= float(r["ssim"]) <= 1
    wb = {r["key"]: r["workbench_aa"] for r in rows}
    assert wb["NONE"] == "OFF" and wb["FXAA"] == "FXAA"
    assert wb["MSAA4"] not in ("OFF", "FXAA")


def test_msaa4_beats_no_aa_on_thin_wires(report):
    folder, _ = report
    by = {r["key"]: r for r in _rows(folder)}
    assert float(by["MSAA4"]["flip"]) < float(by["NONE"]["flip"])
    assert float(by["MSAA4"]["psnr_db"]) > float(by["NONE"]["psnr_db"])


def test_pngs_exist_and_open(report):
    folder, _ = report
    for name in ("thin_wires_error_vs_time.png", "thin_wires_crops.png", "temporal_stability.png"):
        path = folder / name
        assert path.is_file(), name
        buf = oiio.ImageBuf(str(path))
        assert not buf.has_error, buf.geterror()
        spec = buf.spec()
        assert spec.width >= 200 and spec.height >= 150, (name, spec.width, spec.height)
        px = np.asarray(buf.get_pixels(oiio.FLOAT))
        assert px.std() > 0.01, f"{name} is one flat colour"


def test_markdown_has_table_checks_and_temporal_rows(report):
    folder, stdout = report
    text = (folder / "results.md").read_text()
    assert ("| scene | method | setting | median ms | FLIP ↓ | PSNR dB ↑ | SSIM ↑ | PSNR vs Workbench dB "
            "(Workbench AA) |") in text
    assert "display-referred sRGB" in text
    assert text.count("| thin_wires |") >= len(METHODS)
    assert "## Temporal stability" in text and "| thin_wires | TAA history |" in text
    assert "thin_wires: MSAA 4x FLIP" in text
    assert "![thin_wires: error against time](thin_wires_error_vs_time.png)" in text
    # stdout: progress, the table, the total time
    assert "[thin_wires] ground truth" in stdout
    assert "total " in stdout.strip().splitlines()[-1]


def test_bad_method_is_a_usage_error(tmp_path):
    proc = subprocess.run([*STUDY, "--methods", "NONE,BOGUS", "--out",
                           str(tmp_path)], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "BOGUS" in proc.stderr


def test_pareto_front_and_window_helpers():
    from tessera_tools import aa_figures, aa_results   # neither imports bpy nor the add-on
    front = aa_figures.pareto([(1, 0.5, "a"), (2, 0.6, "b"), (3, 0.2, "c"), (4, 0.3, "d"), (5, 0.1, "e")])
    assert [p[2] for p in front] == ["a", "c", "e"]
    err = np.zeros((50, 60))
    err[30:40, 12:20] = 1
    y, x, size = aa_figures.best_window(err, 16)
    assert size == 16 and y <= 30 and y + 16 >= 40 and x <= 12 and x + 16 >= 20
    img = np.zeros((4, 5, 3), np.float32)
    img[:, 2] = 1
    moved = aa_results.shift_image(img, 0.25, 0.0)
    assert np.allclose(moved[0, :, 0], [0, 0, 0.75, 0.25, 0])


def test_tessera_report_help_runs_the_blender_side():
    import subprocess
    out = subprocess.run([sys.executable, "-m", "tessera", "report", "--help"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "--scenes" in out.stdout and "--runs" in out.stdout
