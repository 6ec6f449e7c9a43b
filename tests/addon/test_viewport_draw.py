"""The Rendered-mode frame on screen (addon/viewport/draw.py), drawn headless into a GPU offscreen
and read back: orientation, colours, premultiplied blending, the half-float clamp, preview frames
scaled up, the engine's own display-space shader binding, and textures released on resize.

Blender draws headless only from 5.2 (``gpu.init()``), so this file runs under .venv (bpy 5.3)
and is not a test_engine*.py (those also run on 4.2, test_lts.py); on 4.2 only the module's
import is checked, in a child process.
"""
import pathlib
import subprocess
import sys

import bpy
import numpy as np
import pytest
from installed_extension import addon_module
from mathutils import Matrix

draw = addon_module("viewport.draw")

REPO = pathlib.Path(__file__).resolve().parents[2]
BACKGROUND = (0.1, 0.2, 0.3, 1.0)
W, H = 32, 24


@pytest.fixture(scope="module")
def gpu():
    import gpu  # noqa: PLC0415 - SystemError before Blender 5.2
    gpu.init()
    return gpu


def _pixel_projection(width, height):
    """Framebuffer pixels (0..width, 0..height from the bottom left) to clip space."""
    m = Matrix.Identity(4)
    m[0][0], m[1][1], m[0][3], m[1][3] = 2.0 / width, 2.0 / height, -1.0, -1.0
    return m


def drawn(gpu, drawer, region=(W, H), rect=None, fmt='RGBA32F', scene=None, **binding):
    """The region after ``drawer.draw`` over BACKGROUND, as float32 (H, W, 4), top row first."""
    width, height = region
    offscreen = gpu.types.GPUOffScreen(width, height, format=fmt)
    try:
        with offscreen.bind():
            fb = gpu.state.active_framebuffer_get()
            fb.clear(color=BACKGROUND)
            with gpu.matrix.push_pop(), gpu.matrix.push_pop_projection():
                gpu.matrix.load_identity()
                gpu.matrix.load_projection_matrix(_pixel_projection(width, height))
                drawer.draw(scene or bpy.context.scene, *(rect or (0, 0, width, height)), **binding)
            pixels = fb.read_color(0, 0, width, height, 4, 0, 'FLOAT')
        return np.array(pixels.to_list(), np.float32).reshape(height, width, 4)[::-1]
    finally:
        offscreen.free()


