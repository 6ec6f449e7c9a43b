"""The engine's own view_update and view_draw, end to end on Blender 5.3: the
methods of the registered engine class called with a stand-in for the engine
(a RenderEngine cannot be made from Python) and a 3D view's region, drawing
into a GPU offscreen, read back.

Blender draws headless only from 5.2, so this is not a test_engine*.py (those
also run on 4.2)."""
import time
import types

import bpy
import numpy as np
import pytest
import tessera
from installed_extension import addon_module

engine_mod = addon_module("engine")
draw_mod = addon_module("viewport.draw")
W, H = 96, 72


@pytest.fixture(scope="module")
def gpu():
    import gpu  # noqa: PLC0415 - SystemError before Blender 5.2
    gpu.init()
    return gpu


class StandIn:
    """What view_update and view_draw use of the engine; the methods are the engine class's own."""
    view_update = engine_mod.TesseraRenderEngine.view_update
    view_draw = engine_mod.TesseraRenderEngine.view_draw

    def __init__(self):
        self._viewport = None
        self.stats, self.redraws = [], 0

    def update_stats(self, _stats, info):
        self.stats.append(info)

    def tag_redraw(self):
        self.redraws += 1

    def get_preview_pixel_size(self, _scene):
        return 1

    def bind_display_space_shader(self, scene):
        draw_mod.bind_image_shader(scene)

    def unbind_display_space_shader(self):
        draw_mod.unbind_image_shader()


class Region:
    def __init__(self, width, height, key=1):
        self.width, self.height, self._key = width, height, key

    def as_pointer(self):
        return self._key


def context_for(view, window, width=W, height=H):
    data = types.SimpleNamespace(view_matrix=view, window_matrix=window, perspective_matrix=window @ view,
                                 view_perspective="PERSP", is_perspective=True)
    return types.SimpleNamespace(region=Region(width, height), region_data=data,
                                 space_data=types.SimpleNamespace(use_render_border=False))


def draw_until_idle(gpu, engine, context, depsgraph, timeout=120):
    """view_draw as Blender calls it: again while the engine tags redraws; the last drawn pixels."""
    offscreen = gpu.types.GPUOffScreen(W, H, format="RGBA32F")
    try:
        deadline = time.monotonic() + timeout
        while True:
            before = engine.redraws
            with offscreen.bind():
                fb = gpu.state.active_framebuffer_get()
                fb.clear(color=(0.0, 0.0, 0.0, 0.0))
                with gpu.matrix.push_pop(), gpu.matrix.push_pop_projection():
                    gpu.matrix.load_identity()
                    projection = np.eye(4)
                    projection[0, 0], projection[1, 1], projection[0, 3], projection[1, 3] = 2 / W, 2 / H, -1, -1
                    from mathutils import Matrix  # noqa: PLC0415
                    gpu.matrix.load_projection_matrix(Matrix(projection.tolist()))
                    engine.view_draw(context, depsgraph)
                pixels = fb.read_color(0, 0, W, H, 4, 0, "FLOAT")
            if engine.redraws == before:       # nothing more to show
                return np.array(pixels.to_list(), np.float32).reshape(H, W, 4)[::-1]
            assert time.monotonic() < deadline, engine.stats[-3:]
            time.sleep(0.005)
    finally:
        offscreen.free()


def test_view_draw_shows_the_accumulated_frame(gpu, clean_scene):
    scene = clean_scene
    bpy.ops.mesh.primitive_monkey_add(location=(0, 0, 1))
    light = bpy.data.objects.new("Lamp", bpy.data.lights.new("Lamp", "POINT"))
    light.location, light.data.energy = (2, -3, 3), 500
    scene.collection.objects.link(light)
    scene.render.film_transparent = True
    scene.tessera.viewport_samples = 4
    depsgraph = bpy.context.evaluated_depsgraph_get()
    engine = StandIn()
    view = np.array(tessera.look_at((0.0, -5.0, 1.5), (0.0, 0.0, 1.0)))
    window = np.array(tessera.perspective(0.8, W / H, 0.1, 100.0))
    context = context_for(view, window)
    engine.view_update(context, depsgraph)
    pixels = draw_until_idle(gpu, engine, context, depsgraph)
    assert engine.redraws > 0 and "4/4 samples" in engine.stats[-1], engine.stats[-1]
    session = engine._viewport
    final = session.region(1).worker.latest()
    assert final.final and final.samples == 4
    # the drawn pixels are the worker's TAA frame, premultiplied over the cleared (0, 0, 0, 0)
    diff = np.abs(pixels - final.color)
    assert diff.max() <= 1e-6, (diff.max(), int((diff.max(-1) > 1e-6).sum()))
    taa = tessera.render(_with_camera(session, view, window),
                         tessera.RenderSettings(width=W, height=H, aa="TAA", aa_samples=4))
    assert np.array_equal(final.color, taa.color)
    assert 0.05 < (pixels[..., 3] > 0).mean() < 0.6

    engine.view_draw(context, depsgraph)               # an unchanged view: no new request
    assert session.region(1).worker.generation == 1
    session.close()


def _with_camera(session, view, window):
    import copy  # noqa: PLC0415
    scene = copy.copy(session.sync.scene)
    scene.camera = tessera.Camera(view, window)
    return scene


def test_an_error_is_a_status_line_never_a_traceback(gpu, clean_scene, capsys):
    scene = clean_scene
    scene.tessera.viewport_samples = 1
    depsgraph = bpy.context.evaluated_depsgraph_get()
    engine = StandIn()
    view = np.array(tessera.look_at((0.0, -5.0, 1.5), (0.0, 0.0, 1.0)))
    singular = np.zeros((4, 4))
    singular[3, 2] = -1.0                                # a projection core cannot take
    engine.view_update(None, depsgraph)
    draw_until_idle(gpu, engine, context_for(view, singular), depsgraph)
    assert engine.stats[-1].startswith("Tessera: ") and "singular" in engine.stats[-1]
    assert "unexpected" not in engine.stats[-1]          # the session's own message, not the engine's last resort
    assert "Traceback" not in capsys.readouterr().err
    engine._viewport.close()
