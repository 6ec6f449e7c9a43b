"""The 3D view's camera, image size and render border.

The camera is the region's own ``view_matrix`` and ``window_matrix``: the
matrices Blender draws the overlays (grid, outlines, gizmos) with, so the
image lines up with them in every mode. Perspective, orthographic and the
view through the scene camera (whose window matrix already holds the
camera's lens, shift, sensor fit and the view's ``view_camera_zoom`` and
``view_camera_offset``) are all the same two matrices; ``clip_start``,
``clip_end`` and ``lens`` of the 3D view are in the window matrix too.

The image is the region's size scaled down by ``divisor`` (Blender's
viewport pixel size times the Tessera resolution scale); the projection maps
the same view onto any size.

Render border: looking through the camera, the scene's border
(``render.use_border``) inside the camera frame; otherwise the 3D view's own
(``View3D.use_render_border``), as fractions of the region. The camera frame
is the scene camera's ``view_frame`` projected with the region's
``perspective_matrix``.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import numpy as np

import tessera


def _matrix(m) -> np.ndarray:
    return np.array(m, np.float64)


def render_size(region_width: int, region_height: int, divisor: float) -> tuple:
    """The image size for a region: each side divided by ``divisor``, rounded up, at least 1."""
    return (max(1, math.ceil(region_width / divisor - 1e-9)), max(1, math.ceil(region_height / divisor - 1e-9)))


def camera_frame(scene, depsgraph, perspective_matrix, width: int, height: int) -> Optional[tuple]:
    """The scene camera's frame in region pixels (x0, y0, x1, y1), y up, as floats; None without a camera."""
    cam = scene.camera
    if cam is None:
        return None
    cam = cam.evaluated_get(depsgraph) if not cam.is_evaluated else cam
    if cam.type != "CAMERA":
        return None
    world = _matrix(cam.matrix_world.normalized())
    corners = np.array([(*c, 1.0) for c in cam.data.view_frame(scene=scene)], np.float64)
    clip = corners @ (_matrix(perspective_matrix) @ world).T
    if (clip[:, 3] <= 0).any():
        return None
    ndc = clip[:, :2] / clip[:, 3:4]
    xs, ys = (ndc[:, 0] + 1) * 0.5 * width, (ndc[:, 1] + 1) * 0.5 * height
    return float(xs.min()), float(ys.min()), float(xs.max()), float(ys.max())


def _pixel(v: float) -> int:
    # a frame edge computed through the matrices lands a hair off the pixel edge it means
    return math.floor(v + 1e-4)


def _clamped(x0, y0, x1, y1, width, height) -> Optional[tuple]:
    x0, x1 = max(0, min(_pixel(x0), width)), max(0, min(_pixel(x1), width))
    y0, y1 = max(0, min(_pixel(y0), height)), max(0, min(_pixel(y1), height))
    return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None


def view_border(space, region_data, scene, depsgraph, width: int, height: int):
    """The border in region pixels (x0, y0, x1, y1), half-open, y up; None for
    the whole region; () when the border covers no pixel of it."""
    if region_data.view_perspective == "CAMERA":
        render = scene.render
        if not render.use_border:
            return None
        frame = camera_frame(scene, depsgraph, region_data.perspective_matrix, width, height)
        if frame is None:
            return None
        fx0, fy0, fx1, fy1 = frame
        fw, fh = fx1 - fx0, fy1 - fy0
        box = (fx0 + render.border_min_x * fw, fy0 + render.border_min_y * fh,
               fx0 + render.border_max_x * fw, fy0 + render.border_max_y * fh)
    elif getattr(space, "use_render_border", False):
        box = (space.render_border_min_x * width, space.render_border_min_y * height,
               space.render_border_max_x * width, space.render_border_max_y * height)
    else:
        return None
    return _clamped(*box, width, height) or ()


@dataclasses.dataclass(frozen=True)
class ViewState:
    """Everything of a 3D view that shapes its image; two equal states draw the same."""
    region_size: tuple          # (width, height) of the region, pixels
    size: tuple                 # (width, height) rendered: the region's divided by the pixel divisor
    view: tuple                 # world -> view, 16 floats row by row
    window: tuple               # view -> clip, 16 floats row by row
    border: Optional[tuple]     # region pixels (x0, y0, x1, y1), None: all, (): nothing to draw
    perspective: bool

    def camera(self) -> tessera.Camera:
        return tessera.Camera(np.array(self.view).reshape(4, 4), np.array(self.window).reshape(4, 4),
                              name="3D view")

    def render_region(self) -> Optional[tuple]:
        """The border in rendered pixels (the region's scaled to ``size``), or None."""
        if not self.border:
            return None
        (rw, rh), (w, h) = self.region_size, self.size
        x0, y0, x1, y1 = self.border
        sx, sy = w / rw, h / rh
        region = (int(x0 * sx), int(y0 * sy), max(int(x0 * sx) + 1, math.ceil(x1 * sx)),
                  max(int(y0 * sy) + 1, math.ceil(y1 * sy)))
        return None if region == (0, 0, w, h) else region


def view_state(region, region_data, space, scene, depsgraph, divisor: float = 1.0) -> ViewState:
    """The state of the 3D view ``space`` drawing into ``region`` (``region_data`` its RegionView3D)."""
    rw, rh = max(1, int(region.width)), max(1, int(region.height))
    view = tuple(_matrix(region_data.view_matrix).ravel().tolist())
    window = tuple(_matrix(region_data.window_matrix).ravel().tolist())
    return ViewState((rw, rh), render_size(rw, rh, divisor), view, window,
                     view_border(space, region_data, scene, depsgraph, rw, rh), bool(region_data.is_perspective))
