"""bench/llvmpipe.py's logic that is not timing: the target verdicts, the figures page's splice, the (g) scene
as stated, and the floor model's arithmetic. No timing is asserted."""
import sys
from pathlib import Path

import numpy as np
import pytest

import tessera

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))

from llvmpipe_bench import floor, readme, scenes, targets  # noqa: E402
from llvmpipe_bench.measure import Result, ThreadResult  # noqa: E402


def result(case, tessera_ms, gl_ms, psnr, counters=None):
    return Result(case, tessera_ms, gl_ms, 1.0, psnr, dict.fromkeys(("transform", "clip", "setup", "bin",
                                                                        "raster+shade"), 1.0),
                  0.5, 3, (0.0, 0.0), counters or {})


@pytest.fixture(scope="module")
def fill():
    return scenes.fill_case(key="c1", label="(c) fill 10k, no AA", samples=1)


# ---- verdicts -------------------------------------------------------------------------------------

def test_ratio_verdicts_at_and_around_the_target():
    assert targets.ratio_ok(0.5, 0.5) and targets.ratio_ok(0.1, 0.2)
    assert not targets.ratio_ok(0.5001, 0.5)
    assert not targets.ratio_ok(None, 0.5) and not targets.ratio_ok(float("nan"), 0.5)
    assert targets.psnr_ok(35.0) and not targets.psnr_ok(34.99) and not targets.psnr_ok(None)


def test_a_fast_row_with_a_different_image_fails(fill):
    fast_same = targets.ratio_row("x", "c1", 10.0, 40.0, 60.0)
    fast_other = targets.ratio_row("x", "c1", 10.0, 40.0, 30.0)
    slow_same = targets.ratio_row("x", "c4", 40.0, 100.0, 60.0)   # 0.4 > 0.3
    assert (fast_same.passed, fast_other.passed, slow_same.passed) == (True, False, False)
    assert fast_other.ok is True   # the ratio itself holds; the PSNR column is what fails
    assert fast_same.cells()[-1] == "PASS" and fast_other.cells()[-1] == "FAIL"


def test_every_issue_row_is_listed_with_its_target(fill):
    by_key = {k: result(fill, 10.0, 100.0, 50.0) for k in targets.TARGET_RATIO}
    th = ThreadResult(fill, {1: 20.0, 2: 12.0}, {1: 50.0, 2: 30.0}, 40.0, 1.0, 3, (0, 0), 0.0)
    f = floor.Floor("(b)", 30.0, 100.0, 20.0, 15.0, 80.0, 60.0)
    rows = targets.target_rows(by_key, {"c1": th}, [f])
    targets_by_name = {r.name: r.target for r in rows}
    assert len(rows) == len(targets.TARGET_RATIO) + 1 + 1 + 1      # + 1 vs 1, floor, bpy
    assert [r.target for r in rows[:len(targets.ROW_ORDER) + 1]].count("<= 0.2") == 1   # (b)
    one = next(r for r in rows if r.name.endswith("1 thread vs 1"))
    assert one.target == "<= 0.5" and one.passed is True and one.measured.startswith("0.400")
    assert targets_by_name["(b): floor / Tessera"] == ">= 30 %"
    assert next(r for r in rows if r.name.startswith("(b): floor")).passed is True
    assert rows[-1].passed is None and "blender_f12" in rows[-1].measured
    assert targets.summary(rows) == f"{len(rows) - 1} of {len(rows) - 1} targets pass"


def test_no_anisotropic_filter_is_said_not_failed(fill):
    by_key = {k: result(fill, 10.0, 100.0, 50.0) for k in targets.TARGET_RATIO if k != "ea"}
    rows = targets.target_rows(by_key, {}, [], aniso_note="llvmpipe offers no anisotropic filtering")
    row = next(r for r in rows if r.name == "(e) anisotropic")
    assert row.passed is None and "no anisotropic" in row.measured


