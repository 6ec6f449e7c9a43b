"""The scene model: plain data, validated when constructed.

Every constructor checks shapes, dtypes, index ranges and finiteness and raises
``ValueError`` naming the object and the first bad element, so that a render
never starts on data it would have to abandon half way.
"""
from __future__ import annotations

import numbers
import os
from dataclasses import dataclass, field
from collections.abc import Hashable
from typing import Optional, Sequence, Union

import numpy as np

from .limits import LIGHTING_CODES, SHADING_CODES
from .passes import INTERNAL_PASSES, PASSES, Mist  # noqa: F401  (tessera.scene.PASSES; their definitions)
from .texture import FILTERS, WRAP_MODES, Texture

LIGHTING_MODES = tuple(LIGHTING_CODES)   # in code order (kernels/records.h)
SHADING_MODES = tuple(SHADING_CODES)
AA_MODES = ("NONE", "SSAA", "MSAA", "FXAA", "TAA")
MSAA_COUNTS = (1, 2, 4, 8, 16)
# SSAA k x k: aa_samples counts the samples per pixel, k^2
SSAA_COUNTS = (4, 9, 16)
# Everything reaches the kernels as float32: a larger finite value would arrive as inf.
_F32_MAX = float(np.finfo(np.float32).max)


def _first_bad(mask: np.ndarray) -> tuple:
    return tuple(int(i) for i in np.argwhere(mask)[0])


