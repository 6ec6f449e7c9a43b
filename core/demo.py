"""The built-in demo scene: a checker floor running to the horizon (mipmaps), a
smooth sphere with a highlight (Phong shading), a flat-shaded cube, two point
lights and a spot light."""
from __future__ import annotations

import numpy as np

from .camera import look_at, perspective
from .scene import Camera, Material, Mesh, PointLight, RenderSettings, Scene, SpotLight
from .shapes import checker, cube, grid_plane, uv_sphere
from .texture import Texture


def demo_scene(width: int = 640, height: int = 360) -> Scene:
    floor_tex = Texture.from_array(checker(512, 16), colorspace="linear", name="checker")
    p, t, uv = grid_plane(size=60.0, divisions=8, uv_repeat=30.0)
    floor = Mesh(p, t, name="floor", uvs=uv, normals=np.broadcast_to([0, 0, 1], (len(t), 3, 3)),
                 material_indices=np.zeros(len(t)))

    sp, st, suv = uv_sphere(64, 32, radius=1.0)
    sphere = Mesh(sp, st, name="sphere", material_indices=np.ones(len(st)),
                  matrix=_translate(-0.9, 0.0, 1.0))
    cp, ct = cube(1.2)
    rot = np.eye(4)
    a = np.radians(30)
    rot[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    # hard edges: each corner carries its face's normal
    fn = np.cross(cp[ct[:, 1]] - cp[ct[:, 0]], cp[ct[:, 2]] - cp[ct[:, 0]])
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    cube_mesh = Mesh(cp, ct, name="cube", material_indices=np.full(len(ct), 2),
                     matrix=_translate(1.4, 0.6, 0.6) @ rot, normals=np.repeat(fn[:, None], 3, axis=1))

    materials = [
        Material("floor", kd=floor_tex, ks=(0.0, 0.0, 0.0)),
        Material("sphere", kd=(0.8, 0.15, 0.1), ks=(0.6, 0.6, 0.6), shininess=80),
        Material("cube", kd=(0.15, 0.35, 0.8), ks=(0.2, 0.2, 0.2), shininess=20),
    ]
    lights = [
        PointLight((3.0, -4.0, 5.0), intensity=40.0, color=(1.0, 0.95, 0.9), name="key"),
        PointLight((-4.0, -2.0, 3.0), intensity=12.0, color=(0.6, 0.7, 1.0), name="fill"),
        SpotLight((0.0, 3.0, 4.0), direction=(0.2, -0.6, -1.0), intensity=30.0,
                  cone_angle=np.radians(50), blend=0.3, name="spot"),
    ]
    view = look_at((0.0, -6.0, 2.6), (0.2, 0.0, 0.7))
    camera = Camera(view, perspective(np.radians(50), width / height, 0.1, 200.0))
    return Scene([floor, sphere, cube_mesh], materials, lights, camera, ambient=(0.06, 0.06, 0.07), name="demo")


def demo_settings(width: int = 640, height: int = 360, **overrides) -> RenderSettings:
    return RenderSettings(width=width, height=height, background=(0.02, 0.02, 0.03, 1.0), **overrides)


def _translate(x, y, z):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m
