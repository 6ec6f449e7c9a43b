"""The render engine: Blender's depsgraph in, core's frame out.

It only translates: export.export_scene turns Blender's data into a
tessera.Scene, tessera.render does the work, result.write_frame copies the
frame into Blender's render result. Blender calls render() once per view
layer, with that layer's depsgraph (its visible collections, holdouts and
passes); each view of a multi-view (stereo) render is rendered here from the
camera Blender gives that view, into its own result view.

Errors reach the user once, as an ERROR report, never as a traceback in the
UI. An interrupt (Ctrl-C in Blender as a Python module, where it arrives as
KeyboardInterrupt) is a cancel: nothing is written.
"""
import copy
import time
import traceback

import bpy

import tessera

from . import cryptomatte, taa_history, timings
from .export.texture_cache import TEXTURES
from .passes import core_passes, planes as pass_planes, register_passes, unsupported_warning
from .properties import samples_for
from .result import stamp_fields, write_frame
from .settings import render_settings


# TAA histories carried between frames (scene.tessera.taa_carry_history), by
# scene datablock and view layer: see taa_history.
_taa_histories = taa_history.HISTORIES


class TesseraRenderEngine(bpy.types.RenderEngine):
    bl_idname = "TESSERA"
    # Callables told of each frame rendered, (core frame, core scene, export, view layer
    # name, view name), before it goes into Blender's result: the way a headless script
    # (tessera_tools.render_frames) has core's own arrays without reading them back from
    # Blender. A listener that returns True takes the frame: Blender's result is then left
    # unfilled. On the class, so that a script finds the list of the engine Blender runs
    # (session.registered_engine), whichever copy of the add-on registered it.
    frame_listeners: list = []
    bl_label = "Tessera"
    bl_use_preview = False
    bl_use_postprocess = True
    # Material and world node trees are Blender's own. Material Preview shading
    # uses Eevee (that is all bl_use_eevee_viewport means); Rendered shading is
    # Tessera's own, through view_update and view_draw.
    bl_use_shading_nodes_custom = False
    bl_use_eevee_viewport = True

    # From Blender 4.4 the engine must pass its arguments on; 4.2 accepts the same.
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._viewport = None

    def __del__(self):
        # Blender frees the engine when the view leaves Rendered mode, the area
        # closes or the file changes: the worker stops at its next cancel point.
        viewport = getattr(self, "_viewport", None)
        if viewport is not None:
            viewport.close()

    def view_update(self, context, depsgraph):
        try:
            if self._viewport is None:
                from .viewport.session import ViewportSession  # noqa: PLC0415 - keeps registration light
                self._viewport = ViewportSession()
            self._viewport.update(depsgraph)
        except Exception as e:  # noqa: BLE001 - the UI must never see a traceback
            traceback.print_exc()
            self.update_stats("", f"Tessera: unexpected {type(e).__name__}: {e} (details in the console)")

    def view_draw(self, context, depsgraph):
        try:
            if self._viewport is None:
                self.view_update(context, depsgraph)
            self._viewport.draw(self, context, depsgraph)
        except Exception as e:  # noqa: BLE001
            traceback.print_exc()
            self.update_stats("", f"Tessera: unexpected {type(e).__name__}: {e} (details in the console)")

    def render(self, depsgraph):
        from .export.budget import reworded  # noqa: PLC0415 - keeps registration light

        self._result_bytes = 0
        self._timings = timings.start(depsgraph.view_layer.name, new_render=not hasattr(self, "_timings"))
        textures = TEXTURES.begin()   # what a failed or cancelled render read is not kept
        finished = False
        try:
            self._render(depsgraph)
            finished = not self.test_break()
            if finished:
                textures.commit()
        except tessera.RenderCancelled:
            pass  # Blender discards the result of a cancelled render
        except KeyboardInterrupt:
            self._fail("render interrupted (Ctrl-C): nothing was written")
        except tessera.MemoryBudgetError as e:
            self._fail(reworded(e, self._result_bytes))
        except (ValueError, MemoryError) as e:
            self._fail(str(e))
        except Exception as e:  # noqa: BLE001 - the UI must never see a traceback
            traceback.print_exc()
            self._fail(f"unexpected {type(e).__name__}: {e} (details in the console)")
        finally:
            textures.close()
            self._timings.finished, self._timings.completed = time.perf_counter(), finished
            if not finished:   # a failed or cancelled frame breaks the sequence
                taa_history.forget(depsgraph.scene, depsgraph.view_layer)

    def _fail(self, message):
        # An ERROR report alone: Blender prints it once, shows it in the UI, fails
        # the render operator (RuntimeError in a script) and writes no file.
        # error_set() would print it a second time and, alone, lets Blender
        # write the empty result.
        self.report({'ERROR'}, f"Tessera: {message}")

    def _views(self, layer_name):
        """The result views this render fills: ("",) unless multi-view is on."""
        probe = self.begin_result(0, 0, 1, 1, layer=layer_name)
        try:
            return tuple(v.name for v in probe.views) or ("",)
        finally:
            self.end_result(probe, cancel=True)

    def _render(self, depsgraph):
        from .export import export_scene  # noqa: PLC0415 - keeps registration light
        from .export import budget as _budget  # noqa: PLC0415
        from .export.camera import view_camera  # noqa: PLC0415

        scene = depsgraph.scene
        props = scene.tessera
        view_layer = depsgraph.view_layer
        passes = core_passes(view_layer)
        views = self._views(view_layer.name)
        timed = self._timings
        self.update_stats("", f"Tessera | {view_layer.name} | checking the memory budget")
        with timed.phase("memory budget"):
            probe = _budget.probe_settings(scene, props, passes, samples_for(props.aa, props.aa_samples)[0])
            budget = _budget.budget_bytes(props)
            self._result_bytes = _budget.check_before_export(depsgraph, probe, budget, len(views))
        self.update_stats("", f"Tessera | {view_layer.name} | exporting scene")
        with timed.phase("export"):
            # Diffuse Color shows the textures, even in a passes-only render
            textures = not props.passes_only or "diffuse_color" in passes
            exported = export_scene(depsgraph, cancel=self.test_break, textures=textures,
                                    status=lambda text: self.update_stats("", text))
            if "vector" in passes:
                from .export.motion import timed_attach  # noqa: PLC0415
                motion_cameras = timed_attach(self, depsgraph, exported, views)
        timed.export_steps = dict(exported.timings)
        if self.test_break():
            return
        tscene, settings, note = render_settings(props, exported, passes, budget - self._result_bytes)
        not_made = unsupported_warning(view_layer)
        warnings = exported.warnings + [w for w in (note, not_made) if w]
        reports = []
        for i, view in enumerate(views):
            scene_for_view = tscene
            if len(views) > 1 or view:
                self.active_view_set(view)
                scene_for_view = copy.copy(tscene)
                scene_for_view.camera = view_camera(self, depsgraph, scene, exported.width, exported.height)
            if "vector" in passes:
                scene_for_view.previous_camera, scene_for_view.next_camera = motion_cameras[view]
            shown = f" | view {view}" if view else ""
            self.update_stats("", f"Tessera | {view_layer.name}{shown} | rendering")
            with taa_history.carried(scene, view_layer, settings, props, view) as history, \
                    timed.phase("core render"):
                frame = tessera.render(scene_for_view, settings, cancel=self.test_break, history=history,
                                       progress=lambda f, i=i: self.update_progress((i + f) / len(views)))
            timed.add_core_report(frame.report)
            # every listener is told; one that answers True takes the frame, and
            # Blender's result is left unfilled (nothing will read it)
            taken = [listener(frame, scene_for_view, exported, view_layer.name, view)
                     for listener in type(self).frame_listeners]
            with timed.phase("result write"):
                if not any(taken):
                    crypto, header = cryptomatte.planes(frame, scene_for_view, exported, view_layer)
                    write_frame(self, frame, exported.region, layer=view_layer.name, view=view,
                                extra={**pass_planes(frame, scene_for_view, exported), **crypto})
                    cryptomatte.stamp(self, header)
                if i == 0 and not any(taken):   # Blender writes the whole result's stamp data into the header
                    result = self.get_result()
                    for name, text in stamp_fields(frame, scene_for_view).items():
                        result.stamp_data_add_field(name, text)
            warnings += [w for w in frame.report.warnings if w not in warnings]
            reports.append(frame.report)
        for warning in warnings:
            self.report({'WARNING'}, f"Tessera: {warning}")
        timed.finished = time.perf_counter()
        self.update_stats("", f"Tessera | {view_layer.name} | {timed.summary()}")
        print(f"Tessera: {view_layer.name}: {timed.summary()}")
        print(f"Tessera: exported in {exported.seconds * 1e3:.1f} ms; {'; '.join(exported.notes)}")
        for report in reports:
            print(report)

    def update_render_passes(self, scene=None, renderlayer=None):
        register_passes(self, scene, renderlayer)
