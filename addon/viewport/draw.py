"""The Rendered-mode frame on screen: core's RGBA frame into a GPU texture, drawn over the region.

``view_draw`` belongs to a RenderEngine, which Python cannot instantiate, and
offscreen drawing never calls it; so the drawing lives here, in a plain class
that the engine calls and the tests drive directly (tests/addon/test_viewport_draw.py).

``gpu`` is imported inside the methods: on Blender 4.2-5.1 without a window
every ``gpu`` call raises SystemError, and this module must still import there.

Choices, measured at 1280x720 on llvmpipe (bench/frame_upload.py):
- RGBA32F, not RGBA16F: creating the texture from float data costs 1.3 ms as
  RGBA32F and 5.6 ms as RGBA16F (the driver converts to half floats; 14-17 ms
  on a loaded machine), against 1.9 ms for the flip and clamp below.
- Values are still clamped to +-65504 and NaN set to 0: the viewport's colour
  buffer is half float, where a larger value becomes inf, and inf or NaN poison
  the view transform and every blend after (a black or flickering viewport).
- Nearest filtering: the frame is drawn either at its own size (nearest and
  linear give the same pixels) or, at preview resolution, scaled up by the
  preview factor, where nearest keeps each frame pixel a sharp block instead
  of smearing it into its neighbours (a blur that reads as out of focus).
- The Python gpu API has no call that writes into an existing texture, so every
  update makes a new texture and drops the old one (freed at once, it is the only
  reference). What survives between frames of one size is the staging array:
  the flipped, clamped copy that the texture is created from, wrapped once in a
  ``gpu.types.Buffer`` (which shares the array's memory, no copy).
- A frame whose ``peak`` (its largest value, which the render worker measures on
  its own thread) is a number within the half-float range needs no clamp: it is
  uploaded from its own memory, top row first, and drawn with the texture
  coordinates flipped instead (no copy on the main thread: 1.9 ms less a
  1280x720 frame). Core's colours are never negative, so the peak is the only bound to check.
"""
import numpy as np

# The largest finite half float: the viewport's colour buffer is RGBA16F.
HALF_MAX = 65504.0


def bind_image_shader(scene=None):
    """What ``RenderEngine.bind_display_space_shader`` does (the same pixels on 5.3, checked by the
    tests): bind the builtin IMAGE shader; the viewport applies the scene's view transform when
    it composites the region. For drawing without an engine (tests, benchmarks)."""
    import gpu  # noqa: PLC0415 - see the module docstring

    gpu.shader.from_builtin('IMAGE').bind()


def unbind_image_shader():
    """Nothing to undo: the next draw binds its own shader."""


def texture_rows(rgba, out):
    """``rgba`` (top row first) into ``out`` as a texture takes it: bottom row first, within
    +-HALF_MAX, NaN as 0. ``out`` is float32 of the same shape."""
    # The flip rides on the clamp's one pass. The clamp turns +-inf into +-HALF_MAX and
    # keeps NaN, which max() then reports at a fraction of the cost of an isnan() pass.
    np.clip(rgba[::-1], -HALF_MAX, HALF_MAX, out=out, casting="same_kind")
    if np.isnan(out.max()):
        np.copyto(out, 0.0, where=np.isnan(out))


