"""Every pass core makes, one row each (PASS_TABLE): what it holds, its element type and
channels, its background value, the stage that writes it, the buffers it is made from, the
kernel's switch, its post step and its EXR channels. The pipeline allocates, switches on,
counts and finishes the passes from these rows, Frame holds them by name, the add-on's
result layers (addon/passes.py) are keyed to them and the table in docs/architecture.md is
rendered from them (markdown_table).

Every pass but coverage, Mist, Emission, Diffuse Color and Cryptomatte comes from one
surface of each pixel, never a blend of two: the surface seen through the pixel centre
("the pixel's triangle"; under MSAA the nearest of the pixel's triangles holding the
centre, evaluated there, or where none holds it the one covering most samples, at its
point nearest the centre). The passes Cycles accumulates over a pixel's samples (Mist,
Emission, Diffuse Color) are resolved by coverage, as Combined is: the mean over the
pixel's samples (MSAA's, SSAA's sub-samples, TAA's sub-frames) of each sample's own
surface, background samples counting as the pass's background.
"""
from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from . import limits as L

# channels: one per sample of the pixel (RenderSettings.samples)
PER_SAMPLE = -1
# clear: the render's background colour (RenderSettings.background)
BACKGROUND = None

# The stages that write a pass (pipeline.py's order)
RESOLVE = "resolve"           # the kernel's per-pixel resolve, from the pixel's one surface or its samples
RASTER = "raster"             # the kernel's rasterization, per sample
POST = "post"                 # after the kernel, from the buffers it wrote
MATERIAL = "material"         # a second rasterization (material_passes.py)


@dataclass(frozen=True)
class PassSpec:
    name: str
    dtype: type
    channels: int                # per pixel; PER_SAMPLE: one per sample
    clear: object                # its value where no surface is (BACKGROUND: the render's)
    stage: str                   # RESOLVE, RASTER, POST or MATERIAL
    doc: str
    needs: tuple = ()            # the passes (buffers) it is made from
    kernel_flag: str = ""        # the frame parameter (records.h P_*) that has the kernel write it
    post: str = ""               # its post step (frame_passes.POST_STEPS)
    exr: tuple = ()              # its EXR channels (post.write_image); () for "<name>.0", "<name>.1", ...
    public: bool = True          # a name RenderSettings.passes takes and files are written with
    ids: str = ""                # reads the pixel_id buffer as "triangle" or "mesh" numbers
    supersampled: str = "centre" # SSAA's k x k sub-samples into a pixel: "centre", "mean", "sum", "centre/k"
    alias_of: str = ""           # the same array as another pass, under this name

    @property
    def in_kernel(self) -> bool:
        return self.stage in (RESOLVE, RASTER)

    def shape(self, height: int, width: int, samples: int) -> tuple:
        channels = samples if self.channels == PER_SAMPLE else self.channels
        return (height, width) if channels == 1 and self.channels != PER_SAMPLE else (height, width, channels)

    def bytes_per_pixel(self, samples: int) -> int:
        return np.dtype(self.dtype).itemsize * (samples if self.channels == PER_SAMPLE else self.channels)