def test_tables_have_one_line_a_row(fill):
    rows = [targets.ratio_row("(a)", "a", 60.0, 100.0, 40.0), targets.ratio_row("(b)", "b", 10.0, 100.0, 20.0)]
    text, md = targets.format_text(rows), targets.format_markdown(rows)
    assert len(text.splitlines()) == 3 and len(md.splitlines()) == 4
    assert "FAIL" in text.splitlines()[1] and "≤ 0.5" in md and "20.0 FAIL" in md


# ---- the figures' splice -------------------------------------------------------------------------------

def section(body):
    return f"{readme.BEGIN}\n{body}\n{readme.END}"


def test_splice_keeps_the_text_outside_the_markers():
    before = "# Tessera\n\nintro\n\n### Against llvmpipe\n\n"
    after = "\n\n### What helped, and what did not\n\n| change | before | after |\n"
    old = before + section("old figures") + after
    new = readme.splice(old, section("new figures\n| a | b |"))
    assert new == before + section("new figures\n| a | b |") + after
    assert readme.splice(new, section("new figures\n| a | b |")) == new


def test_splice_refuses_missing_or_crossed_markers():
    with pytest.raises(ValueError, match="END marker .* missing"):
        readme.splice(f"x {readme.BEGIN} y", section("z"))
    with pytest.raises(ValueError, match="before its BEGIN"):
        readme.splice(f"{readme.END} {readme.BEGIN}", section("z"))
    with pytest.raises(ValueError, match="generated section"):
        readme.splice(section("old"), "no markers here")


def test_update_readme_takes_the_section_from_results_md(tmp_path):
    results = tmp_path / "results.md"
    results.write_text("# Tessera against llvmpipe\n\n" + section("table") + "\n\n## Scenarios\n")
    doc = tmp_path / "README.md"
    doc.write_text("top\n" + section("stale") + "\nbottom\n")
    readme.update_readme(str(results), str(doc))
    assert doc.read_text() == "top\n" + section("table") + "\nbottom\n"


def test_the_figures_page_has_one_generated_section():
    text = (Path(__file__).resolve().parent.parent / "docs" / "perf" / "README.md").read_text()
    b, e = readme._bounds(text, "docs/perf/README.md")
    assert "## The 3D view against Workbench's viewport" in text[e:]   # the splice ends where it should


# ---- the (g) scene ------------------------------------------------------------------------------------

def test_donut_scene_is_as_stated():
    case = scenes.donut_case(key="g1", label="(g)")
    assert case.triangles == scenes.DONUT_TRIANGLES == sum(len(m.triangles) for m in case.scene.meshes)
    assert 45_000 <= case.triangles <= 55_000
    assert len(case.scene.lights) == 2 and all(m.texture is not None for m in case.scene.materials)
    assert [d.material for d in case.draws] == [0, 1]
    # coverage at a quarter of the resolution (the same view): alpha > 0 where a surface is
    frame = tessera.render(case.scene, tessera.RenderSettings(480, 270, background=(0, 0, 0, 0)))
    covered = float((frame.color[..., 3] > 0).mean())
    assert scenes.DONUT_COVERAGE[0] <= covered <= scenes.DONUT_COVERAGE[1], covered


