"""A frame as one sample of a data set: its passes as a multilayer EXR, the same
arrays in an ``.npz`` beside it, and a JSON sidecar that states the conventions
(what each pass holds, in which space and units, its background value, the
camera's intrinsics and pose in OpenCV's and Blender's axes).

Every file is written to a temporary name in its folder and renamed into
place, so no half-written file ever has a final name.
"""
from __future__ import annotations

import io
import json
import os

import numpy as np

from . import __version__
from .camera import camera_conventions
from .cryptomatte import HASH, CONVERSION, manifest
from .post import _remove_quietly, _reserve_temp, write_image

# What each pass holds, as the sidecar states it.
PASS_CONVENTIONS = {
    "depth": {"meaning": "axial camera depth: z in camera space along the view axis (not the ray length)",
              "units": "scene units", "background": "inf"},
    "distance": {"meaning": "Euclidean distance from the camera centre to the surface along the pixel centre's ray",
                 "units": "scene units", "background": "inf"},
    "normal": {"meaning": "shading normal, unit length", "space": "world", "background": [0.0, 0.0, 0.0]},
    "uv": {"meaning": "texture coordinates of the surface", "background": [0.0, 0.0]},
    "coverage": {"meaning": "triangles covering each sample before the depth test (overdraw)", "background": 0},
    "triangle": {"meaning": "the pixel's triangle, numbered over the scene's meshes' triangles in order",
                 "background": -1},
    "mesh": {"meaning": "index in the scene's meshes of the pixel's triangle's mesh", "background": -1},
    "vector": {"meaning": "Cycles' Vector pass: the surface point's raster motion (previous - now).xy, "
                          "(now - next).xy; the forward motion is minus the last two",
               "units": "pixels, x right, y up", "background": [0.0, 0.0, 0.0, 0.0]},
}
SAMPLE_RULE = ("every pass but coverage and Cryptomatte comes from one surface per pixel: the triangle covering "
               "most of the pixel's samples (the one whose depth, normal and uv it shows), never a blend of two")


def _passes(frame) -> dict:
    return {name: getattr(frame, name) for name in PASS_CONVENTIONS if getattr(frame, name, None) is not None}


def _cryptomatte(frame) -> dict:
    samples = getattr(frame, "cryptomatte", None)
    return {} if samples is None else samples.layers()


def _cryptomatte_record(layer) -> dict:
    return {"meaning": "Cryptomatte: per pixel, the names its samples show, ranked by coverage (the share of "
                       "the pixel's samples, exact), ties by name; background samples count for none",
            "hash": HASH, "conversion": CONVERSION, "levels": int(layer.ids.shape[2]),
            "exr_channels": f"{layer.type_name}00.R .. : rank 2k's id and coverage in R, G; rank 2k+1's in B, A",
            "npz": f"{layer.type_name}_ids and {layer.type_name}_coverage, (H, W, levels), rank 0 first",
            "background": [0.0, 0.0], "manifest": manifest(layer.names)}


def frame_record(frame, camera) -> dict:
    """The sidecar's content: JSON-able (lists, numbers, strings)."""
    H, W = frame.color.shape[:2]
    c = camera_conventions(camera, W, H)
    listed = lambda a: None if a is None else np.asarray(a, np.float64).tolist()  # noqa: E731
    return {
        "tessera": __version__,
        "width": W, "height": H,
        "color": {"meaning": "scene-linear RGB, alpha premultiplied", "rows": "top row first"},
        "rows": "every array is stored top row first (row 0 is the top of the image)",
        "sample": SAMPLE_RULE,
        "passes": {name: PASS_CONVENTIONS[name] for name in _passes(frame)},
        "cryptomatte": {name: _cryptomatte_record(layer) for name, layer in _cryptomatte(frame).items()},
        "camera": {
            "orthographic": c["orthographic"],
            "K_opencv": listed(c["K"]),
            "K_convention": "OpenCV: pixel (0, 0) is the centre of the top-left pixel, u right, v down",
            "camera_to_world_opencv": listed(c["camera_to_world_opencv"]),
            "camera_to_world_blender": listed(c["camera_to_world_opengl"]),
            "world_to_camera_opencv": listed(c["world_to_camera_opencv"]),
            "axes": {"opencv": "x right, y down, looking down +z",
                     "blender": "x right, y up, looking down -z (Blender's and OpenGL's camera)"},
            "projection_opengl": listed(c["projection"]),
        },
    }


def _atomic(path: str, write) -> None:
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise ValueError(f"cannot write {path!r}: folder {directory!r} does not exist")
    tmp = _reserve_temp(path, os.path.splitext(path)[1])
    try:
        with open(tmp, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        _remove_quietly(tmp)
        raise


def write_npz(path, frame, camera) -> None:
    """The colour, every pass the frame has, K (NaN for an orthographic camera) and the poses."""
    H, W = frame.color.shape[:2]
    c = camera_conventions(camera, W, H)
    arrays = {"color": frame.color, **_passes(frame),
              "K_opencv": c["K"] if c["K"] is not None else np.full((3, 3), np.nan),
              "camera_to_world_opencv": c["camera_to_world_opencv"],
              "camera_to_world_blender": c["camera_to_world_opengl"]}
    for name, layer in _cryptomatte(frame).items():
        arrays[f"{name}_ids"], arrays[f"{name}_coverage"] = layer.ids, layer.coverage

    def write(f):
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        f.write(buffer.getvalue())
    _atomic(path, write)


def write_sidecar(path, frame, camera) -> None:
    text = json.dumps(frame_record(frame, camera), indent=1, allow_nan=True)
    _atomic(path, lambda f: f.write(text.encode()))


def write_sample(stem, frame, camera) -> tuple:
    """``stem``.exr (colour and passes), ``stem``.npz and ``stem``.json; their paths."""
    stem = os.fspath(stem)
    paths = (stem + ".exr", stem + ".npz", stem + ".json")
    write_image(paths[0], frame, passes=True, bits=32)
    write_npz(paths[1], frame, camera)
    write_sidecar(paths[2], frame, camera)
    return paths
