"""The Blender passes Tessera fills, one row each, keyed to the core pass each is made from,
and the ones it does not make.

A row: the view-layer flag that switches the pass on (the flag a script written for Cycles
sets; "tessera.use_pass_..." for Tessera's own), its name by Blender version (Cycles' name:
Blender 5 renamed IndexOB, IndexMA, Emit and DiffCol), its channel ids and kind, the core
pass it is made from (tessera.passes.PASS_TABLE defines it: its channels are the Blender
pass's unless the row says otherwise), and how one band of it is copied from core's frame
into Blender's order, bottom row first. Combined and Cryptomatte (cryptomatte.py) are
written beside them.

Background: Depth and Distance are written as 1e10, Cycles' value, rather than inf, so that
compositor setups made for Cycles and Eevee keep working; Mist is 1, Position, Emission and
Diffuse Color 0, as in Cycles.

Every other pass switched on (AO, the light passes, Shadow, Environment, volume passes, AOVs,
light groups...) is left out of the result with one WARNING naming each (unsupported_warning).
"""
from dataclasses import dataclass
from typing import Callable

import bpy
import numpy as np

from . import cryptomatte
from .result import BACKGROUND_DEPTH, instance_ids, material_index_table, object_index_table


def _band(values, rows, cols):
    return values[rows][::-1, cols]


def _plain(attribute):
    """A frame attribute copied as it is."""
    def plane(frame, scene, exported):
        values = getattr(frame, attribute)
        if values is None:
            return None
        return lambda out, rows, cols: np.copyto(out, _band(values, rows, cols))
    return plane


def _far(attribute):
    """Depth or Distance: 1e10 where the frame holds +inf (background)."""
    def plane(frame, scene, exported):
        values = getattr(frame, attribute)
        if values is None:
            return None

        def copy(out, rows, cols):
            np.copyto(out, _band(values, rows, cols))
            np.copyto(out, BACKGROUND_DEPTH, where=~np.isfinite(out))
        return copy
    return plane


def _uv(attribute):
    def plane(frame, scene, exported):
        if frame.uv is None:
            return None

        def copy(out, rows, cols):   # Cycles' UVA: the coverage in the third channel
            np.copyto(out[..., :2], _band(frame.uv, rows, cols))
            np.copyto(out[..., 2], _band(frame.color, rows, cols)[..., 3])
        return copy
    return plane


def _looked_up(make_table):
    """An id pass (mesh, triangle) through a table made at its first band, so that a pass the
    result lacks costs nothing; -1 (background) takes the table's trailing 0."""
    def by_attribute(attribute):
        def plane(frame, scene, exported):
            values = getattr(frame, attribute)
            if values is None:
                return None
            table = []

            def copy(out, rows, cols):
                if not table:
                    table.append(make_table(scene, exported))
                np.take(table[0], _band(values, rows, cols), out=out)
            return copy
        return plane
    return by_attribute


def _normal_camera(attribute):
    def plane(frame, scene, exported):
        if frame.normal is None:
            return None
        # row vectors: n_camera = R n_world, R the view's rotation (orthonormal: no renormalizing)
        rotation = scene.camera.view[:3, :3].T.astype(np.float32)
        return lambda out, rows, cols: np.matmul(_band(frame.normal, rows, cols), rotation, out=out)
    return plane


@dataclass(frozen=True)
class BlenderPass:
    flag: str
    names: tuple                 # ((first Blender version, its name there), ...), oldest first
    chan_id: str
    kind: str
    core: str                    # the core pass (tessera.passes.SPECS) it is made from
    # (core pass) -> ((core frame, core scene, export) -> copy(out, rows, cols), or None where the frame
    # lacks the pass)
    copy: Callable = _plain

    @property
    def name(self) -> str:
        """The pass's name in the running Blender."""
        return [name for since, name in self.names if bpy.app.version >= since][-1]

    @property
    def channels(self) -> int:
        return len(self.chan_id)

    def plane(self, frame, scene, exported):
        return self.copy(self.core)(frame, scene, exported)


