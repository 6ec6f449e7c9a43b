"""The memory budget, checked before anything is loaded.

A render needs its frame buffers (known from the render settings), Blender's
own render result (float32 RGBA Combined and each pass, per view, plus the
colour-managed copy it makes to write a file), and its
textures (each a float32 RGBA mip pyramid: 16 bytes a texel, times 4/3). Both
are estimated here from what Blender knows without reading any pixel: the
resolution, samples and passes, and each image's size from its file's header
(OpenImageIO opens the header only) or from Blender's data for generated and
packed images. Only images that a rendered material samples count. If the sum
is over ``scene.tessera.memory_budget`` the render stops with a message that
names the setting and what dominates, before the exporter reads a texture.
Core checks the full estimate again (with the triangles) once the scene is
built; its error is reworded here the same way.
"""
from __future__ import annotations

import os

import tessera

SETTING = "Render Properties > Performance > Memory Budget, scene.tessera.memory_budget"
TEXEL_BYTES = 16 * 4 / 3       # float32 RGBA level 0 and its pyramid
# Blender result channels a core pass becomes (mesh: Object Index and InstanceID; triangle: Material Index;
# NormalCamera's 3 more beside Normal are not counted)
PASS_CHANNELS = {"depth": 1, "normal": 3, "uv": 3, "mesh": 2, "triangle": 1, "distance": 1, "vector": 4,
                 "position": 3, "mist": 1, "emission": 3, "diffuse_color": 3,
                 # three RGBA passes at Blender's default pass_cryptomatte_depth (6)
                 "cryptomatte_object": 12, "cryptomatte_material": 12, "cryptomatte_asset": 12}
RESULT_PART = "Blender's render result"


def available_memory() -> int:
    """MemAvailable of /proc/meminfo in bytes (0 if unknown)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 0


def budget_bytes(props) -> float:
    """The budget in bytes: the setting in GiB or, at 0, core's default (three
    quarters of the machine's memory) but no more than the memory available now:
    other programs' memory is not ours to take, and going over it gets Blender
    killed with the user's work."""
    gib = float(props.memory_budget)
    if gib > 0:
        return gib * 2**30
    from .texture_cache import TEXTURES

    default = tessera.default_memory_budget()
    free = available_memory()
    # the cached textures are counted again by the estimate: their memory is ours to reuse
    return min(default, free + TEXTURES.nbytes) if free > 0 else default


def result_bytes(width: int, height: int, passes, views: int) -> int:
    """Blender's side of a frame: its float32 result (Combined and passes) per view and a
    colour-managed float RGBA copy when it writes the file."""
    channels = 4 + sum(PASS_CHANNELS[p] for p in passes)
    return width * height * 4 * (channels * views + 4)


def _file_size(path: str):
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(path)
    if inp is None:
        return None
    try:
        spec = inp.spec()
        return spec.width, spec.height
    finally:
        inp.close()


def image_size(image):
    """(width, height) of a Blender image without loading its pixels, or None if unknown."""
    from .textures import image_path

    if image.source == "GENERATED":
        return int(image.generated_width), int(image.generated_height)
    if image.source in ("FILE", "SEQUENCE", "TILED") and image.packed_file is None and not image.has_data:
        path = image_path(image)     # the exporter's own rule (UDIM: the first tile; a sequence: its first file)
        if not path or not os.path.isfile(path):
            return None      # missing: the exporter warns and renders magenta
        try:
            return _file_size(path)
        except (OSError, RuntimeError, ValueError):
            return None
    w, h = image.size[:]     # packed, movie or already loaded: Blender has it
    return (int(w), int(h)) if w and h else None


def sampled_images(depsgraph) -> dict:
    """{image name: image} of the Image Texture nodes whose colour a material of the
    depsgraph uses (its materials are those of what this view layer renders; one pass
    over its datablocks, not over every instance)."""
    import bpy

    images: dict = {}
    for datablock in depsgraph.ids:
        if not isinstance(datablock, bpy.types.Material) or datablock.node_tree is None:
            continue
        for node in datablock.node_tree.nodes:
            if node.bl_idname == "ShaderNodeTexImage" and node.image is not None \
                    and node.outputs["Color"].is_linked:
                images[node.image.name_full] = node.image
    return images


def texture_parts(depsgraph) -> tuple:
    """(estimated bytes of all sampled textures, a description of the largest)."""
    sizes = {}
    for name, image in sampled_images(depsgraph).items():
        size = image_size(image)
        if size is not None:
            sizes[name] = size
    if not sizes:
        return 0, ""
    total = sum(w * h * TEXEL_BYTES for w, h in sizes.values())
    top = max(sizes, key=lambda n: sizes[n][0] * sizes[n][1])
    w, h = sizes[top]
    return int(total), (f"{len(sizes)} texture{'s' if len(sizes) > 1 else ''}, the largest image '{top}' "
                        f"{w}x{h} at {w * h * TEXEL_BYTES / 2**30:.2f} GiB")


def probe_settings(scene, props, passes, samples) -> tessera.RenderSettings:
    """The settings' part that sizes the frame buffers, known before the export."""
    from .camera import render_size

    width, height = render_size(scene.render)
    if width < 1 or height < 1:
        raise ValueError(f"scene '{scene.name}': render size {width}x{height} has no pixels")
    return tessera.RenderSettings(width=width, height=height, aa=props.aa, aa_samples=samples, passes=passes,
                                  threads=props.threads, memory_budget=1e38)


def check_before_export(depsgraph, settings: tessera.RenderSettings, budget: float, views: int = 1) -> int:
    """Raise tessera.MemoryBudgetError if frame buffers, Blender's result and textures
    alone exceed the budget; else return the bytes of Blender's result (not core's to count)."""
    parts = {"frame buffers": tessera.frame_memory(settings),
             RESULT_PART: result_bytes(settings.width, settings.height, settings.passes, views)}
    if sum(parts.values()) <= budget:      # no need to look at the images
        textures, what = texture_parts(depsgraph)
        if textures:
            parts[f"textures ({what})"] = textures
    tessera.check_budget(parts, budget, SETTING)
    return parts[RESULT_PART]


def reworded(error: tessera.MemoryBudgetError, result: int = 0) -> str:
    """Core's budget error (core was given the budget less Blender's ``result`` bytes),
    naming the Blender setting instead of RenderSettings.memory_budget."""
    parts = dict(error.parts)
    if result:
        parts[RESULT_PART] = result
    try:
        tessera.check_budget(parts, error.budget + result, SETTING)
    except tessera.MemoryBudgetError as e:
        return str(e)
    return str(error)
