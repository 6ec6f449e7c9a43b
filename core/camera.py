"""Camera and viewport: model-view-projection and the notes' M_viewport.

Screen space follows the notes: x to the right, y up, pixel (i, j) covers
[i, i+1] x [j, j+1] and is sampled at its centre (i + 0.5, j + 0.5). Images are
flipped to top-row-first only when written out (see post.py).
"""
from __future__ import annotations

import numpy as np


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """World-to-camera matrix of a camera at ``eye`` looking at ``target`` (camera looks down -z)."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    forward = target - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-12:  # looking along `up`: any perpendicular will do
        right = np.cross(forward, (1.0, 0.0, 0.0) if abs(forward[0]) < 0.9 else (0.0, 1.0, 0.0))
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = right, true_up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def perspective(fov_y: float, aspect: float, near: float, far: float) -> np.ndarray:
    """OpenGL perspective projection; ``fov_y`` is the full vertical angle in radians."""
    if not (0 < near < far and np.isfinite(far)):
        raise ValueError(f"perspective: need 0 < near < far < inf, got near={near}, far={far}")
    if not 0 < fov_y < np.pi:
        raise ValueError(f"perspective: fov_y {fov_y} must be in (0, pi)")
    f = 1.0 / np.tan(fov_y / 2)
    p = np.zeros((4, 4))
    p[0, 0] = f / aspect
    p[1, 1] = f
    p[2, 2] = -(far + near) / (far - near)
    p[2, 3] = -2 * far * near / (far - near)
    p[3, 2] = -1.0
    return p


def orthographic(half_width: float, half_height: float, near: float, far: float) -> np.ndarray:
    if not (near < far and half_width > 0 and half_height > 0):
        raise ValueError("orthographic: need near < far and positive half sizes")
    p = np.eye(4)
    p[0, 0] = 1 / half_width
    p[1, 1] = 1 / half_height
    p[2, 2] = -2 / (far - near)
    p[2, 3] = -(far + near) / (far - near)
    return p


def viewport_matrix(width: int, height: int) -> np.ndarray:
    """M_viewport from the notes: [-1, 1]^2 onto [0, width] x [0, height], z unchanged."""
    m = np.eye(4)
    m[0, 0], m[0, 3] = width / 2, width / 2
    m[1, 1], m[1, 3] = height / 2, height / 2
    return m


def to_clip(positions_world: np.ndarray, camera) -> np.ndarray:
    """World positions (N, 3) to homogeneous clip coordinates (N, 4), in float64."""
    mvp = camera.projection @ camera.view
    return positions_world.astype(np.float64) @ mvp[:, :3].T + mvp[:, 3]


# OpenGL / Blender camera axes (x right, y up, looking down -z) to OpenCV's
# (x right, y down, looking down +z): a half turn about x.
GL_TO_CV = np.diag([1.0, -1.0, -1.0, 1.0])


def camera_conventions(camera, width: int, height: int) -> dict:
    """What a data set needs to know of the camera, in the conventions tools read.

    - ``K`` (3x3, perspective cameras only, else None): OpenCV's intrinsics, pixel
      (0, 0) the *centre* of the top-left pixel, v down: a camera-space point
      (x, y, z) in OpenCV axes lands at (u, v) = (fx x / z + cx, fy y / z + cy).
      From the OpenGL projection P: fx = P00 W / 2, fy = P11 H / 2,
      cx = (1 - P02) W / 2 - 1/2, cy = (1 + P12) H / 2 - 1/2.
    - ``camera_to_world_opengl``: the inverse of the view matrix, Blender's and
      OpenGL's axes (x right, y up, looking down -z); ``camera_to_world_opencv``
      the same with OpenCV's axes (x right, y down, looking down +z);
      ``world_to_camera_opencv`` its inverse (OpenCV's extrinsics [R | t]).
    - ``projection``: the OpenGL projection itself, and ``orthographic``.
    """
    P = np.asarray(camera.projection, np.float64)
    to_world = np.linalg.inv(np.asarray(camera.view, np.float64))
    K = None
    if not camera.orthographic:
        K = np.array([[P[0, 0] * width / 2, 0.0, (1 - P[0, 2]) * width / 2 - 0.5],
                      [0.0, P[1, 1] * height / 2, (1 + P[1, 2]) * height / 2 - 0.5],
                      [0.0, 0.0, 1.0]])
    to_world_cv = to_world @ GL_TO_CV
    return {"K": K, "camera_to_world_opengl": to_world, "camera_to_world_opencv": to_world_cv,
            "world_to_camera_opencv": np.linalg.inv(to_world_cv), "projection": P,
            "orthographic": bool(camera.orthographic), "width": int(width), "height": int(height)}
