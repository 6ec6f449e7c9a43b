"""Shared helpers for the tests: cameras and meshes that make expected values easy to write."""
import numpy as np

import tessera


def pixel_camera(width, height):
    """Orthographic camera whose world x, y (in z = 0) are screen pixel coordinates, y up."""
    view = tessera.look_at((width / 2, height / 2, 10.0), (width / 2, height / 2, 0.0), (0.0, 1.0, 0.0))
    return tessera.Camera(view, tessera.orthographic(width / 2, height / 2, 1.0, 100.0))


def flat_mesh(tris_xy, name="tris", z=0.0):
    """Triangles given as (T, 3, 2) screen points, as a mesh in the plane z."""
    tris_xy = np.asarray(tris_xy, np.float64)
    pos = np.concatenate([tris_xy.reshape(-1, 2), np.full((tris_xy.size // 2, 1), z)], axis=1)
    return tessera.Mesh(pos.astype(np.float32), np.arange(len(pos), dtype=np.int32).reshape(-1, 3), name=name)


def render_flat(meshes, width, height, **settings):
    """Unlit white triangles on a transparent background."""
    scene = tessera.Scene(meshes, [tessera.Material("white", kd=(1, 1, 1))], [], pixel_camera(width, height))
    return tessera.render(scene, tessera.RenderSettings(width=width, height=height, lighting="UNLIT", **settings))