def test_torus_is_closed_and_faces_outwards():
    m = scenes.torus_mesh(segments=24, sides=12)
    p, t = m.positions.astype(np.float64), m.indices
    face = np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])
    assert (np.einsum("ij,ij->i", face, m.normals[t].mean(axis=1)) > 0).all()
    # closed once the seam's duplicate vertices are merged: every edge has two triangles
    _, merged = np.unique(np.round(p, 6), axis=0, return_inverse=True)
    e = np.sort(merged.ravel()[t][:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert (counts == 2).all()


def test_case_specs_rebuild_the_same_case():
    case = scenes.donut_case(key="g4", label="(g) MSAA", samples=4)
    again = scenes.build(case.spec)
    assert again.samples == 4 and again.label == case.label
    assert np.array_equal(again.draws[0].mesh.positions, case.draws[0].mesh.positions)
    with pytest.raises(ValueError, match="unknown case builder"):
        scenes.build(("no_such_case", {}))


# ---- the floor ------------------------------------------------------------------------------------------

def test_floor_adds_compute_and_memory(fill):
    m = floor.Machine(clock_hz=2e9, bandwidth=10e9, cores=2)
    shades = samples = fill.width * fill.height
    r = result(fill, 100.0, 40.0, 60.0, dict(shades=shades, samples_written=samples, raster_cpu_ms=50.0,
                                             shade_cpu_ms=70.0))
    f = floor.floor_of(r, m, threads=2)
    per_cycle = floor.LANES * floor.VECTOR_OPS_PER_CYCLE
    compute = ((floor.shade_ops(1) * shades + floor.SAMPLE_OPS * samples) / per_cycle
               + (floor.TRIANGLE_OPS * fill.triangles + floor.VERTEX_OPS * 72 * 72) / per_cycle) / (2e9 * 2)
    memory = (16 * shades + fill.scene_bytes) / 10e9
    assert f.floor_ms == pytest.approx(1e3 * (compute + memory))
    assert f.tessera_cycles_per_pixel == pytest.approx(0.120 * 2e9 / shades)
    assert f.fraction == pytest.approx(f.floor_ms / 100.0)
    assert f.ok == (f.fraction >= 0.3)
    # a textured scene is outside the model
    with pytest.raises(ValueError, match="untextured"):
        floor.floor_of(result(scenes.donut_case(key="g1", label="g"), 1, 1, 1, r.counters), m, 2)


def test_clock_is_read_from_cpuinfo(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\ncpu MHz\t\t: 2000.000\nprocessor\t: 1\ncpu MHz\t\t: 3000.000\n")
    assert floor.clock_hz(str(info)) == pytest.approx(2.5e9)
    info.write_text("processor\t: 0\n")
    with pytest.raises(RuntimeError, match="cpu MHz"):
        floor.clock_hz(str(info))


# ---- the one-thread llvmpipe child ------------------------------------------------------------------------

def test_gl_child_runs_one_llvmpipe_thread_and_draws_what_tessera_draws(tmp_path):
    pytest.importorskip("moderngl")
    from llvmpipe_bench.gl_child import GLChild
    from llvmpipe_bench.measure import psnr
    case = scenes.sphere_case(key="t", label="small sphere", rings=12, size=(160, 90), samples=4)
    child = GLChild(str(Path(__file__).resolve().parent.parent / "bench" / "llvmpipe.py"), threads=1)
    try:
        assert child.threads == 1
        child.prepare(case)                      # rebuilt in the child from case.spec alone
        total, read, cpu = child.render()
        assert 0 < read <= total and cpu >= 0
        image = child.image(str(tmp_path / "one.npy"))
    finally:
        child.close()
    assert child.proc.returncode == 0
    frame = tessera.render(case.scene, case.settings(threads=1))
    assert image.shape == (90, 160, 4)
    assert psnr(frame.color, image) >= targets.PSNR_MIN


def test_the_generated_section_holds_the_target_table(fill):
    from llvmpipe_bench.report import readme_section
    rows = [targets.ratio_row("(c) fill 10k, no AA", "c1", 20.0, 50.0, 60.0)]
    info = dict(machine=floor.Machine(2.4e9, 1.5e10, 2), cpu="CPU", cores=2, avx2=True, load_start=(1.0, 1, 1),
                load_end=(2.0, 1, 1), gl_renderer="llvmpipe", gl_version="4.5", build="kernels", runs=5,
                busy_note="")
    text = readme_section(info, rows, [], "", 80.0, False, "docs/perf")
    assert readme.section(text) == text
    assert targets.format_markdown(rows) in text and "--out docs/perf" in text and "--quick" not in text
    assert "1 of 1 targets pass" in text
