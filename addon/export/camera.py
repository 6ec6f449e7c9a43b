"""Camera, render size and render region.

View: the inverse of the camera's world matrix with its scale removed
(``matrix_world.normalized()``, as Blender's renderers and
``bpy_extras.object_utils.world_to_camera_view`` do).

Projection: ``Object.calc_matrix_camera(depsgraph, x=W, y=H, scale_x=pixel_aspect_x,
scale_y=pixel_aspect_y)``, Blender's own matrix for the final render size: it
covers perspective and orthographic, lens and sensor, sensor fit (AUTO,
HORIZONTAL, VERTICAL), shift and clip start/end. It is OpenGL's convention
(camera looks down -z, clip space -w <= x, y, z <= w, last row (0, 0, -1, 0)
or (0, 0, 0, 1)), which is what ``tessera.Camera`` takes. Panoramic cameras
come out as perspective (warning).

Size: ``resolution_x * resolution_percentage // 100`` (integer division, as
BKE_render_resolution). Region (render border): Blender's disprect,
``int(border_min_x * W)`` ... computed in float32 and truncated, half-open,
y up from the bottom row.

Views (stereo and multi-view): Blender gives each view's camera matrix
(``RenderEngine.camera_model_matrix``) and horizontal shift
(``camera_shift_x``; it differs between the eyes in off-axis mode). The
shift moves the frustum sideways by that fraction of the sensor-fit size, so
the projection's x offset changes by ``2 (shift_view - shift) f`` with ``f``
the fitted size over the image width (1 when the width is fitted): in a
perspective matrix that is entry [0, 2], in an orthographic one [0, 3] with
the opposite sign.

Not rendered, with a warning: depth of field (everything is in focus).
"""
from __future__ import annotations

import numpy as np

import tessera


def render_size(render) -> tuple:
    pct = int(render.resolution_percentage)
    return int(render.resolution_x) * pct // 100, int(render.resolution_y) * pct // 100


def render_region(render, width: int, height: int):
    if not render.use_border:
        return None
    f = np.float32
    x0 = int(f(render.border_min_x) * f(width))
    x1 = int(f(render.border_max_x) * f(width))
    y0 = int(f(render.border_min_y) * f(height))
    y1 = int(f(render.border_max_y) * f(height))
    x0, x1 = max(0, min(x0, width)), max(0, min(x1, width))
    y0, y1 = max(0, min(y0, height)), max(0, min(y1, height))
    if x1 <= x0 or y1 <= y0:
        raise ValueError(f"render border ({render.border_min_x:.3f}, {render.border_min_y:.3f}) - "
                         f"({render.border_max_x:.3f}, {render.border_max_y:.3f}) covers no pixel of the "
                         f"{width}x{height} image")
    return (x0, y0, x1, y1)


def _fit_over_width(cam_data, render, width: int, height: int) -> float:
    """The sensor-fit size over the image width, both in the camera's view plane units."""
    aspect_w = width * float(render.pixel_aspect_x)
    aspect_h = height * float(render.pixel_aspect_y)
    fit = cam_data.sensor_fit
    if fit == "AUTO":
        fit = "HORIZONTAL" if aspect_w >= aspect_h else "VERTICAL"
    return 1.0 if fit == "HORIZONTAL" else aspect_h / aspect_w


def view_camera(engine, depsgraph, scene, width: int, height: int) -> tessera.Camera:
    """The camera of the engine's active view (after ``engine.active_view_set``)."""
    cam = scene.camera.evaluated_get(depsgraph)
    matrix = np.array(engine.camera_model_matrix(cam, use_spherical_stereo=False), np.float64)
    view = np.linalg.inv(_orthonormal(matrix, cam.name))
    proj = _projection(cam, depsgraph, scene.render, width, height)
    if cam.type == "CAMERA":
        shift = float(engine.camera_shift_x(cam, use_spherical_stereo=False)) - float(cam.data.shift_x)
        offset = 2.0 * shift * _fit_over_width(cam.data, scene.render, width, height)
        if proj[3, 3] == 0:       # perspective
            proj[0, 2] += offset
        else:
            proj[0, 3] -= offset
    try:
        return tessera.Camera(view, proj, name=cam.name)
    except ValueError as e:
        raise ValueError(f"camera '{cam.name}': {e}") from None


def _orthonormal(matrix: np.ndarray, name: str) -> np.ndarray:
    scale = np.linalg.norm(matrix[:3, :3], axis=0)
    if not np.isfinite(matrix).all() or (scale < 1e-12).any():
        raise ValueError(f"camera '{name}': its transform is singular (zero scale?)")
    out = matrix.copy()
    out[:3, :3] /= scale
    return out


def _projection(cam, depsgraph, render, width: int, height: int) -> np.ndarray:
    return np.array(cam.calc_matrix_camera(depsgraph, x=width, y=height,
                                           scale_x=float(render.pixel_aspect_x),
                                           scale_y=float(render.pixel_aspect_y)), np.float64)


def export_camera(depsgraph, scene, width: int, height: int, log) -> tessera.Camera:
    cam = scene.camera
    if cam is None:
        raise ValueError(f"scene '{scene.name}' has no active camera (set one in Scene properties)")
    if not cam.is_evaluated:
        cam = cam.evaluated_get(depsgraph)
    if cam.type != "CAMERA":
        log.note(f"the active camera '{cam.name}' is not a camera ({cam.type.lower()}): default lens used")
    elif cam.data.type == "PANO":
        log.warn(f"camera '{cam.name}': panoramic cameras are not supported; rendered as perspective")
    if cam.type == "CAMERA" and cam.data.dof.use_dof:
        log.warn(f"camera '{cam.name}': depth of field is not rendered (everything is in focus)")
    render = scene.render
    world = np.array(cam.matrix_world.normalized(), np.float64)
    if not np.isfinite(world).all() or abs(np.linalg.det(world[:3, :3])) < 1e-12:
        raise ValueError(f"camera '{cam.name}': its transform is singular (zero scale?)")
    view = np.linalg.inv(world)
    proj = _projection(cam, depsgraph, render, width, height)
    try:
        return tessera.Camera(view, proj, name=cam.name)
    except ValueError as e:
        raise ValueError(f"camera '{cam.name}': {e}") from None
