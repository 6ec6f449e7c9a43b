"""A frame as one sample of a data set: its passes as a multilayer EXR, the same
arrays in an ``.npz`` beside it, and a JSON sidecar that states the conventions
(what each pass holds, in which space and units, its background value, the
camera's intrinsics and pose in OpenCV's and Blender's axes).

Every file is written to a temporary name in its folder and renamed into
place once its size on disk is what was written, so no half-written file ever
has a final name; a disk without room is tessera.post.DiskFull, naming the file.
"""
from __future__ import annotations

import json
import os
import zipfile

import numpy as np

from . import __version__
from .camera import camera_conventions
from .cryptomatte import HASH, CONVERSION, manifest
from .post import _remove_quietly, _reserve_temp, no_room, write_image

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
SAMPLE_RULE = ("every pass but coverage and Cryptomatte comes from one surface per pixel, never a blend of two: "
               "the surface seen through the pixel centre (under MSAA the nearest of the pixel's triangles holding "
               "the centre, evaluated there; where none holds it, the triangle covering most samples at its point "
               "nearest the centre)")


UNITS = "scene units (Blender: metres at a unit scale of 1)"
MATRIX_LAYOUT = "row-major, column vectors: p_world = M @ p_camera (homogeneous)"


def _passes(frame, only=None) -> dict:
    return {name: getattr(frame, name) for name in PASS_CONVENTIONS
            if getattr(frame, name, None) is not None and (only is None or name in only)}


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


def frame_record(frame, camera, extra=None, only=None) -> dict:
    """The sidecar's content: JSON-able (lists, numbers, strings). ``extra``: more
    passes, name -> (array, conventions); ``only``: the core passes to state (default all)."""
    H, W = frame.color.shape[:2]
    c = camera_conventions(camera, W, H)
    listed = lambda a: None if a is None else np.asarray(a, np.float64).tolist()  # noqa: E731
    return {
        "tessera": __version__,
        "width": W, "height": H,
        "color": {"meaning": "scene-linear RGB, alpha premultiplied", "rows": "top row first"},
        "rows": "every array is stored top row first (row 0 is the top of the image)",
        "sample": SAMPLE_RULE,
        "units": UNITS,
        "passes": {**{name: PASS_CONVENTIONS[name] for name in _passes(frame, only)},
                   **{name: conventions for name, (_, conventions) in (extra or {}).items()}},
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
            "matrix_layout": MATRIX_LAYOUT,
        },
    }


def header_attributes(record: dict) -> dict:
    """The sidecar's facts as EXR header entries (``tessera/...``): strings, and the
    matrices as matrix33 / matrix44 (MATRIX_LAYOUT); ``tessera/conventions`` is the
    whole sidecar as JSON, for a reader that wants one entry."""
    cam = record["camera"]
    out = {"tessera/version": record["tessera"], "tessera/units": record["units"],
           "tessera/rows": record["rows"], "tessera/sample": record["sample"],
           "tessera/camera_axes_opencv": cam["axes"]["opencv"],
           "tessera/camera_axes_blender": cam["axes"]["blender"],
           "tessera/matrix_layout": MATRIX_LAYOUT,
           "tessera/camera_to_world_blender": np.array(cam["camera_to_world_blender"]),
           "tessera/camera_to_world_opencv": np.array(cam["camera_to_world_opencv"]),
           "tessera/orthographic": int(cam["orthographic"])}
    if cam["K_opencv"] is not None:
        out["tessera/K_opencv"] = np.array(cam["K_opencv"])
        out["tessera/K_convention"] = cam["K_convention"]
    for name, conventions in record["passes"].items():
        for key, value in conventions.items():
            out[f"tessera/{name}/{key}"] = value if isinstance(value, str) else json.dumps(value)
    out["tessera/conventions"] = json.dumps(record, allow_nan=True)
    return out


def _atomic(path: str, write) -> None:
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(directory):
        raise ValueError(f"cannot write {path!r}: folder {directory!r} does not exist")
    tmp = _reserve_temp(path, os.path.splitext(path)[1])
    try:
        with open(tmp, "wb") as f:
            write(f)
            written = f.tell()
        on_disk = os.path.getsize(tmp)
        if on_disk != written:
            raise no_room(path) or ValueError(f"cannot write {path!r}: {on_disk} of its {written} bytes "
                                              "reached the disk")
        os.replace(tmp, path)
    except OSError as e:
        _remove_quietly(tmp)
        raise no_room(path, e) or e from None
    except BaseException:
        _remove_quietly(tmp)
        raise