F32, I32, INF = np.float32, np.int32, float("inf")
PASS_TABLE = (
    PassSpec("color", F32, 4, BACKGROUND, RESOLVE, "Combined: linear, premultiplied alpha", public=False,
             supersampled="mean"),
    PassSpec("depth", F32, 1, INF, RESOLVE, "axial camera depth (z in camera space; Cycles' Depth), +inf for "
             "background", kernel_flag="P_PASS_DEPTH", exr=("Z",)),
    PassSpec("distance", F32, 1, INF, POST, "Euclidean distance from the camera centre to the surface along the "
             "pixel centre's ray, +inf for background (depth is not distance)", needs=("depth",),
             post="distance", exr=("distance",)),
    PassSpec("normal", F32, 3, 0.0, RESOLVE, "world-space shading normal", kernel_flag="P_PASS_NORMAL",
             exr=("normal.X", "normal.Y", "normal.Z")),
    PassSpec("uv", F32, 2, 0.0, RESOLVE, "texture coordinates", kernel_flag="P_PASS_UV", exr=("uv.U", "uv.V")),
    PassSpec("position", F32, 3, 0.0, POST, "Cycles' Position: the world-space point of the surface (the depth "
             "pass's point on the pixel centre's ray)", needs=("depth",), post="position"),
    PassSpec("coverage", I32, PER_SAMPLE, 0, RASTER, "triangles covering each sample before the depth test",
             kernel_flag="P_PASS_COVERAGE", supersampled="sum"),
    PassSpec("pixel_id", I32, 1, L.MESH_NONE, RESOLVE, "the pixel's triangle's number, or its mesh's where no "
             "pass asks for triangles (the id table the kernel looks each triangle up in)",
             kernel_flag="P_PASS_MESH_INDEX", public=False),
    PassSpec("triangle", I32, 1, L.TRIANGLE_NONE, POST, "the pixel's triangle, numbered over Scene.meshes' "
             "triangles in order (mesh 0's first, then mesh 1's...)", needs=("pixel_id",), post="ids",
             ids="triangle", exr=("triangle",)),
    PassSpec("mesh", I32, 1, L.MESH_NONE, POST, "the index in Scene.meshes of the pixel's triangle's mesh",
             needs=("pixel_id",), post="ids", ids="mesh", exr=("mesh",)),
    PassSpec("mesh_index", I32, 1, L.MESH_NONE, POST, "the mesh pass for the core's own use (TAA's "
             "reprojection), never written to files", needs=("mesh",), public=False, alias_of="mesh"),
    PassSpec("vector", F32, 4, 0.0, POST, "Cycles' Vector pass (motion.py): the pixel's surface point's motion in "
             "pixels, (previous - now, now - next) as (x, y, x, y), y up", needs=("pixel_id",), post="vector",
             ids="triangle", exr=("vector.X", "vector.Y", "vector.Z", "vector.W"), supersampled="centre/k"),
    PassSpec("sample_triangle", I32, PER_SAMPLE, L.TRIANGLE_NONE, RASTER, "each sample's visible triangle",
             kernel_flag="P_PASS_SAMPLE_TRIANGLE", public=False),
    PassSpec("mist", F32, 1, 1.0, POST, "Cycles' Mist: per sample m = clamp((d - start) / depth, 0, 1) ** falloff, "
             "d the distance from the camera to the surface the sample's ray meets (orthographic: its axial "
             "depth), with Scene.mist; the pixel is 1 - mean(1 - m)", needs=("sample_triangle",), post="mist",
             supersampled="mean"),
    PassSpec("material_color", F32, 4, 0.0, MATERIAL, "the second rasterization's Combined while it runs beside "
             "this frame", public=False),
    PassSpec("emission", F32, 3, 0.0, MATERIAL, "Cycles' Emission: Material.emission, resolved by coverage",
             needs=("material_color",)),
    PassSpec("diffuse_color", F32, 3, 0.0, MATERIAL, "Cycles' Diffuse Color: the diffuse albedo the shading uses, "
             "Material.kd times its texture (and vertex colours), resolved by coverage. Cycles' Principled also "
             "takes off the share its specular layer reflects, which Blinn-Phong's k_d, summed with the "
             "specular, keeps", needs=("material_color",)),
    PassSpec("cryptomatte_object", I32, 0, 0, POST, "Cryptomatte (cryptomatte.py): each pixel's object ids ranked "
             "by the share of its samples whose visible triangle they name", needs=("sample_triangle",),
             post="cryptomatte"),
    PassSpec("cryptomatte_material", I32, 0, 0, POST, "Cryptomatte: the same for materials",
             needs=("sample_triangle",), post="cryptomatte"),
    PassSpec("cryptomatte_asset", I32, 0, 0, POST, "Cryptomatte: the same for top-level parents",
             needs=("sample_triangle",), post="cryptomatte"),
)
SPECS = {spec.name: spec for spec in PASS_TABLE}
PASSES = tuple(spec.name for spec in PASS_TABLE if spec.public)
# Names RenderSettings.passes takes beside PASSES, for the core's own use
INTERNAL_PASSES = tuple(spec.name for spec in PASS_TABLE if not spec.public and spec.stage == POST)
# Written by the kernel, as render_tiles' buffers out_<name> (kernels/kernel_frame.h)
KERNEL_PASSES = tuple(spec.name for spec in PASS_TABLE if spec.in_kernel)
CRYPTOMATTE_PASSES = tuple(spec.name for spec in PASS_TABLE if spec.post == "cryptomatte")
MATERIAL_PASSES = tuple(spec.name for spec in PASS_TABLE if spec.stage == MATERIAL and spec.public)
# The passes kept in a Frame (colour and the Cryptomatte samples are its own fields)
FRAME_PASSES = tuple(spec.name for spec in PASS_TABLE if spec.name != "color" and spec.post != "cryptomatte"
                     and (spec.public or spec.stage == POST))


