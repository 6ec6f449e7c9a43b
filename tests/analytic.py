"""Analytic geometry for expected values: pixel centres, rays through them, ray-plane hits (float64)."""
import numpy as np


def normalize(a):
    a = np.asarray(a, np.float64)
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def pixel_centres(width, height):
    """Screen coordinates (sx, sy) of every pixel centre, in frame order (top row first, y up)."""
    r, c = np.mgrid[0:height, 0:width]
    return c + 0.5, (height - 1 - r) + 0.5


def rays(camera, width, height, sx, sy):
    """World-space ray origins and unit directions through screen points (sx, sy)."""
    inv = np.linalg.inv(camera.projection @ camera.view)
    nx = np.asarray(sx, np.float64) / width * 2 - 1
    ny = np.asarray(sy, np.float64) / height * 2 - 1

    def unproject(z):
        p = np.stack([nx, ny, np.full_like(nx, z), np.ones_like(nx)], axis=-1) @ inv.T
        return p[..., :3] / p[..., 3:]

    near, far = unproject(-1.0), unproject(1.0)
    return near, normalize(far - near)


def ray_plane(origin, direction, point, normal):
    normal = np.asarray(normal, np.float64)
    t = ((np.asarray(point, np.float64) - origin) @ normal) / (direction @ normal)
    return origin + t[..., None] * direction