def _numbers(what: str, value) -> np.ndarray:
    """``np.asarray`` that accepts real numbers only.

    NumPy would parse numeric strings, cast bools and drop imaginary parts, and
    reports ragged lists in a message that names nothing."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: expected numbers, got a ragged or non-numeric {type(value).__name__}") from None
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"{what}: expected numbers, got dtype {arr.dtype}")
    return arr


def _as_array(what: str, value, dtype, shape_tail: tuple, allow_cast: bool = True) -> np.ndarray:
    """Convert to a C-contiguous array of ``dtype`` whose trailing shape is ``shape_tail``."""
    arr = _numbers(what, value)
    if np.dtype(dtype).kind == "i" and arr.dtype.kind == "f":
        if arr.size and not np.all(np.isfinite(arr) & (arr == np.round(arr))):
            bad = _first_bad(~(np.isfinite(arr) & (arr == np.round(arr))))
            raise ValueError(f"{what}: expected integers, element {bad} is {arr[bad]}")
    if arr.ndim != 1 + len(shape_tail) or tuple(arr.shape[1:]) != shape_tail:
        want = "(N, " + ", ".join(str(s) for s in shape_tail) + ")" if shape_tail else "(N,)"
        raise ValueError(f"{what}: expected shape {want}, got {arr.shape}")
    # The cast below would wrap integers and overflow floats silently.
    if np.dtype(dtype).kind == "i":
        lo, hi = np.iinfo(dtype).min, np.iinfo(dtype).max
        if arr.dtype.kind == "f":  # as NumPy scalars they compare in float64, not in float16
            lo, hi = np.float64(lo), np.float64(hi)
        out = (arr < lo) | (arr > hi)
        if out.any():
            bad = _first_bad(out)
            raise ValueError(f"{what}: element {bad} = {arr[bad]} is out of range for {np.dtype(dtype).name}")
    elif np.dtype(dtype) == np.float32 and arr.dtype.kind == "f" and arr.dtype.itemsize > 4:
        out = np.isfinite(arr) & (np.abs(arr) > _F32_MAX)
        if out.any():
            bad = _first_bad(out)
            raise ValueError(f"{what}: element {bad} is {arr[bad]}, too large for float32")
    return np.ascontiguousarray(arr, dtype=dtype)


def _check_finite(what: str, arr: np.ndarray) -> None:
    finite = np.isfinite(arr)
    if not finite.all():
        bad = _first_bad(~finite)
        raise ValueError(f"{what}: element {bad} is {arr[bad]} (NaN/Inf not allowed)")


def _matrix(what: str, value) -> np.ndarray:
    m = _numbers(what, value).astype(np.float64)
    if m.shape != (4, 4):
        raise ValueError(f"{what}: expected a 4x4 matrix, got shape {m.shape}")
    _check_finite(what, m)
    return m


def _vector(what: str, value, size: int, allow_negative: bool = True, expected: str = "",
            bound: float = _F32_MAX) -> np.ndarray:
    c = _numbers(what, value).astype(np.float64)
    if c.shape != (size,):
        raise ValueError(f"{what}: expected {expected or f'{size} numbers'}, got shape {c.shape}")
    for i, x in enumerate(c):
        if not np.isfinite(x):
            raise ValueError(f"{what}: component {i} is {x} (NaN/Inf not allowed)")
        if abs(x) > bound:
            raise ValueError(f"{what}: component {i} is {x}, too large for float32")
        if x < 0 and not allow_negative:
            raise ValueError(f"{what}: component {i} is {x} (must be >= 0)")
    return c


def _rgb(what: str, value, allow_negative: bool = False) -> np.ndarray:
    c = _numbers(what, value)
    if c.ndim == 0:
        c = np.repeat(c, 3)
    return _vector(what, c, 3, allow_negative, "a scalar or an RGB triple")


def _direction(what: str, value) -> np.ndarray:
    d = _vector(what, value, 3, bound=np.inf)  # only its direction reaches the kernels
    # Scale before normalizing: the squared length of (1e200, 0, 0) overflows to
    # inf and that of (1e-200, 0, 0) underflows to 0.
    scale = np.abs(d).max()
    if scale == 0:
        raise ValueError(f"{what} is the zero vector")
    d = d / scale
    return d / np.linalg.norm(d)


def _scalar(what: str, value, minimum: float = 0.0) -> float:
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "fiu":
        value = value.item()
    # float() would also take "1.5" and True: both are mistakes upstream, not numbers.
    if not isinstance(value, numbers.Real) or isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{what}: expected a number, got {value!r}")
    try:
        x = float(value)
    except OverflowError:  # an int beyond float range
        x = float("inf") if value > 0 else float("-inf")
    if not np.isfinite(x) or x < minimum:
        raise ValueError(f"{what}: {x} is not a finite number >= {minimum}")
    if abs(x) > _F32_MAX:
        raise ValueError(f"{what}: {x} is too large for float32")
    return x


def _is_int(value) -> bool:
    # bool is an int subclass, but width=True is not a width.
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def _choice(what: str, value, allowed: tuple) -> str:
    # Only strings: `in` would compare an array element-wise, or match 1 == True.
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{what} {value!r} is not one of {allowed}")
    return value


def _items(what: str, value, kind: str) -> list:
    try:
        return list(value)
    except TypeError:
        raise ValueError(f"{what}: expected a list of {kind}, got {type(value).__name__}") from None


@dataclass
class Material:
    """Blinn-Phong coefficients. ``kd`` is an RGB value or a :class:`Texture`.

    ``ka`` defaults to ``kd`` (ambient light lit by the surface colour, as in
    most renderers); ``emission`` is added to the ambient term. Under UNLIT
    lighting a surface shows ``kd + emission``: the Blinn-Phong sum under a
    white ambient light of 1 and no other light. A ``holdout`` material hides
    what is behind it like any surface but is written as transparent black
    (colour and alpha 0), as Blender's holdout collections are.
    """

    name: str = "material"
    kd: Union[Sequence[float], Texture] = (0.8, 0.8, 0.8)
    ks: Sequence[float] = (0.0, 0.0, 0.0)
    shininess: float = 32.0
    ka: Optional[Sequence[float]] = None
    emission: Sequence[float] = (0.0, 0.0, 0.0)
    wrap: str = "REPEAT"
    # Per-material texture filter; None follows RenderSettings.texture_filter.
    filter: Optional[str] = None
    holdout: bool = False

    def __post_init__(self):
        where = f"material '{self.name}'"
        if isinstance(self.kd, Texture):
            self.texture: Optional[Texture] = self.kd
            self.kd_value = np.ones(3)
        else:
            self.texture = None
            self.kd_value = _rgb(f"{where}: kd", self.kd)
        self.ks = _rgb(f"{where}: ks", self.ks)
        self.shininess = _scalar(f"{where}: shininess", self.shininess)
        self.ka = None if self.ka is None else _rgb(f"{where}: ka", self.ka)
        self.emission = _rgb(f"{where}: emission", self.emission)
        _choice(f"{where}: wrap", self.wrap, WRAP_MODES)
        if self.filter is not None:
            _choice(f"{where}: filter", self.filter, FILTERS)
        if not isinstance(self.holdout, (bool, np.bool_)):
            raise ValueError(f"{where}: holdout must be True or False, not {self.holdout!r}")
        self.holdout = bool(self.holdout)


@dataclass
class MeshPose:
    """A mesh at another instant of its animation (the previous or the next frame, which
    the vector pass needs): its ``matrix`` and, for a deforming mesh, its ``positions``
    (object space, one per vertex of the mesh). None keeps the current frame's."""

    matrix: Optional[np.ndarray] = None
    positions: Optional[np.ndarray] = None