def needed(passes) -> tuple:
    """``passes`` and every pass they are made from, in PASS_TABLE's order; Combined always."""
    names, todo = {"color"}, list(passes)
    while todo:
        name = todo.pop()
        if name not in names:
            names.add(name)
            todo.extend(SPECS[name].needs)
    return tuple(spec.name for spec in PASS_TABLE if spec.name in names)


def pixel_ids(passes) -> str:
    """What the pixel_id buffer holds for ``passes``: triangle numbers if a pass reads them, else meshes'."""
    return "triangle" if any(SPECS[n].ids == "triangle" for n in needed(passes)) else "mesh"


def frame_bytes_per_pixel(passes, samples: int) -> int:
    """The bytes per pixel of the frame's passes and buffers: a pass that is another's array costs
    nothing, nor does an id pass that is the pixel_id buffer as it is."""
    held = pixel_ids(passes)
    total = 0
    for name in needed(passes):
        spec = SPECS[name]
        if spec.alias_of or (spec.post == "ids" and spec.ids == held) or spec.post == "cryptomatte":
            continue
        total += spec.bytes_per_pixel(samples)
    return total


def kernel_flags(passes) -> dict:
    """The frame parameters (P_*) switching on the kernel's writes of ``passes`` and their buffers."""
    wanted = needed(passes)
    return {spec.kernel_flag: spec.name in wanted for spec in PASS_TABLE if spec.kernel_flag}


# Blender's falloff names -> Cycles' exponent (blender/sync: film mist_falloff)
MIST_FALLOFFS = {"QUADRATIC": 2.0, "LINEAR": 1.0, "INVERSE_QUADRATIC": 0.5}


@dataclass
class Mist:
    """The world's mist settings (Blender's World > Mist Pass): the distance where mist starts,
    the distance over which it reaches 1, and the falloff's name (MIST_FALLOFFS)."""
    start: float = 5.0
    depth: float = 25.0
    falloff: str = "QUADRATIC"

    def __post_init__(self):
        for name in ("start", "depth"):
            value = getattr(self, name)
            if (not isinstance(value, numbers.Real) or isinstance(value, bool)
                    or not np.isfinite(value) or value < 0):
                raise ValueError(f"mist: {name} {value!r} must be a finite number >= 0")
            setattr(self, name, float(value))
        if not isinstance(self.falloff, str) or self.falloff not in MIST_FALLOFFS:
            raise ValueError(f"mist: falloff {self.falloff!r} is not one of {tuple(MIST_FALLOFFS)}")

    def of_distance(self, d: np.ndarray) -> np.ndarray:
        """Cycles' mist of distances ``d`` (a depth of 0 makes every distance 0, as Cycles' inverse does)."""
        inverse = 1.0 / self.depth if self.depth > 0 else 0.0
        m = np.clip((d - self.start) * inverse, 0.0, 1.0)
        exponent = MIST_FALLOFFS[self.falloff]
        return m if exponent == 1.0 else m * m if exponent == 2.0 else np.sqrt(m)



def asked(kind: tuple, passes) -> tuple:
    """The passes of ``kind`` that ``passes`` ask for, in ``kind``'s order."""
    return tuple(p for p in kind if p in passes)


def markdown_table() -> str:
    """The pass table of docs/architecture.md."""
    lines = ["| pass | holds | type | channels | background | written by | made from | kernel switch |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for spec in PASS_TABLE:
        name = f"`{spec.name}`" if spec.public else f"(`{spec.name}`)"
        channels = ("per sample" if spec.channels == PER_SAMPLE else "ids" if spec.post == "cryptomatte"
                    else str(spec.channels))
        clear = ("the render's" if spec.clear is BACKGROUND else "-" if spec.post == "cryptomatte"
                 else f"{spec.clear:g}")
        step = (f"{spec.stage} ({spec.post})" if spec.post else f"{spec.stage} (the {spec.alias_of} pass)"
                if spec.alias_of else spec.stage)
        lines.append(f"| {name} | {spec.doc} | {np.dtype(spec.dtype).name} | {channels} | {clear} | {step} | "
                     f"{', '.join(spec.needs) or '-'} | {spec.kernel_flag or '-'} |")
    return "\n".join(lines)
