"""The plan: every decision of a render has a stage, a reason and its facts, and the
report's text is rendered from them."""
import numpy as np

import tessera
from tessera.demo import demo_scene, demo_settings
from tessera.plan import PROSE, Decision, Reason, Stage, prose

W, H = 48, 32
RENDERS = (dict(), dict(color=False, passes=("mesh",)), dict(lighting="UNLIT"), dict(shading="GOURAUD"),
           dict(shading="FLAT", aa="MSAA", aa_samples=4, passes=("distance", "position", "mist", "vector",
                                                                 "cryptomatte_object")),
           dict(aa="TAA", aa_samples=2))


def _plans():
    return [tessera.render(demo_scene(W, H), demo_settings(W, H, **kw)).report.plan for kw in RENDERS]


def test_every_decision_of_the_pipeline_has_its_own_text_from_its_facts():
    for plan in _plans():
        for decision in plan:
            assert isinstance(decision.stage, Stage) and isinstance(decision.reason, Reason), decision
            if decision.note:      # a step outside the pipeline (the second rasterizations, FXAA, SSAA)
                continue
            assert (decision.step, decision.reason) in PROSE or decision.reason is Reason.NOT_REQUESTED, decision
            assert decision.detail == prose(decision)


def test_ran_and_skipped_are_the_reasons():
    for plan in _plans():
        for decision in plan:
            assert decision.ran == decision.reason.runs


def test_the_plan_says_why_each_step_was_left_out():
    only = tessera.render(demo_scene(W, H), demo_settings(W, H, color=False, passes=("mesh",))).report.plan
    assert only.reason("lighting") is Reason.PASSES_ONLY and only.reason("texture") is Reason.PASSES_ONLY
    assert only.facts("texture")["textured"] == 1 and only.facts("passes only")["passes"] == ("mesh",)
    assert only.reason("depth pass") is Reason.NOT_REQUESTED and only.reason("per-sample buffers") is Reason.ONE_SAMPLE
    scene = demo_scene(W, H)
    scene.lights = []
    assert tessera.render(scene, demo_settings(W, H)).report.plan.reason("light loop") is Reason.NO_LIGHTS
    unlit = tessera.render(demo_scene(W, H), demo_settings(W, H, lighting="UNLIT")).report.plan
    assert unlit.reason("lighting") is Reason.UNLIT and unlit.decision("light loop") is None


def test_the_text_follows_the_facts():
    decision = Decision("setup", Stage.SETUP, Reason.ALWAYS,
                        dict(on_screen=7, degenerate=2, culled=1, offscreen=0))
    assert decision.detail == "7 on screen, 2 zero-area after snapping, 1 back faces culled, 0 off screen"
    decision.facts["degenerate"] = 3
    assert "3 zero-area" in decision.detail


def test_the_stages_facts_count_what_the_frame_shows():
    frame = tessera.render(demo_scene(W, H), demo_settings(W, H, passes=("mesh",)))
    plan = frame.report.plan
    assert plan.facts("transform")["triangles"] == sum(len(m.triangles) for m in demo_scene(W, H).meshes)
    assert plan.facts("raster+shade")["covered"] == int(np.count_nonzero(frame.mesh >= 0))
    assert plan.facts("bin")["tiles"] == 1 and plan.decision("bin").stage is Stage.BIN


def test_the_report_as_plain_data_is_json():
    import json
    frame = tessera.render(demo_scene(W, H), demo_settings(W, H, aa="MSAA", aa_samples=4,
                                                            passes=("mist", "cryptomatte_object")))
    record = json.loads(json.dumps(frame.report.record()))
    specular = next(s for s in record["stages"] if s["step"] == "specular")
    assert specular == dict(step="specular", stage="resolve", ran=False, reason="NO_SPECULAR", seconds=0.0,
                           facts={"materials": ["floor"]}, detail="k_s = 0 for materials ['floor']")
    assert record["counters"]["triangles"] == frame.report.counters["triangles"]