def _pose(where: str, value, n_vert: int) -> Optional[MeshPose]:
    """A validated copy of a MeshPose (None stays None)."""
    if value is None:
        return None
    if not isinstance(value, MeshPose):
        raise ValueError(f"{where} must be a MeshPose, got {type(value).__name__}")
    # Not required to be invertible: a scale animated from 0 is a real previous frame.
    matrix = None if value.matrix is None else _matrix(f"{where}.matrix", value.matrix)
    positions = None
    if value.positions is not None:
        positions = _as_array(f"{where}.positions", value.positions, np.float32, (3,))
        if len(positions) != n_vert:
            raise ValueError(f"{where}.positions has {len(positions)} vertices, the mesh has {n_vert}")
        _check_finite(f"{where}.positions", positions)
    return MeshPose(matrix, positions)


@dataclass
class Mesh:
    """A triangle mesh with optional per-corner attributes.

    ``normals``, ``uvs`` and ``colors`` are per corner: shape (T, 3, k) for T
    triangles, matching ``triangles``. Without normals, vertex normals are the
    normalized average of the surrounding face normals (see shade.vertex_normals).
    ``key`` identifies the instance from one frame of an animation to the next
    (TAA's history follows each instance's ``matrix`` by it); None stands for
    its name. Meshes sharing a key get no history. ``previous`` and ``next`` (MeshPose)
    are the mesh at the previous and next frame, for the vector pass; None: it does not
    move.
    """

    positions: np.ndarray
    triangles: np.ndarray
    name: str = "mesh"
    normals: Optional[np.ndarray] = None
    uvs: Optional[np.ndarray] = None
    colors: Optional[np.ndarray] = None
    material_indices: Optional[np.ndarray] = None
    matrix: np.ndarray = field(default_factory=lambda: np.eye(4))
    key: Optional[Hashable] = None
    previous: Optional[MeshPose] = None
    next: Optional[MeshPose] = None

    def __post_init__(self):
        where = f"mesh '{self.name}'"
        try:
            hash(self.key)
        except TypeError:
            raise ValueError(f"{where}: key {self.key!r} must be hashable (a string, number or tuple)") from None
        self.positions = _as_array(f"{where}: positions", self.positions, np.float32, (3,))
        _check_finite(f"{where}: positions", self.positions)
        self.triangles = _as_array(f"{where}: triangles", self.triangles, np.int32, (3,))
        n_vert, n_tri = len(self.positions), len(self.triangles)
        out = (self.triangles < 0) | (self.triangles >= n_vert)
        if out.any():
            bad = _first_bad(out)
            raise ValueError(
                f"{where}: triangles{list(bad)} = {self.triangles[bad]} is out of range "
                f"(the mesh has {n_vert} vertices)")
        for attr, k in (("normals", 3), ("uvs", 2), ("colors", 3)):
            value = getattr(self, attr)
            if value is None:
                continue
            arr = _numbers(f"{where}: {attr}", value)
            if arr.ndim != 3 or arr.shape[:2] != (n_tri, 3) or arr.shape[2] != k:
                raise ValueError(
                    f"{where}: {attr} must be per corner with shape ({n_tri}, 3, {k}), got {arr.shape}")
            arr = _as_array(f"{where}: {attr}", arr, np.float32, (3, k))
            _check_finite(f"{where}: {attr}", arr)
            setattr(self, attr, arr)
        if self.colors is not None and (self.colors < 0).any():
            bad = _first_bad(self.colors < 0)
            raise ValueError(f"{where}: colors: element {bad} is {self.colors[bad]} (must be >= 0)")
        if self.material_indices is None:
            self.material_indices = np.zeros(n_tri, np.int32)
        else:
            self.material_indices = _as_array(
                f"{where}: material_indices", self.material_indices, np.int32, ())
            if len(self.material_indices) != n_tri:
                raise ValueError(
                    f"{where}: material_indices has {len(self.material_indices)} entries "
                    f"for {n_tri} triangles")
        self.matrix = _matrix(f"{where}: matrix", self.matrix)
        if abs(np.linalg.det(self.matrix[:3, :3])) < 1e-300:
            raise ValueError(f"{where}: matrix is singular (its 3x3 part has determinant 0)")
        self.set_poses(self.previous, self.next)

    def set_poses(self, previous: Optional[MeshPose] = None, next: Optional[MeshPose] = None) -> None:
        """Set the poses at the previous and the next frame (validated; None: it does not move)."""
        where, n_vert = f"mesh '{self.name}'", len(self.positions)
        self.previous = _pose(f"{where}: previous", previous, n_vert)
        self.next = _pose(f"{where}: next", next, n_vert)