def known_frame():
    """Quadrants of distinct colours (top row first), a gradient row, a half-transparent
    premultiplied quadrant and the values a half float cannot hold."""
    frame = np.zeros((H, W, 4), np.float32)
    frame[:H // 2, :W // 2] = (1.0, 0.0, 0.0, 1.0)          # top left: red
    frame[:H // 2, W // 2:] = (0.0, 1.0, 0.0, 1.0)          # top right: green
    frame[H // 2:, :W // 2] = (0.0, 0.0, 1.0, 1.0)          # bottom left: blue
    frame[H // 2:, W // 2:] = (0.2, 0.15, 0.05, 0.5)        # bottom right: premultiplied, half covered
    frame[1, :, :3] = np.linspace(0.0, 2.0, W)[:, None]     # a gradient row above 1 (scene linear)
    frame[1, :, 3] = 1.0
    frame[3, 3] = (1e6, 2.0, 0.5, 1.0)
    frame[3, 4] = (np.inf, -np.inf, 0.5, 1.0)
    frame[3, 5] = (np.nan, 0.25, 0.5, 1.0)
    frame[H - 2, 2] = (0.3, np.nan, 0.1, np.nan)
    return frame


def over_background(frame):
    """What premultiplied 'over' gives, with the drawer's clamp and NaN -> 0."""
    src = np.nan_to_num(frame, nan=0.0, posinf=draw.HALF_MAX, neginf=-draw.HALF_MAX)
    src = np.clip(src, -draw.HALF_MAX, draw.HALF_MAX)
    return src + np.asarray(BACKGROUND, np.float32) * (1.0 - src[..., 3:4])


def test_the_frame_is_drawn_upright_with_its_colours_blended_premultiplied(gpu):
    frame = known_frame()
    drawer = draw.FrameDrawer()
    drawer.update(frame)
    out = drawn(gpu, drawer)
    np.testing.assert_allclose(out, over_background(frame), rtol=1e-6, atol=1e-6)
    # The same facts one by one, so a failure says which.
    assert np.allclose(out[H // 2 - 1, 0], (1, 0, 0, 1)) and np.allclose(out[H // 2 - 1, -1], (0, 1, 0, 1))
    assert np.allclose(out[-1, 0], (0, 0, 1, 1)), "the frame's top row must be the region's top row"
    assert np.allclose(out[-1, -1], (0.25, 0.25, 0.2, 1.0)), "premultiplied over: c + bg * (1 - a)"
    assert np.allclose(out[1, :, 0], np.linspace(0.0, 2.0, W)), "values above 1 pass through"
    assert np.allclose(out[H - 2, 2], np.add((0.3, 0.0, 0.1, 0.0), BACKGROUND)), "NaN is 0, alpha too"


def test_values_a_half_float_cannot_hold_are_clamped_and_nan_is_zero(gpu):
    frame = known_frame()
    drawer = draw.FrameDrawer()
    drawer.update(frame)
    # RGBA16F is the viewport's colour buffer: 1e6 or inf there would become inf.
    out = drawn(gpu, drawer, fmt='RGBA16F')
    assert np.isfinite(out).all(), np.argwhere(~np.isfinite(out))
    assert out[3, 3, 0] == draw.HALF_MAX and out[3, 4, 0] == draw.HALF_MAX and out[3, 4, 1] == -draw.HALF_MAX
    assert out[3, 5, 0] == 0.0 and out[3, 5, 1] == 0.25
    assert np.isnan(frame[3, 5, 0]) and frame[3, 3, 0] == 1e6, "the caller's frame is left as it was"


def test_a_frame_with_a_peak_in_range_is_drawn_from_its_own_rows_the_same(gpu):
    """With its peak known and within the half range, the frame is uploaded as it is (top row
    first) and drawn with flipped texture coordinates: the same pixels, the caller's array untouched."""
    frame = np.clip(np.nan_to_num(known_frame(), nan=0.0, posinf=3.0, neginf=0.0), 0.0, 3.0)
    before = frame.copy()
    reference, direct = draw.FrameDrawer(), draw.FrameDrawer()
    reference.update(frame)
    direct.update(frame, peak=float(frame.max()))
    assert np.array_equal(drawn(gpu, direct), drawn(gpu, reference))
    assert np.array_equal(drawn(gpu, direct), over_background(frame))
    assert np.array_equal(frame, before)
    small = frame[::2, ::2].copy()                       # and scaled up, preview-like
    direct.update(small, peak=float(small.max()))
    reference.update(small)
    assert np.array_equal(drawn(gpu, direct), drawn(gpu, reference))


@pytest.mark.parametrize("peak", [np.nan, 1e6, None])
def test_a_peak_that_is_unknown_or_out_of_range_takes_the_clamp(gpu, peak):
    frame = known_frame()
    drawer = draw.FrameDrawer()
    drawer.update(frame, peak=peak)
    out = drawn(gpu, drawer, fmt='RGBA16F')
    assert np.isfinite(out).all() and out[3, 3, 0] == draw.HALF_MAX and out[-1, 0, 2] == 1.0


@pytest.mark.parametrize("factor", [2, 4])
def test_a_preview_frame_is_scaled_up_into_sharp_blocks(gpu, factor):
    frame = known_frame()
    small = frame[::factor, ::factor].copy()
    drawer = draw.FrameDrawer()
    drawer.update(small)
    assert drawer.size == (W // factor, H // factor)
    out = drawn(gpu, drawer)
    # Nearest filtering: every region pixel is the frame pixel it lies in, none a blend.
    expected = over_background(small).repeat(factor, axis=0).repeat(factor, axis=1)
    np.testing.assert_allclose(out, expected, rtol=1e-6, atol=1e-6)


def test_the_frame_fills_the_rectangle_it_is_given_and_nothing_else(gpu):
    frame = known_frame()
    drawer = draw.FrameDrawer()
    drawer.update(frame)
    out = drawn(gpu, drawer, region=(W + 10, H + 6), rect=(4, 2, W, H))
    # rect's y counts from the bottom: rows 2 .. 2+H from the bottom are rows 4 .. 4+H from the top.
    np.testing.assert_allclose(out[4:4 + H, 4:4 + W], over_background(frame), rtol=1e-6, atol=1e-6)
    outside = np.ones(out.shape[:2], bool)
    outside[4:4 + H, 4:4 + W] = False
    assert np.allclose(out[outside], BACKGROUND)


def test_draw_restores_the_blend_state_even_when_binding_fails_and_unbinds_after_drawing(gpu):
    calls = []

    def failing_bind(scene):
        calls.append(("bind", scene))
        raise RuntimeError("bind failed")

    drawer = draw.FrameDrawer()
    drawer.update(known_frame())
    offscreen = gpu.types.GPUOffScreen(W, H)
    try:
        with offscreen.bind():
            gpu.state.blend_set('ADDITIVE')
            with pytest.raises(RuntimeError, match="bind failed"):
                drawer.draw(bpy.context.scene, 0, 0, W, H, bind=failing_bind, unbind=lambda: calls.append("no"))
            assert gpu.state.blend_get() == 'ADDITIVE'
            assert drawer.draw(bpy.context.scene, 0, 0, W, H, unbind=lambda: calls.append("unbind"))
            assert gpu.state.blend_get() == 'ADDITIVE'
            gpu.state.blend_set('NONE')
    finally:
        offscreen.free()
    assert calls == [("bind", bpy.context.scene), "unbind"]


def test_the_frame_is_drawn_whatever_depth_state_it_finds_and_that_state_is_restored(gpu):
    drawer = draw.FrameDrawer()
    drawer.update(known_frame())
    offscreen = gpu.types.GPUOffScreen(W, H, format='RGBA32F')
    try:
        with offscreen.bind():
            fb = gpu.state.active_framebuffer_get()
            fb.clear(color=BACKGROUND, depth=0.0)   # a depth test would reject everything
            gpu.state.depth_test_set('LESS_EQUAL')
            gpu.state.depth_mask_set(True)
            with gpu.matrix.push_pop(), gpu.matrix.push_pop_projection():
                gpu.matrix.load_identity()
                gpu.matrix.load_projection_matrix(_pixel_projection(W, H))
                drawer.draw(bpy.context.scene, 0, 0, W, H)
            state = gpu.state.depth_test_get(), gpu.state.depth_mask_get()
            gpu.state.depth_test_set('NONE')
            gpu.state.depth_mask_set(False)
            out = np.array(fb.read_color(0, 0, W, H, 4, 0, 'FLOAT').to_list(), np.float32).reshape(H, W, 4)
            depth = np.array(fb.read_depth(0, 0, W, H).to_list(), np.float32)
    finally:
        offscreen.free()
    assert state == ('LESS_EQUAL', True)
    np.testing.assert_allclose(out[::-1], over_background(known_frame()), rtol=1e-6, atol=1e-6)
    assert (depth == 0.0).all(), "the frame writes no depth"


class _ProbeEngine(bpy.types.RenderEngine):
    """Draws with the engine's own bind/unbind_display_space_shader: RenderEngine methods,
    callable only inside a render that Blender runs."""
    bl_idname = "TESSERA_DRAW_PROBE"
    bl_label = "Tessera draw probe"
    bl_use_gpu_context = True
    drawn = None

    def render(self, depsgraph):
        drawer = draw.FrameDrawer()
        drawer.update(known_frame())
        import gpu  # noqa: PLC0415
        type(self).drawn = drawn(gpu, drawer, scene=depsgraph.scene,
                                 bind=self.bind_display_space_shader, unbind=self.unbind_display_space_shader)


def test_the_engines_display_space_shader_draws_the_same_pixels_as_the_image_shader(gpu, clean_scene):
    bpy.utils.register_class(_ProbeEngine)
    try:
        clean_scene.render.engine = _ProbeEngine.bl_idname
        bpy.ops.render.render()
    finally:
        bpy.utils.unregister_class(_ProbeEngine)
    assert _ProbeEngine.drawn is not None, "the probe engine did not draw"
    drawer = draw.FrameDrawer()
    drawer.update(known_frame())
    np.testing.assert_array_equal(_ProbeEngine.drawn, drawn(gpu, drawer))
    np.testing.assert_allclose(_ProbeEngine.drawn, over_background(known_frame()), rtol=1e-6, atol=1e-6)


def _rss_mib():
    return int(pathlib.Path("/proc/self/statm").read_text().split()[1]) * 4096 / 2**20


def test_resizing_a_hundred_times_keeps_one_texture_and_frees_the_others(gpu):
    drawer = draw.FrameDrawer()
    drawer.update(np.zeros((8, 8, 4), np.float32))
    sizes = [(300 + 3 * i, 200 + 5 * i) for i in range(100)]
    before = _rss_mib()
    for width, height in sizes:
        previous = drawer.texture
        drawer.update(np.full((height, width, 4), 0.5, np.float32))
        assert drawer.size == (width, height)
        assert drawer.texture is not previous
        # Only this test's name refers to the replaced texture now (getrefcount adds its own).
        assert sys.getrefcount(previous) == 2
    del previous
    grown = _rss_mib() - before
    all_textures = sum(w * h * 16 for w, h in sizes) / 2**20
    assert grown < all_textures / 4, f"RSS grew {grown:.0f} MiB over 100 resizes ({all_textures:.0f} MiB if kept)"
    drawer.free()
    assert drawer.size is None and drawer.texture is None


def test_after_free_or_before_any_frame_nothing_is_drawn(gpu):
    drawer = draw.FrameDrawer()
    assert not drawer.draw(bpy.context.scene, 0, 0, W, H)
    assert np.allclose(drawn(gpu, drawer), BACKGROUND)
    drawer.update(known_frame())
    drawer.free()
    assert not drawer.draw(bpy.context.scene, 0, 0, W, H)
    assert np.allclose(drawn(gpu, drawer), BACKGROUND)


@pytest.mark.parametrize("shape", [(H, W), (H, W, 3), (0, W, 4), (H, 0, 4)])
def test_a_frame_that_is_not_rgba_is_refused(gpu, shape):
    with pytest.raises(ValueError, match="RGBA"):
        draw.FrameDrawer().update(np.zeros(shape, np.float32))


@pytest.mark.slow
def test_the_module_imports_on_blender_4_2_where_gpu_raises():
    lts = REPO / ".venv311" / "bin" / "python"
    assert lts.exists(), f"{lts} missing: run scripts/setup.sh"
    script = f"""
import importlib.util, bpy, numpy as np
spec = importlib.util.spec_from_file_location("draw", {str(REPO / "addon" / "viewport" / "draw.py")!r})
draw = importlib.util.module_from_spec(spec); spec.loader.exec_module(draw)
print("BPY", bpy.app.version_string)
try:
    draw.FrameDrawer().update(np.zeros((2, 2, 4), np.float32))
except SystemError:
    print("GPU SystemError")
"""
    out = subprocess.run([str(lts), "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "BPY 4.2" in out.stdout and "GPU SystemError" in out.stdout, out.stdout + out.stderr