ALWAYS = (4, 2, 0)
PASSES = (
    BlenderPass("use_pass_z", ((ALWAYS, "Depth"),), "Z", 'VALUE', "depth", _far),
    BlenderPass("use_pass_mist", ((ALWAYS, "Mist"),), "Z", 'VALUE', "mist"),
    BlenderPass("use_pass_position", ((ALWAYS, "Position"),), "XYZ", 'VECTOR', "position"),
    BlenderPass("use_pass_normal", ((ALWAYS, "Normal"),), "XYZ", 'VECTOR', "normal"),
    BlenderPass("use_pass_vector", ((ALWAYS, "Vector"),), "XYZW", 'VECTOR', "vector"),
    BlenderPass("use_pass_uv", ((ALWAYS, "UV"),), "UVA", 'VECTOR', "uv", _uv),
    BlenderPass("use_pass_object_index", ((ALWAYS, "IndexOB"), ((5, 0, 0), "Object Index")), "X", 'VALUE', "mesh",
                _looked_up(object_index_table)),
    BlenderPass("use_pass_material_index", ((ALWAYS, "IndexMA"), ((5, 0, 0), "Material Index")), "X", 'VALUE',
                "triangle", _looked_up(material_index_table)),
    BlenderPass("use_pass_diffuse_color", ((ALWAYS, "DiffCol"), ((5, 0, 0), "Diffuse Color")), "RGB", 'COLOR',
                "diffuse_color"),
    BlenderPass("use_pass_emit", ((ALWAYS, "Emit"), ((5, 0, 0), "Emission")), "RGB", 'COLOR', "emission"),
    BlenderPass("tessera.use_pass_distance", ((ALWAYS, "Distance"),), "Z", 'VALUE', "distance", _far),
    BlenderPass("tessera.use_pass_instance", ((ALWAYS, "InstanceID"),), "X", 'VALUE', "mesh",
                _looked_up(lambda scene, exported: instance_ids(scene))),
    BlenderPass("tessera.use_pass_normal_camera", ((ALWAYS, "NormalCamera"),), "XYZ", 'VECTOR', "normal",
                _normal_camera),
)
# Passes of Cycles and Eevee that a rasterizer without global illumination does not make
# (Environment waits for the world's light), by their names in Blender's UI.
NOT_MADE = (
    ("use_pass_ambient_occlusion", "Ambient Occlusion"), ("use_pass_shadow", "Shadow"),
    ("use_pass_environment", "Environment"),
    ("use_pass_diffuse_direct", "Diffuse Direct"), ("use_pass_diffuse_indirect", "Diffuse Indirect"),
    ("use_pass_glossy_direct", "Glossy Direct"), ("use_pass_glossy_indirect", "Glossy Indirect"),
    ("use_pass_glossy_color", "Glossy Color"),
    ("use_pass_transmission_direct", "Transmission Direct"),
    ("use_pass_transmission_indirect", "Transmission Indirect"),
    ("use_pass_transmission_color", "Transmission Color"),
    ("use_pass_subsurface_direct", "Subsurface Direct"), ("use_pass_subsurface_indirect", "Subsurface Indirect"),
    ("use_pass_subsurface_color", "Subsurface Color"), ("use_pass_grease_pencil", "Grease Pencil"),
    ("cycles.use_pass_volume_direct", "Volume Direct"), ("cycles.use_pass_volume_indirect", "Volume Indirect"),
    ("cycles.use_pass_volume_scatter", "Volume Scatter"), ("cycles.use_pass_volume_transmit", "Volume Transmit"),
    ("cycles.use_pass_volume_majorant", "Volume Majorant"), ("cycles.use_pass_shadow_catcher", "Shadow Catcher"),
    ("cycles.denoising_store_passes", "Denoising Data"), ("cycles.pass_debug_sample_count", "Debug Sample Count"),
    ("cycles.pass_render_time", "Render Time"),
    ("eevee.use_pass_volume_direct", "Volume Light"), ("eevee.use_pass_bloom", "Bloom"),
    ("eevee.use_pass_transparent", "Transparent"), ("eevee.denoising_store_passes", "Denoising Data"),
)
# View-layer switches with "pass" in their name that are settings of other passes, not passes:
# Combined is always made; the rest shape Cryptomatte or the denoising data, neither of which
# they would add to the result
PASS_OPTIONS = ("use_pass_combined", "use_pass_cryptomatte_accurate", "cycles.denoising_store_motion_passes",
                "cycles.denoising_pass_follow_reflections", "cycles.denoising_pass_use_albedo_roughness_weighting",
                "eevee.denoising_pass_use_albedo_roughness_weighting")


def flag_on(view_layer, flag: str) -> bool:
    """``flag`` ("use_pass_z", "tessera.use_pass_distance") is set on the view layer; a settings
    group the running Blender lacks (Cycles' when Cycles is off) sets nothing."""
    group, _, name = flag.rpartition(".")
    holder = getattr(view_layer, group, None) if group else view_layer
    return bool(getattr(holder, name, False)) if holder is not None else False


def switched_on(view_layer) -> tuple:
    return tuple(row for row in PASSES if flag_on(view_layer, row.flag))


def register_passes(engine, scene, view_layer):
    engine.register_pass(scene, view_layer, "Combined", 4, "RGBA", 'COLOR')
    for row in switched_on(view_layer):
        engine.register_pass(scene, view_layer, row.name, row.channels, row.chan_id, row.kind)
    cryptomatte.register_passes(engine, scene, view_layer)


def core_passes(view_layer) -> tuple:
    """The core passes the view layer's switched-on Blender passes are made from."""
    wanted = [row.core for row in switched_on(view_layer)]
    return tuple(dict.fromkeys(wanted)) + cryptomatte.core_passes(view_layer)


def planes(frame, scene, exported) -> dict:
    """write_frame's ``extra`` for every pass of the table the frame holds."""
    out = {}
    for row in PASSES:
        copy = row.plane(frame, scene, exported)
        if copy is not None:
            out[row.name] = (row.channels, copy)
    return out


def unsupported_warning(view_layer):
    """One warning naming every pass switched on that Tessera does not make, or None."""
    names = list(dict.fromkeys(label for flag, label in NOT_MADE if flag_on(view_layer, flag)))
    names += [f"AOV '{aov.name}'" for aov in getattr(view_layer, "aovs", ())]
    names += [f"light group '{group.name}'" for group in getattr(view_layer, "lightgroups", ())]
    if not names:
        return None
    return (f"view layer '{view_layer.name}': {len(names)} pass{'es' if len(names) > 1 else ''} switched on that "
            f"Tessera does not make, left out of the result: {', '.join(names)}")