@dataclass
class PointLight:
    """A point light: a surface at distance r receives ``intensity``·``color``/r²."""

    position: Sequence[float]
    intensity: float = 1.0
    color: Sequence[float] = (1.0, 1.0, 1.0)
    name: str = "point light"

    def __post_init__(self):
        where = f"light '{self.name}'"
        self.position = _vector(f"{where}: position", self.position, 3)
        self.intensity = _scalar(f"{where}: intensity", self.intensity)
        self.color = _rgb(f"{where}: color", self.color)


@dataclass
class SunLight:
    """A directional light: ``direction`` is where the light travels, ``irradiance`` what a facing surface receives."""

    direction: Sequence[float]
    irradiance: float = 1.0
    color: Sequence[float] = (1.0, 1.0, 1.0)
    name: str = "sun"

    def __post_init__(self):
        where = f"light '{self.name}'"
        self.direction = _direction(f"{where}: direction", self.direction)
        self.irradiance = _scalar(f"{where}: irradiance", self.irradiance)
        self.color = _rgb(f"{where}: color", self.color)


@dataclass
class SpotLight:
    """A point light restricted to a cone: full angle ``cone_angle`` (radians) around
    ``direction``, with the outer ``blend`` fraction of the cone fading smoothly."""

    position: Sequence[float]
    direction: Sequence[float]
    intensity: float = 1.0
    cone_angle: float = np.pi / 4
    blend: float = 0.15
    color: Sequence[float] = (1.0, 1.0, 1.0)
    name: str = "spot"

    def __post_init__(self):
        where = f"light '{self.name}'"
        self.position = _vector(f"{where}: position", self.position, 3)
        self.direction = _direction(f"{where}: direction", self.direction)
        self.intensity = _scalar(f"{where}: intensity", self.intensity)
        self.cone_angle = _scalar(f"{where}: cone_angle", self.cone_angle)
        if not 0 < self.cone_angle <= np.pi:
            raise ValueError(f"{where}: cone_angle {self.cone_angle} must be in (0, pi]")
        self.blend = _scalar(f"{where}: blend", self.blend)
        if self.blend > 1:
            raise ValueError(f"{where}: blend {self.blend} must be in [0, 1]")
        self.color = _rgb(f"{where}: color", self.color)


Light = Union[PointLight, SunLight, SpotLight]


@dataclass
class Camera:
    """World-to-camera (``view``) and camera-to-clip (``projection``) matrices, OpenGL
    convention: the camera looks down -z, clip space keeps -w <= x, y, z <= w."""

    view: np.ndarray
    projection: np.ndarray
    name: str = "camera"

    def __post_init__(self):
        where = f"camera '{self.name}'"
        self.view = _matrix(f"{where}: view", self.view)
        self.projection = _matrix(f"{where}: projection", self.projection)
        if abs(np.linalg.det(self.view)) < 1e-300:
            raise ValueError(f"{where}: view matrix is singular")
        p = self.projection
        self.orthographic = bool(np.allclose(p[3], (0, 0, 0, 1)))
        if not self.orthographic and not np.allclose(p[3], (0, 0, -1, 0)):
            raise ValueError(
                f"{where}: projection's last row {p[3].tolist()} is neither perspective "
                "(0, 0, -1, 0) nor orthographic (0, 0, 0, 1)")
        # A singular projection flattens the scene onto a plane: no depth, or no image.
        if abs(np.linalg.det(p)) < 1e-300:
            raise ValueError(f"{where}: projection matrix is singular")

    @property
    def position(self) -> np.ndarray:
        return np.linalg.inv(self.view)[:3, 3]

    @property
    def forward(self) -> np.ndarray:
        """Unit view direction in world space."""
        f = -np.linalg.inv(self.view)[:3, 2]
        return f / np.linalg.norm(f)


