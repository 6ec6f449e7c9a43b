"""The engine's own split of an F12 (addon/timings.py): memory budget, export,
core render and result write, one record per view layer of the last render,
placed on the caller's perf_counter clock. No timing is asserted, only that
each phase is recorded where it ran and nowhere else."""
import importlib
import time

import bpy
import pytest


@pytest.fixture
def timings(tessera_addon):
    return importlib.import_module(tessera_addon + ".addon.timings")


def add_cube(scene):
    bpy.ops.mesh.primitive_cube_add(size=2, location=(0, 0, 1))
    light = bpy.data.objects.new("Light", bpy.data.lights.new("Light", "POINT"))
    light.location = (3, -4, 5)
    scene.collection.objects.link(light)


def test_a_render_records_each_phase_on_the_callers_clock(clean_scene, timings, capsys):
    add_cube(clean_scene)
    before = time.perf_counter()
    assert bpy.ops.render.render() == {"FINISHED"}
    after = time.perf_counter()
    (record,) = timings.last_render()
    assert record.layer == clean_scene.view_layers[0].name
    assert record.completed
    assert before <= record.started < record.finished <= after
    assert tuple(record.phases) == timings.PHASES
    assert all(seconds > 0 for seconds in record.phases.values())
    assert tuple(record.phases_cpu) == timings.PHASES and all(s >= 0 for s in record.phases_cpu.values())
    assert record.phases_cpu["export"] > 0
    assert sum(record.phases.values()) <= record.seconds
    assert "read topology" in record.export_steps                 # the export's own steps
    assert "raster+shade" in record.core_stages                   # the core report's stages
    assert sum(record.core_stages.values()) <= record.phases["core render"]
    assert record.core_counters["triangles"] == 12 and record.core_counters["shade_cpu_ms"] >= 0
    out = capsys.readouterr().out
    assert f"Tessera: {record.layer}: " in out and "result write" in out


def test_each_view_layer_has_one_record_and_a_new_render_replaces_them(clean_scene, timings):
    add_cube(clean_scene)
    clean_scene.view_layers.new("Second")
    assert bpy.ops.render.render() == {"FINISHED"}
    first = timings.last_render()
    assert [r.layer for r in first] == [layer.name for layer in clean_scene.view_layers]
    assert first[0].finished <= first[1].started
    assert bpy.ops.render.render() == {"FINISHED"}
    second = timings.last_render()
    assert len(second) == 2 and second[0].started > first[1].finished


def test_a_failed_render_is_recorded_as_not_completed(clean_scene, timings):
    add_cube(clean_scene)
    assert bpy.ops.render.render() == {"FINISHED"}
    clean_scene.render.resolution_x, clean_scene.render.resolution_y = 1920, 1080
    clean_scene.tessera.memory_budget = 0.001        # 1 MiB: less than the frame's buffers
    with pytest.raises(RuntimeError, match="[Mm]emory"):
        bpy.ops.render.render()
    (record,) = timings.last_render()                # the failed render's, not the first one's
    assert not record.completed and record.finished >= record.started
    assert list(record.phases) == ["memory budget"]  # it failed there: nothing after it ran


def test_an_unknown_phase_is_refused(timings):
    record = timings.RenderTimings(layer="x")
    with pytest.raises(ValueError, match="unknown render phase 'shading'"):
        with record.phase("shading"):
            pass
