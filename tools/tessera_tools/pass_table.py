"""The passes a data set can ask for by name (``tessera render --passes``), and how each
one is had: the view-layer flag that switches it on in Blender (the flag a script
written for Cycles sets), the Blender pass it fills, and the array written to the
sample's files (tessera.dataset.write_sample), made from core's frame.

One row per pass: a pass built later is one row more here.
This module never imports bpy, so the names can be checked before Blender starts.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np


@dataclass(frozen=True)
class PassRow:
    name: str                   # the name on the command line and in the files
    flag: str                   # on the view layer: "use_pass_z", "tessera.use_pass_distance", or several, a,b
    blender: str                # the pass it fills in Blender's render result
    core: tuple                 # the core passes (RenderSettings.passes) it is made from
    # (frame, core scene, export) -> (array top row first, conventions); None: a core pass written as it is
    make: Optional[Callable] = None


def _object_index(frame, scene, exported):
    from tessera_addon.result import object_index_table  # noqa: PLC0415 - needs bpy
    return (np.take(object_index_table(scene, exported), frame.mesh),
            {"meaning": "object.pass_index of the pixel's object (Cycles' IndexOB)", "background": 0})


def _material_index(frame, scene, exported):
    from tessera_addon.result import material_index_table  # noqa: PLC0415
    return (np.take(material_index_table(scene, exported), frame.triangle),
            {"meaning": "material.pass_index of the pixel's material (Cycles' IndexMA)", "background": 0})


def _instance(frame, scene, exported):
    from tessera_addon.result import instance_ids  # noqa: PLC0415
    return (np.take(instance_ids(scene), frame.mesh),
            {"meaning": "the pixel's depsgraph instance: its rank, from 1, among the frame's instances sorted "
                        "by (instancer, object, persistent id); unique in the frame, stable across frames",
             "background": 0})


def _normal_camera(frame, scene, exported):
    rotation = scene.camera.view[:3, :3].T.astype(np.float32)
    return (frame.normal @ rotation,
            {"meaning": "shading normal, unit length", "space": "camera",
             "axes": "Blender's and OpenGL's camera: x right, y up, z towards the camera",
             "background": [0.0, 0.0, 0.0]})


def _alpha(frame, scene, exported):
    return (frame.color[..., 3],
            {"meaning": "coverage of the pixel by surfaces (Combined's alpha; anti-aliased with the render's "
                        "AA, 0 for background and holdouts)", "background": 0.0})


def _cycles_pass(attribute, conventions):
    """A pass Cycles defines (tessera.passes), written with the conventions the sidecar states."""
    return lambda frame, scene, exported: (getattr(frame, attribute), dict(conventions))


_POSITION = {"meaning": "Cycles' Position: the world-space point of the surface seen through the pixel centre",
             "units": "scene units", "space": "world", "background": [0.0, 0.0, 0.0]}
_MIST = {"meaning": "Cycles' Mist: 1 - the mean over the pixel's samples of 1 - clamp((d - start) / depth, 0, 1) "
                    "** falloff, d each sample's distance to its surface (orthographic: its axial depth), with the "
                    "world's mist settings", "background": 1.0}
_EMISSION = {"meaning": "Cycles' Emission: each sample's material emission (colour x strength), averaged over the "
                        "pixel's samples", "background": [0.0, 0.0, 0.0]}
_DIFFUSE = {"meaning": "Cycles' Diffuse Color: each sample's diffuse albedo (base colour x (1 - metallic), times its "
                       "texture), averaged over the pixel's samples", "background": [0.0, 0.0, 0.0]}


PASS_TABLE = {row.name: row for row in (
    PassRow("depth", "use_pass_z", "Depth", ("depth",)),
    PassRow("distance", "tessera.use_pass_distance", "Distance", ("distance",)),
    PassRow("normal", "use_pass_normal", "Normal", ("normal",)),
    PassRow("normal_camera", "tessera.use_pass_normal_camera", "NormalCamera", ("normal",), _normal_camera),
    PassRow("uv", "use_pass_uv", "UV", ("uv",)),
    PassRow("object_index", "use_pass_object_index", "Object Index (IndexOB before 5.0)", ("mesh",), _object_index),
    PassRow("material_index", "use_pass_material_index", "Material Index (IndexMA before 5.0)", ("triangle",), _material_index),
    PassRow("instance", "tessera.use_pass_instance", "InstanceID", ("mesh",), _instance),
    PassRow("alpha", "", "Combined", (), _alpha),
    PassRow("vector", "use_pass_vector", "Vector", ("vector",)),
    PassRow("position", "use_pass_position", "Position", ("position",), _cycles_pass("position", _POSITION)),
    PassRow("mist", "use_pass_mist", "Mist", ("mist",), _cycles_pass("mist", _MIST)),
    PassRow("emission", "use_pass_emit", "Emission (Emit before 5.0)", ("emission",),
            _cycles_pass("emission", _EMISSION)),
    PassRow("diffuse_color", "use_pass_diffuse_color", "Diffuse Color (DiffCol before 5.0)", ("diffuse_color",),
            _cycles_pass("diffuse_color", _DIFFUSE)),
    PassRow("cryptomatte", "use_pass_cryptomatte_object,use_pass_cryptomatte_material",
            "CryptoObject00.., CryptoMaterial00..", ("cryptomatte_object", "cryptomatte_material")),
    PassRow("cryptomatte_object", "use_pass_cryptomatte_object", "CryptoObject00..", ("cryptomatte_object",)),
    PassRow("cryptomatte_material", "use_pass_cryptomatte_material", "CryptoMaterial00..",
            ("cryptomatte_material",)),
    PassRow("cryptomatte_asset", "use_pass_cryptomatte_asset", "CryptoAsset00..", ("cryptomatte_asset",)),
)}


def parse_passes(text) -> tuple:
    """``"depth,normal"`` (or a sequence of names) -> the names, checked; ValueError naming a bad one."""
    names = [n.strip() for n in text.split(",")] if isinstance(text, str) else [str(n).strip() for n in text]
    names = [n for n in names if n]
    if not names:
        raise ValueError(f"--passes: no pass named; known: {','.join(PASS_TABLE)}")
    for name in names:
        if name not in PASS_TABLE:
            raise ValueError(f"--passes: unknown pass {name!r}; known: {','.join(PASS_TABLE)}")
    return tuple(dict.fromkeys(names))


def flags_off_and_on(names) -> dict:
    """Every flag of the table -> whether ``names`` want it (the others are switched off)."""
    def flags(row):
        return [f for f in row.flag.split(",") if f]
    wanted = {f for n in names for f in flags(PASS_TABLE[n])}
    return {f: f in wanted for row in PASS_TABLE.values() for f in flags(row)}


def sample_passes(names, frame, scene, exported) -> tuple:
    """(the core passes to write as they are, {name: (array, conventions)} for the others)."""
    core, extra = [], {}
    for name in names:
        row = PASS_TABLE[name]
        if row.make is None:
            core += row.core
        else:
            extra[name] = row.make(frame, scene, exported)
    return tuple(core), extra