def physical_memory() -> int:
    """Bytes of physical memory of this machine (0 if the system does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return 0


def default_memory_budget() -> float:
    """Three quarters of the physical memory: the rest for the OS and the host
    application (Blender holds its own copy of the scene); 8 GiB if unknown."""
    total = physical_memory()
    return 0.75 * total if total > 0 else 8 * 2**30


@dataclass
class RenderSettings:
    width: int = 640
    height: int = 480
    lighting: str = "BLINN_PHONG"
    shading: str = "PHONG"
    aa: str = "NONE"
    aa_samples: int = 4
    texture_filter: str = "TRILINEAR"
    backface_culling: bool = False
    # Light back faces as if their normal faced the viewer (Blender's default).
    two_sided: bool = True
    background: Sequence[float] = (0.0, 0.0, 0.0, 0.0)
    passes: Sequence[str] = ()
    threads: int = 0
    # Skip the stages a scene does not need; False runs everything (for benchmarks).
    skip_unused: bool = True
    # None: three quarters of the machine's physical memory (default_memory_budget)
    memory_budget: Optional[float] = None
    # Render border: pixel bounds (x0, y0, x1, y1), half-open, y up (row 0 at the
    # bottom, as in Blender); only these pixels are computed and written.
    region: Optional[Sequence[int]] = None
    # Added to every mip level D: negative sharpens, positive blurs. TAA adds
    # -0.5 log2 N of its own, since N jittered sub-frames sample a pixel N times.
    lod_bias: float = 0.0
    # Cryptomatte's ranks kept per pixel (Blender's pass_cryptomatte_depth; 6: three RGBA layers)
    cryptomatte_levels: int = 6
    # False: a passes-only render. The data passes are made as usual, but no
    # light, texture or vertex colour is evaluated: Combined holds each
    # surface's flat base colour (the kernel's cheapest shade) and its alpha.
    color: bool = True

    def __post_init__(self):
        for name in ("width", "height"):
            v = getattr(self, name)
            if not _is_int(v) or not 1 <= v <= 65536:
                raise ValueError(f"render settings: {name} {v!r} must be an integer in [1, 65536]")
        for name, allowed in (("lighting", LIGHTING_MODES), ("shading", SHADING_MODES),
                              ("aa", AA_MODES), ("texture_filter", FILTERS)):
            _choice(f"render settings: {name}", getattr(self, name), allowed)
        if not _is_int(self.aa_samples) or self.aa_samples < 1:
            raise ValueError(f"render settings: aa_samples {self.aa_samples!r} must be an integer >= 1")
        if self.aa == "MSAA" and self.aa_samples not in MSAA_COUNTS:
            raise ValueError(f"render settings: aa_samples {self.aa_samples!r} must be one of {MSAA_COUNTS} for MSAA")
        if self.aa == "SSAA" and self.aa_samples not in SSAA_COUNTS:
            raise ValueError(f"render settings: aa_samples {self.aa_samples!r} must be one of {SSAA_COUNTS} "
                             "for SSAA (k x k samples, k = 2, 3, 4)")
        if self.aa == "TAA" and not 1 <= self.aa_samples <= 1024:
            raise ValueError(f"render settings: aa_samples {self.aa_samples!r} (TAA sub-frames) must be in [1, 1024]")
        for name in ("backface_culling", "two_sided", "skip_unused", "color"):
            v = getattr(self, name)
            if not (isinstance(v, (bool, np.bool_)) or _is_int(v) and v in (0, 1)):
                raise ValueError(f"render settings: {name} {v!r} must be True or False")
            setattr(self, name, bool(v))
        self.background = _vector("render settings: background", self.background, 4,
                                  allow_negative=False, expected="4 numbers (RGBA)")
        # A bare string would be taken apart into one-letter pass names.
        if isinstance(self.passes, (str, bytes)) or not hasattr(self.passes, "__iter__"):
            raise ValueError(f"render settings: passes {self.passes!r} must be a sequence of names such as "
                             "('depth',)")
        self.passes = tuple(self.passes)
        for i, name in enumerate(self.passes):
            if not isinstance(name, str) or name not in PASSES + INTERNAL_PASSES:
                raise ValueError(f"render settings: passes[{i}] {name!r} is not one of {PASSES}")
        if not _is_int(self.threads) or self.threads < 0:
            raise ValueError(f"render settings: threads {self.threads!r} must be an integer >= 0 (0 = all cores)")
        if self.memory_budget is None:
            self.memory_budget = default_memory_budget()
        self.memory_budget = _scalar("render settings: memory_budget", self.memory_budget)
        try:
            self.lod_bias = float(self.lod_bias)
        except (TypeError, ValueError):
            raise ValueError(f"render settings: lod_bias {self.lod_bias!r} must be a number") from None
        if not np.isfinite(self.lod_bias) or abs(self.lod_bias) > 32:
            raise ValueError(f"render settings: lod_bias {self.lod_bias!r} must be a finite number in [-32, 32]")
        if not _is_int(self.cryptomatte_levels) or not 1 <= self.cryptomatte_levels <= 16:
            raise ValueError(f"render settings: cryptomatte_levels {self.cryptomatte_levels!r} must be an "
                             "integer in [1, 16]")
        if self.aa == "TAA" and any(p.startswith("cryptomatte") for p in self.passes):
            raise ValueError("render settings: Cryptomatte needs one fixed set of samples per pixel, and TAA "
                             "blends jittered sub-frames with a history; use MSAA (its coverage samples) or "
                             "SSAA (its sub-samples)")
        if self.region is not None:
            r = tuple(self.region) if hasattr(self.region, "__iter__") else ()
            if (len(r) != 4 or not all(_is_int(v) for v in r)
                    or not (0 <= r[0] < r[2] <= self.width and 0 <= r[1] < r[3] <= self.height)):
                raise ValueError(f"render settings: region {self.region!r} must be integers (x0, y0, x1, y1) "
                                 f"with 0 <= x0 < x1 <= {self.width} and 0 <= y0 < y1 <= {self.height}")
            self.region = tuple(int(v) for v in r)

    @property
    def samples(self) -> int:
        """Samples per pixel held by one rasterization pass (MSAA's coverage samples)."""
        return self.aa_samples if self.aa == "MSAA" else 1


@dataclass
class Scene:
    meshes: Sequence[Mesh]
    materials: Sequence[Material]
    lights: Sequence[Light]
    camera: Camera
    ambient: Sequence[float] = (0.0, 0.0, 0.0)
    name: str = "scene"
    # The camera at the previous and next frame, for the vector pass; None: it does not move.
    previous_camera: Optional[Camera] = None
    next_camera: Optional[Camera] = None
    # The world's mist settings, for the mist pass; None: Blender's defaults
    mist: Optional[Mist] = None

    def __post_init__(self):
        where = f"scene '{self.name}'"
        self.meshes = _items(f"{where}: meshes", self.meshes, "Mesh objects")
        self.materials = _items(f"{where}: materials", self.materials, "Material objects") or [Material(name="default")]
        self.lights = _items(f"{where}: lights", self.lights, "lights")
        for i, m in enumerate(self.meshes):
            if not isinstance(m, Mesh):
                raise ValueError(f"{where}: meshes[{i}] must be a Mesh, got {type(m).__name__}")
        for i, m in enumerate(self.materials):
            if not isinstance(m, Material):
                raise ValueError(f"{where}: materials[{i}] must be a Material, got {type(m).__name__}")
        for i, light in enumerate(self.lights):
            if not isinstance(light, (PointLight, SunLight, SpotLight)):
                raise ValueError(f"{where}: lights[{i}] has unknown light type {type(light).__name__} "
                                 "(expected PointLight, SunLight or SpotLight)")
        for attr in ("camera", "previous_camera", "next_camera"):
            value = getattr(self, attr)
            if not isinstance(value, Camera) and not (value is None and attr != "camera"):
                raise ValueError(f"{where}: {attr} must be a Camera, got {type(value).__name__}")
        self.ambient = _rgb(f"{where}: ambient", self.ambient)
        if self.mist is None:
            self.mist = Mist()
        elif not isinstance(self.mist, Mist):
            raise ValueError(f"{where}: mist must be a tessera.Mist, got {type(self.mist).__name__}")
        for m in self.meshes:
            if len(m.material_indices):
                hi, lo = int(m.material_indices.max()), int(m.material_indices.min())
                if lo < 0 or hi >= len(self.materials):
                    bad = int(np.argmax((m.material_indices < 0) | (m.material_indices >= len(self.materials))))
                    raise ValueError(
                        f"mesh '{m.name}': material_indices[{bad}] = {m.material_indices[bad]} is out of range "
                        f"(the scene has {len(self.materials)} materials)")