def write_npz(path, frame, camera, extra=None, only=None, compressed=True) -> None:
    """The colour, the frame's passes (``only`` those, if given) and ``extra``'s, K (NaN for an
    orthographic camera) and the poses; each array a member of the zip, as numpy.savez writes
    it (numpy.load reads it). Deflated at NPZ_LEVEL unless ``compressed`` is False: a 1080p
    frame's passes are hundreds of MB stored, and zlib's fastest level takes most of that
    off in a fraction of the time of its default one."""
    H, W = frame.color.shape[:2]
    c = camera_conventions(camera, W, H)
    arrays = {"color": frame.color, **_passes(frame, only),
              **{name: array for name, (array, _) in (extra or {}).items()},
              "K_opencv": c["K"] if c["K"] is not None else np.full((3, 3), np.nan),
              "camera_to_world_opencv": c["camera_to_world_opencv"],
              "camera_to_world_blender": c["camera_to_world_opengl"]}
    for name, layer in _cryptomatte(frame).items():
        arrays[f"{name}_ids"], arrays[f"{name}_coverage"] = layer.ids, layer.coverage

    _atomic(path, lambda f: _savez(f, arrays, NPZ_LEVEL if compressed else None))


# zlib's level for the .npz: 1, its fastest (numpy.savez_compressed uses the default, 6)
NPZ_LEVEL = 1


def _savez(f, arrays: dict, level) -> None:
    """numpy.savez's layout (a member ``name.npy`` an array) deflated at ``level``, or stored
    when ``level`` is None."""
    method = zipfile.ZIP_STORED if level is None else zipfile.ZIP_DEFLATED
    with zipfile.ZipFile(f, mode="w", compression=method, compresslevel=level, allowZip64=True) as zf:
        for name, array in arrays.items():
            with zf.open(name + ".npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=False)


def write_sidecar(path, frame, camera, extra=None, only=None) -> None:
    text = json.dumps(frame_record(frame, camera, extra, only), indent=1, allow_nan=True)
    _atomic(path, lambda f: f.write(text.encode()))


def _exr_channels(name, array) -> tuple:
    k = 1 if np.ndim(array) == 2 else np.shape(array)[-1]
    return (name,) if k == 1 else tuple(f"{name}.{axis}" for axis in "XYZW"[:k])


EXR_COMPRESSIONS = ("zip", "zips", "piz", "rle", "none")


def write_sample(stem, frame, camera, extra=None, only=None, exr_compression="zip", npz_compressed=True) -> tuple:
    """``stem``.exr (colour and passes, the conventions in its header), ``stem``.npz and
    ``stem``.json; their paths. ``extra``: more passes, name -> ((H, W[, k]) array,
    conventions dict as in PASS_CONVENTIONS); ``only``: the core passes to write
    (default: every one the frame has). ``exr_compression``: one of EXR_COMPRESSIONS, all
    lossless ("none" writes a 1080p frame's passes about ten times faster than "zip");
    ``npz_compressed``: False stores the .npz's arrays undeflated (write_npz)."""
    if exr_compression not in EXR_COMPRESSIONS:
        raise ValueError(f"EXR compression {exr_compression!r}: expected one of {', '.join(EXR_COMPRESSIONS)}")
    stem = os.fspath(stem)
    paths = (stem + ".exr", stem + ".npz", stem + ".json")
    extra = dict(extra or {})
    record = frame_record(frame, camera, extra, only)
    channels = [(name, _exr_channels(name, array), array) for name, (array, _) in extra.items()]
    if only is not None:
        frame = _only(frame, only)
    attributes = {**header_attributes(record), "compression": exr_compression}
    write_image(paths[0], frame, passes=True, bits=32, extra=channels, attributes=attributes)
    write_npz(paths[1], frame, camera, extra, only, npz_compressed)
    write_sidecar(paths[2], frame, camera, extra, only)
    return paths


def _only(frame, only):
    return frame.without([name for name in PASS_CONVENTIONS if name not in only])
