"""The post stage: the passes made after the kernel from the buffers it wrote, one function
a post step (passes.py's PASS_TABLE names each pass's step and what it is made from)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import limits as L
from .cryptomatte import CryptomatteSamples
from .depth import distance_from_depth, mist_pass, position_from_depth
from .motion import describe as describe_motion, motion_vectors
from .passes import CRYPTOMATTE_PASSES, MIST_FALLOFFS, PASS_TABLE, PASSES, POST, asked, needed
from .plan import Reason, Stage


def triangle_meshes(scene) -> np.ndarray:
    """Each triangle's mesh, in the order assemble_corners lays the meshes out."""
    return np.repeat(np.arange(len(scene.meshes), dtype=np.int32), [len(m.triangles) for m in scene.meshes])


@dataclass(frozen=True)
class KernelOutput:
    """What raster+resolve wrote: the kernel's passes by name (those the render needs), the
    id table it looked each triangle up in and what the pixel_id buffer holds."""
    buffers: dict
    id_of_triangle: np.ndarray
    pixel_ids: str            # "triangle" or "mesh" (passes.pixel_ids)
    stats: np.ndarray


def _ids(spec, p, out, made, jitter):
    held = out.buffers["pixel_id"]
    if spec.ids == out.pixel_ids:
        return held
    # the mesh of each pixel's triangle
    meshes = triangle_meshes(p.scene) if len(p.corners) else np.zeros(1, np.int32)
    return np.where(held >= 0, meshes[np.maximum(held, 0)], L.MESH_NONE).astype(np.int32)


def _distance(spec, p, out, made, jitter):
    with p.report.timed("distance pass", Stage.POST, Reason.REQUESTED):
        return distance_from_depth(out.buffers["depth"], p.transformed.camera, p.settings.region)


def _position(spec, p, out, made, jitter):
    with p.report.timed("position pass", Stage.POST, Reason.REQUESTED):
        return position_from_depth(out.buffers["depth"], p.transformed.camera)


def _mist(spec, p, out, made, jitter):
    mist, samples = p.scene.mist, out.buffers["sample_triangle"]
    with p.report.timed("mist pass", Stage.POST, Reason.REQUESTED, start=mist.start, depth=mist.depth,
                        falloff=MIST_FALLOFFS[mist.falloff], samples=samples.shape[2]):
        return mist_pass(samples, p.corners.position, p.transformed.camera, p.origin, mist)


def _vector(spec, p, out, made, jitter):
    with p.report.timed("vector pass", Stage.POST, Reason.REQUESTED, motion=describe_motion(p.scene)):
        return motion_vectors(p.scene, out.buffers["pixel_id"], jitter)


def _cryptomatte(spec, p, out, made, jitter):
    """Every Cryptomatte type asked for at once, as one CryptomatteSamples (Frame.cryptomatte)."""
    if "cryptomatte" in made:
        return made["cryptomatte"]
    types, corners = asked(CRYPTOMATTE_PASSES, p.settings.passes), p.corners
    made["cryptomatte"] = CryptomatteSamples(
        out.buffers["sample_triangle"], triangle_meshes(p.scene),
        corners.material if len(corners) else np.zeros(0, np.int32),
        tuple(m.name for m in p.scene.meshes), tuple(m.name for m in p.scene.materials),
        types, p.settings.cryptomatte_levels)
    p.report.decide("cryptomatte", Stage.POST, Reason.REQUESTED, types=types, samples=p.settings.samples,
                    levels=p.settings.cryptomatte_levels)
    return made["cryptomatte"]


POST_STEPS = {"ids": _ids, "distance": _distance, "position": _position, "mist": _mist, "vector": _vector,
              "cryptomatte": _cryptomatte}


def post_stage(p, out: KernelOutput, jitter) -> tuple:
    """(the passes the settings ask for, by name; the Cryptomatte samples or None): every pass
    the render needs made from the kernel's buffers, in PASS_TABLE's order."""
    passes = p.settings.passes
    for name in PASSES:
        if name not in passes:
            p.report.decide(f"{name} pass", Stage.POST, Reason.NOT_REQUESTED)
    made = dict(out.buffers)
    wanted = needed(passes)
    for spec in PASS_TABLE:
        if spec.name not in wanted or spec.stage != POST:
            continue
        if spec.alias_of:
            made[spec.name] = made[spec.alias_of]
        else:
            made[spec.name] = POST_STEPS[spec.post](spec, p, out, made, jitter)
    cryptomatte = made.get("cryptomatte")
    return {name: made[name] for name in passes if name in made and name not in CRYPTOMATTE_PASSES}, cryptomatte
