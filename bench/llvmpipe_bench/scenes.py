"""The benchmark's scenes, each built once from NumPy arrays for both renderers.

A :class:`Case` holds Tessera's scene and what GL draws for it: one
:class:`Draw` per mesh (indexed positions, normals and optional UVs, and the
index of the scene material it is shaded with). Every builder is
deterministic and registered in BUILDERS under its name, so that a child
process (the llvmpipe side with LP_NUM_THREADS=1) rebuilds the same case from
``Case.spec`` alone.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

import tessera
from tessera.shapes import checker, grid_plane, uv_sphere

W1080 = (1920, 1080)
BACKGROUND = (0.05, 0.05, 0.08, 1.0)
AMBIENT = (0.05, 0.05, 0.05)
LIGHT = dict(position=(2.0, -3.0, 3.0), intensity=25.0)
SPHERE_MATERIAL = dict(kd=(0.8, 0.3, 0.2), ks=(0.5, 0.5, 0.5), shininess=60.0)
FOV_Y, NEAR, FAR = 0.8, 0.1, 100.0
SPHERE_EYE = (0.0, -3.2, 1.0)

# (g): a torus of DONUT_SEGMENTS x DONUT_SIDES quads (two triangles each) on a floor of
# FLOOR_DIVISIONS^2 quads, seen from DONUT_EYE; tests check the stated triangle count and coverage.
DONUT_RADII = (1.0, 0.42)
DONUT_SEGMENTS, DONUT_SIDES = 250, 100
DONUT_FLOOR_SIZE, FLOOR_DIVISIONS = 4.4, 20
DONUT_EYE, DONUT_TARGET = (0.0, -3.9, 2.6), (0.0, 0.0, 0.1)
DONUT_LIGHTS = (dict(position=(2.5, -3.0, 4.0), intensity=30.0, color=(1.0, 0.93, 0.82), name="key"),
                dict(position=(-3.0, -0.5, 2.0), intensity=9.0, color=(0.55, 0.65, 1.0), name="fill"))
DONUT_TRIANGLES = 2 * DONUT_SEGMENTS * DONUT_SIDES + 2 * FLOOR_DIVISIONS ** 2
DONUT_COVERAGE = (0.4, 0.6)   # the fraction of the frame the torus and floor cover


@dataclass
class GLMesh:
    """What GL draws: indexed vertices (positions, normals, optional UVs)."""
    positions: np.ndarray   # (V, 3) float32
    normals: np.ndarray     # (V, 3) float32
    indices: np.ndarray     # (T, 3) int32
    uvs: Optional[np.ndarray] = None  # (V, 2) float32

    @property
    def bytes(self) -> int:
        """The scene data the mesh is drawn from: vertex attributes and indices."""
        return sum(a.nbytes for a in (self.positions, self.normals, self.indices, self.uvs) if a is not None)

    def tessera_mesh(self, name: str, material: int = 0) -> tessera.Mesh:
        """The same mesh for Tessera: attributes per corner (so it averages nothing)."""
        t = self.indices
        return tessera.Mesh(self.positions, t, name=name, normals=self.normals[t],
                            uvs=None if self.uvs is None else self.uvs[t],
                            material_indices=np.full(len(t), material, np.int32))


@dataclass
class Draw:
    mesh: GLMesh
    material: int   # index into the scene's materials


@dataclass
class Case:
    key: str
    label: str
    scene: tessera.Scene
    draws: list
    width: int
    height: int
    samples: int = 1
    threads: int = 0
    texture_filter: str = "TRILINEAR"
    spec: tuple = field(default=("", {}))   # (builder name, keyword arguments): see BUILDERS

    @property
    def triangles(self) -> int:
        return sum(len(d.mesh.indices) for d in self.draws)

    @property
    def scene_bytes(self) -> int:
        return sum(d.mesh.bytes for d in self.draws)

    def settings(self, threads: Optional[int] = None) -> tessera.RenderSettings:
        return tessera.RenderSettings(
            self.width, self.height, aa="MSAA" if self.samples > 1 else "NONE",
            aa_samples=self.samples if self.samples > 1 else 4, texture_filter=self.texture_filter,
            background=BACKGROUND, threads=self.threads if threads is None else threads)


BUILDERS: dict = {}


def builder(fn):
    """Register a case builder; it is called with keyword arguments only, which become the case's spec."""
    def build(**kwargs) -> Case:
        case = fn(**kwargs)
        case.spec = (fn.__name__, kwargs)
        return case
    build.__name__ = build.__qualname__ = fn.__name__
    build.__doc__ = fn.__doc__
    BUILDERS[fn.__name__] = build
    return build


