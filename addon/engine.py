"""The render engine: Blender's depsgraph in, core's frame out.

It only translates: export.export_scene turns Blender's data into a
tessera.Scene, tessera.render does the work, result.write_frame copies the
frame into Blender's render result. Errors reach the user through report()
and error_set(), never as a traceback in the UI.
"""
import time
import traceback

import bpy

import tessera

from . import taa_history
from .result import register_passes, write_frame

# TAA histories carried between frames (scene.tessera.taa_carry_history), by
# scene datablock and view layer: see taa_history.
_taa_histories = taa_history.HISTORIES


class TesseraRenderEngine(bpy.types.RenderEngine):
    bl_idname = "TESSERA"
    bl_label = "Tessera"
    bl_use_preview = False
    bl_use_postprocess = True
    # Material and world node trees are Blender's own; the viewport's
    # "Rendered" mode falls back to Eevee, since Tessera renders frames only.
    bl_use_shading_nodes_custom = False
    bl_use_eevee_viewport = True

    def render(self, depsgraph):
        try:
            self._render(depsgraph)
        except tessera.RenderCancelled:
            pass  # Blender discards the result of a cancelled render
        except (ValueError, MemoryError) as e:
            self._fail(str(e))
        except Exception as e:  # noqa: BLE001 - the UI must never see a traceback
            traceback.print_exc()
            self._fail(f"unexpected {type(e).__name__}: {e} (details in the console)")

    def _fail(self, message):
        self.report({'ERROR'}, f"Tessera: {message}")
        self.error_set(f"Tessera: {message}")

    def _render(self, depsgraph):
        from .export import export_scene  # noqa: PLC0415 - keeps registration light

        scene = depsgraph.scene
        props = scene.tessera
        self.update_stats("", "Tessera | exporting scene")
        start = time.perf_counter()
        exported = export_scene(depsgraph)
        if self.test_break():
            return
        view_layer = depsgraph.view_layer
        passes = tuple(name for name, on in (("depth", view_layer.use_pass_z),
                                             ("normal", view_layer.use_pass_normal),
                                             ("uv", view_layer.use_pass_uv)) if on)
        exported.scene.ambient = exported.scene.ambient * props.ambient
        settings = tessera.RenderSettings(
            width=exported.width, height=exported.height,
            lighting=props.lighting, shading=props.shading,
            aa=props.aa, aa_samples=props.aa_samples,
            texture_filter=props.texture_filter, backface_culling=props.backface_culling,
            two_sided=props.two_sided, background=exported.background, passes=passes,
            threads=props.threads, region=exported.region)
        self.update_stats("", "Tessera | rendering")
        with taa_history.carried(scene, view_layer, settings, props) as history:
            frame = tessera.render(exported.scene, settings, progress=self.update_progress, cancel=self.test_break,
                                   history=history)
        write_frame(self, frame, exported.region)
        for warning in exported.warnings + frame.report.warnings:
            self.report({'WARNING'}, f"Tessera: {warning}")
        total = time.perf_counter() - start
        self.update_stats("", f"Tessera | {total * 1e3:.0f} ms (export {exported.seconds * 1e3:.0f} ms)")
        print(f"Tessera: exported in {exported.seconds * 1e3:.1f} ms; {'; '.join(exported.notes)}")
        print(frame.report)

    def update_render_passes(self, scene=None, renderlayer=None):
        register_passes(self, scene, renderlayer)