class FrameDrawer:
    """One frame at a time: ``update(rgba)`` after each render, ``draw(...)`` on each redraw,
    ``free()`` when the view closes (a GPU context must be current for all three)."""

    def __init__(self):
        self._texture = None
        self._staging = None   # float32 (H, W, 4), bottom row first, clamped
        self._buffer = None    # gpu.types.Buffer over _staging's memory
        self._top_first = False   # the texture holds the frame's own rows, top row first
        self._quads = {}       # top_first -> the unit quad's batch with its texture coordinates

    @property
    def size(self):
        """(width, height) of the frame on the GPU, or None before the first update."""
        if self._texture is None:
            return None
        return self._texture.width, self._texture.height

    @property
    def texture(self):
        """The frame's gpu.types.GPUTexture (bottom row first, or top row first after an update with a peak), or None."""
        return self._texture

    def update(self, rgba, peak=None):
        """Upload ``rgba``: float32 (H, W, 4), scene-linear premultiplied, top row first.
        ``peak``: its largest value, if known (a ViewFrame's); NaN or None means unknown."""
        import gpu  # noqa: PLC0415

        rgba = np.asarray(rgba)
        if rgba.ndim != 3 or rgba.shape[2] != 4 or rgba.shape[0] < 1 or rgba.shape[1] < 1:
            raise ValueError(f"expected an (H, W, 4) RGBA frame, got shape {rgba.shape}")
        height, width = rgba.shape[:2]
        if (peak is not None and 0.0 <= peak <= HALF_MAX and rgba.dtype == np.float32
                and rgba.flags.c_contiguous):
            texture = gpu.types.GPUTexture((width, height), format='RGBA32F',
                                           data=gpu.types.Buffer('FLOAT', rgba.shape, rgba))
            texture.filter_mode(False)
            self._texture, self._top_first = texture, True
            return
        if self._staging is None or self._staging.shape != rgba.shape:
            self._staging = np.empty(rgba.shape, np.float32)
            self._buffer = gpu.types.Buffer('FLOAT', self._staging.shape, self._staging)
        texture_rows(rgba, self._staging)
        texture = gpu.types.GPUTexture((width, height), format='RGBA32F', data=self._buffer)
        texture.filter_mode(False)
        # Dropping the old texture frees it: nothing else refers to it.
        self._texture, self._top_first = texture, False

    def draw(self, scene, x, y, width, height, bind=bind_image_shader, unbind=unbind_image_shader):
        """Draw the frame over the rectangle (x, y, width, height) of the bound framebuffer,
        in pixels from its bottom left, premultiplied over what is there. A frame smaller than
        the rectangle (preview resolution) is scaled up to fill it. False when there is no frame.

        The engine passes its bind_display_space_shader / unbind_display_space_shader on each
        call rather than once: a drawer kept by the engine holding the engine's bound methods
        would be a reference cycle, which delays freeing the texture to a garbage collection
        that may run with no GPU context current."""
        if self._texture is None:
            return False
        import gpu  # noqa: PLC0415

        # The frame is the view's background, under everything else: not depth tested, and
        # it writes no depth. Blender's draw calls do not reset the depth state they leave
        # (after a Workbench render, depth test LESS_EQUAL with writes stays on).
        previous = gpu.state.blend_get(), gpu.state.depth_test_get(), gpu.state.depth_mask_get()
        gpu.state.blend_set('ALPHA_PREMULT')
        gpu.state.depth_test_set('NONE')
        gpu.state.depth_mask_set(False)
        try:
            bind(scene)
            try:
                self._draw_quad(gpu, x, y, width, height)
            finally:
                unbind()
        finally:
            gpu.state.blend_set(previous[0])
            gpu.state.depth_test_set(previous[1])
            gpu.state.depth_mask_set(previous[2])
        return True

    def _draw_quad(self, gpu, x, y, width, height):
        # gpu_extras' draw_texture_2d, with the texture coordinates of the rows the texture holds
        from gpu_extras.batch import batch_for_shader  # noqa: PLC0415

        shader = gpu.shader.from_builtin('IMAGE')
        batch = self._quads.get(self._top_first)
        if batch is None:
            corners = ((0, 0), (1, 0), (1, 1), (0, 1))
            uv = tuple((u, 1 - v) for u, v in corners) if self._top_first else corners
            batch = self._quads[self._top_first] = batch_for_shader(
                shader, 'TRIS', {"pos": corners, "texCoord": uv}, indices=((0, 1, 2), (2, 3, 0)))
        with gpu.matrix.push_pop():
            gpu.matrix.translate((x, y))
            gpu.matrix.scale((width, height))
            shader.uniform_sampler("image", self._texture)
            batch.draw(shader)

    def free(self):
        """Release the texture and the staging copy (call with the GPU context current)."""
        self._quads = {}
        self._texture = None
        self._buffer = None
        self._staging = None