def build(spec) -> Case:
    name, kwargs = spec
    if name not in BUILDERS:
        raise ValueError(f"unknown case builder {name!r} (known: {sorted(BUILDERS)})")
    return BUILDERS[name](**kwargs)


def camera(eye, target, aspect, up=(0.0, 0.0, 1.0)) -> tessera.Camera:
    return tessera.Camera(tessera.look_at(eye, target, up), tessera.perspective(FOV_Y, aspect, NEAR, FAR))


_SPHERES: dict = {}


def sphere_arrays(rings: int):
    """uv_sphere(2 rings, rings): about 4 rings^2 triangles; unit normals per vertex."""
    if rings not in _SPHERES:
        p, t, _ = uv_sphere(2 * rings, rings)
        n = (p / np.linalg.norm(p, axis=1, keepdims=True)).astype(np.float32)
        _SPHERES[rings] = (p, t, n)
    return _SPHERES[rings]


def sphere_scene(p, t, n, width, height) -> tessera.Scene:
    mesh = tessera.Mesh(p, t, name="sphere", normals=n[t])
    return tessera.Scene([mesh], [tessera.Material("sphere", **SPHERE_MATERIAL)],
                         [tessera.PointLight(**LIGHT)], camera(SPHERE_EYE, (0, 0, 0), width / height),
                         ambient=AMBIENT)


@builder
def sphere_case(key, label, rings, size=W1080, samples=1) -> Case:
    p, t, n = sphere_arrays(rings)
    W, H = size
    return Case(key, label, sphere_scene(p, t, n, W, H), [Draw(GLMesh(p, n, t), 0)], W, H, samples)


@builder
def fill_case(key, label, samples) -> Case:
    """A 71 x 71-quad plane (10,082 triangles) facing the camera and filling the whole 1080p view."""
    p, t, _ = grid_plane(3.6, 71)
    n = np.tile(np.float32([0, 0, 1]), (len(p), 1))
    W, H = W1080
    cam = camera((0.0, 0.0, 2.0), (0.0, 0.0, 0.0), W / H, up=(0.0, 1.0, 0.0))
    mat = tessera.Material("wall", kd=(0.6, 0.65, 0.7), ks=(0.4, 0.4, 0.4), shininess=40)
    mesh = GLMesh(p, n, t)
    scene = tessera.Scene([mesh.tessera_mesh("wall")], [mat], [tessera.PointLight((0.4, 0.3, 1.2), 3.0)], cam,
                          ambient=AMBIENT)
    return Case(key, label, scene, [Draw(mesh, 0)], W, H, samples)


def plane_mesh(size: float, divisions: int, repeat: float) -> GLMesh:
    """grid_plane as an indexed mesh facing +z, with its UVs per vertex."""
    p, t, uv = grid_plane(size, divisions, uv_repeat=repeat)
    uv_v = np.zeros((len(p), 2), np.float32)
    uv_v[t.ravel()] = uv.reshape(-1, 2)
    if not np.array_equal(uv_v[t], uv):
        raise AssertionError("grid_plane's UVs are not per vertex")
    return GLMesh(p, np.tile(np.float32([0, 0, 1]), (len(p), 1)), t, uv_v)


@builder
def textured_case(key, label, texture_filter="TRILINEAR") -> Case:
    """A checker floor (200 x 200 quads, 80k triangles, 1024^2 texture, 100 repeats) to the horizon."""
    mesh = plane_mesh(200.0, 200, 100.0)
    tex = tessera.Texture.from_array(checker(1024, 16), colorspace="linear", name="checker")
    W, H = W1080
    cam = camera((0.0, -8.0, 1.5), (0.0, 0.0, 0.5), W / H)
    mat = tessera.Material("floor", kd=tex, ks=(0.2, 0.2, 0.2), shininess=30)
    scene = tessera.Scene([mesh.tessera_mesh("floor")], [mat], [tessera.PointLight((0.0, 0.0, 4.0), 40.0)], cam,
                          ambient=(0.1, 0.1, 0.1))
    return Case(key, label, scene, [Draw(mesh, 0)], W, H, 1, texture_filter=texture_filter)


def torus_mesh(radii=DONUT_RADII, segments=DONUT_SEGMENTS, sides=DONUT_SIDES) -> GLMesh:
    """A torus resting on z = 0 around the z axis: 2 segments sides triangles, counter-clockwise seen from
    outside. u runs once around the ring, v once around the tube from its outer equator over the top;
    the seams have their own vertices so the UVs do not wrap back."""
    R, r = radii
    theta = np.linspace(0.0, 2 * np.pi, segments + 1)[:, None]
    phi = np.linspace(0.0, 2 * np.pi, sides + 1)[None, :]
    ring = R + r * np.cos(phi)
    pos = np.stack(np.broadcast_arrays(ring * np.cos(theta), ring * np.sin(theta), r + r * np.sin(phi)), -1)
    nrm = np.stack(np.broadcast_arrays(np.cos(phi) * np.cos(theta), np.cos(phi) * np.sin(theta), np.sin(phi)), -1)
    uv = np.stack(np.broadcast_arrays(theta / (2 * np.pi), phi / (2 * np.pi)), -1)
    idx = np.arange((segments + 1) * (sides + 1)).reshape(segments + 1, sides + 1)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return GLMesh(pos.reshape(-1, 3).astype(np.float32), nrm.reshape(-1, 3).astype(np.float32),
                  tris.astype(np.int32), uv.reshape(-1, 2).astype(np.float32))


def donut_texture(width: int = 1024, height: int = 512, seed: int = 12) -> np.ndarray:
    """Linear RGB (height, width, 3), row 0 at v = 0: dough below, pink icing with a wavy edge and
    sprinkles over the top of the tube (v from about 0.05 to 0.45)."""
    rng = np.random.default_rng(seed)
    u = (np.arange(width) + 0.5) / width
    v = (np.arange(height) + 0.5) / height
    shade = 0.9 + 0.1 * np.sin(2 * np.pi * (7 * u[None, :] + 3 * v[:, None]))
    img = np.empty((height, width, 3), np.float32)
    img[:] = np.float32([0.62, 0.36, 0.14]) * shade[..., None]
    wave = 0.03 * np.sin(2 * np.pi * 13 * u) + 0.015 * np.sin(2 * np.pi * 31 * u + 1.0)
    icing = (v[:, None] > 0.05 + wave[None, :]) & (v[:, None] < 0.45 - wave[None, :])
    img[icing] = np.float32([0.85, 0.32, 0.5])
    palette = np.float32([[0.9, 0.85, 0.2], [0.15, 0.45, 0.9], [0.95, 0.95, 0.95], [0.2, 0.7, 0.3]])
    for _ in range(600):
        x, y = int(rng.integers(0, width - 12)), int(rng.integers(int(0.1 * height), int(0.4 * height)))
        w, h = (10, 3) if rng.random() < 0.5 else (3, 10)
        img[y:y + h, x:x + w] = palette[rng.integers(len(palette))]
    return img


@builder
def donut_case(key, label, samples=1) -> Case:
    """(g): a textured 50,000-triangle torus on a textured 800-triangle floor, two coloured point lights,
    covering about half of 1920x1080."""
    W, H = W1080
    donut = torus_mesh()
    floor = plane_mesh(DONUT_FLOOR_SIZE, FLOOR_DIVISIONS, 4.0)
    donut_tex = tessera.Texture.from_array(donut_texture(), colorspace="linear", origin="bottom", name="donut")
    floor_tex = tessera.Texture.from_array(checker(1024, 8, a=(0.7, 0.62, 0.5), b=(0.32, 0.27, 0.22)),
                                           colorspace="linear", name="tiles")
    materials = [tessera.Material("donut", kd=donut_tex, ks=(0.35, 0.35, 0.35), shininess=50),
                 tessera.Material("floor", kd=floor_tex, ks=(0.1, 0.1, 0.1), shininess=12)]
    scene = tessera.Scene([donut.tessera_mesh("donut", 0), floor.tessera_mesh("floor", 1)], materials,
                          [tessera.PointLight(**light) for light in DONUT_LIGHTS],
                          camera(DONUT_EYE, DONUT_TARGET, W / H), ambient=AMBIENT)
    return Case(key, label, scene, [Draw(donut, 0), Draw(floor, 1)], W, H, samples)
