"""Core's frame into Blender's render result: Combined, Depth, Normal, UV,
Vector, Object Index and Material Index, and Tessera's own passes.

Blender's pass rectangles run bottom row first; the core's frames top row
first. Background depth is written as 1e10, Cycles' value, rather than inf,
so compositor setups made for Cycles and Eevee keep working.

Object Index and Material Index are Cycles' passes: the ``pass_index`` of the
object, and of the material, that the pixel shows, 0 for background. They come
from the pixel's one triangle (core's mesh and triangle passes), never a blend
of two. Their names are Cycles' in the running Blender: "IndexOB" and "IndexMA"
up to 4.x, "Object Index" and "Material Index" from 5.0 (Blender renamed its
passes), so that scripts and compositor setups made for Cycles find them.
"""
import bpy
import numpy as np

from . import cryptomatte

OBJECT_INDEX, MATERIAL_INDEX = (("Object Index", "Material Index") if bpy.app.version >= (5, 0, 0)
                                else ("IndexOB", "IndexMA"))

BACKGROUND_DEPTH = 1e10
# Floats of the widest pass written at once: 2 MiB, so that the band, flipped into
# a buffer reused for every band, is still in cache when Blender copies it into
# its result (end_result). Whole-frame bands cost a fresh 33 MB copy per pass at
# 1080p and the merge read it back from memory: about 4x the time.
BAND_FLOATS = 2**19


def register_passes(engine, scene, view_layer):
    engine.register_pass(scene, view_layer, "Combined", 4, "RGBA", 'COLOR')
    if view_layer.use_pass_z:
        engine.register_pass(scene, view_layer, "Depth", 1, "Z", 'VALUE')
    if view_layer.use_pass_normal:
        engine.register_pass(scene, view_layer, "Normal", 3, "XYZ", 'VECTOR')
    if view_layer.use_pass_uv:
        engine.register_pass(scene, view_layer, "UV", 3, "UVA", 'VECTOR')
    if view_layer.use_pass_vector:
        engine.register_pass(scene, view_layer, "Vector", 4, "XYZW", 'VECTOR')
    if view_layer.use_pass_object_index:
        engine.register_pass(scene, view_layer, OBJECT_INDEX, 1, "X", 'VALUE')
    if view_layer.use_pass_material_index:
        engine.register_pass(scene, view_layer, MATERIAL_INDEX, 1, "X", 'VALUE')
    own = getattr(view_layer, "tessera", None)
    if own is not None and own.use_pass_distance:
        engine.register_pass(scene, view_layer, "Distance", 1, "Z", 'VALUE')
    if own is not None and own.use_pass_instance:
        engine.register_pass(scene, view_layer, "InstanceID", 1, "X", 'VALUE')
    if own is not None and own.use_pass_normal_camera:
        engine.register_pass(scene, view_layer, "NormalCamera", 3, "XYZ", 'VECTOR')
    cryptomatte.register_passes(engine, scene, view_layer)


def core_passes(view_layer) -> tuple:
    """The core passes the view layer's switched-on Blender passes are made from."""
    own = getattr(view_layer, "tessera", None)
    instance = own is not None and own.use_pass_instance
    normal = view_layer.use_pass_normal or (own is not None and own.use_pass_normal_camera)
    wanted = (("depth", view_layer.use_pass_z), ("normal", normal),
              ("uv", view_layer.use_pass_uv), ("mesh", view_layer.use_pass_object_index or instance),
              ("triangle", view_layer.use_pass_material_index),
              ("distance", own is not None and own.use_pass_distance),
              ("vector", view_layer.use_pass_vector))
    return tuple(name for name, on in wanted if on) + cryptomatte.core_passes(view_layer)


def instance_ids(scene) -> np.ndarray:
    """Each mesh instance's InstanceID, and 0 last (for background): its rank, from 1, among
    the frame's instances sorted by Mesh.key (instancer, object, persistent id). Unique
    within the frame; the same across frames while the set of instances is the same; the
    same in every process (no hash: 65,536 random 32-bit hashes collide about half the time,
    and a float32 pass holds 24 bits)."""
    keys = [repr(m.key if m.key is not None else m.name) for m in scene.meshes]
    order = sorted(range(len(keys)), key=keys.__getitem__)
    ids = np.zeros(len(keys) + 1, np.float32)
    ids[order] = np.arange(1, len(keys) + 1, dtype=np.float32)
    return ids


def object_index_table(scene, exported) -> np.ndarray:
    """IndexOB by core mesh, and 0 last (background: the mesh pass's -1 takes it)."""
    return np.array([exported.object_pass_index.get(m.key, 0) for m in scene.meshes] + [0], np.float32)


def material_index_table(scene, exported) -> np.ndarray:
    """IndexMA by core triangle, and 0 last (background: the triangle pass's -1 takes it)."""
    materials = (np.concatenate([m.material_indices for m in scene.meshes]) if scene.meshes
                 else np.zeros(0, np.int32))
    by_material = np.array(list(exported.material_pass_index) + [0], np.float32)
    return by_material[np.append(materials, len(by_material) - 1)]


def index_planes(frame, scene, exported) -> dict:
    """Copiers for Object Index, InstanceID, Material Index and NormalCamera, as write_frame's ``extra``:
    Blender name -> (channels, copy(out, rows, cols)) filling one band, bottom row first.
    Each look-up table is made at its pass's first band, so a pass the result lacks costs nothing."""
    def band(values, rows, cols):
        return values[rows][::-1, cols]

    def from_table(values, make_table):
        table = []

        def copy(out, rows, cols):
            if not table:
                table.append(make_table())
            np.take(table[0], band(values, rows, cols), out=out)   # -1 (background) takes the trailing 0
        return copy

    planes = {}
    if frame.mesh is not None:
        planes[OBJECT_INDEX] = (1, from_table(frame.mesh, lambda: object_index_table(scene, exported)))
        planes["InstanceID"] = (1, from_table(frame.mesh, lambda: instance_ids(scene)))
    if frame.triangle is not None:
        planes[MATERIAL_INDEX] = (1, from_table(frame.triangle, lambda: material_index_table(scene, exported)))
    if frame.normal is not None:
        # row vectors: n_camera = R n_world, R the view's rotation (orthonormal: no renormalizing)
        rotation = scene.camera.view[:3, :3].T.astype(np.float32)
        planes["NormalCamera"] = (3, lambda out, rows, cols: np.matmul(band(frame.normal, rows, cols), rotation,
                                                                       out=out))
    return planes


def stamp_fields(frame, scene) -> dict:
    """The conventions of tessera.dataset's sidecar as metadata text fields of Blender's own
    image (F12, the multilayer EXR's header): the passes by core name as the result holds them,
    Depth and Distance with Blender's 1e10 for background, matrices as JSON rows."""
    import json  # noqa: PLC0415

    from tessera.dataset import frame_record, header_attributes  # noqa: PLC0415

    record = frame_record(frame, scene.camera)
    for name in ("depth", "distance"):
        if name in record["passes"]:
            record["passes"][name] = dict(record["passes"][name], background=BACKGROUND_DEPTH)
    return {name: value if isinstance(value, str) else json.dumps(np.asarray(value).tolist())
            for name, value in header_attributes(record).items() if name != "tessera/conventions"}


def _band_rows(width: int) -> int:
    # foreach_set counts in a C int, so bands also keep each call well inside it.
    return max(1, BAND_FLOATS // (4 * width))


def _copy_depth(out, band):
    np.copyto(out, band)
    np.copyto(out, BACKGROUND_DEPTH, where=~np.isfinite(out))


def _copy_uv(frame):
    def copy(out, rows, cols):
        np.copyto(out[..., :2], frame.uv[rows][::-1, cols])
        np.copyto(out[..., 2], frame.color[rows][::-1, cols, 3])
    return copy


def write_frame(engine, frame, region=None, layer="", view="", extra=None):
    """Copy the frame into the result of ``layer`` and ``view``, in bands of rows;
    ``extra``: more passes, Blender name -> (channels, copy(out, rows, cols)) (index_planes)."""
    H, W = frame.color.shape[:2]
    x0, y0, x1, y1 = region if region is not None else (0, 0, W, H)
    w, h = x1 - x0, y1 - y0
    cols = slice(x0, x1)
    # Each pass: its channel count and how to copy a band of frame rows (a slice)
    # into Blender's order, bottom row first, in one pass over the band.
    planes = {"Combined": (4, lambda out, rows, cols: np.copyto(out, frame.color[rows][::-1, cols]))}
    if frame.depth is not None:
        planes["Depth"] = (1, lambda out, rows, cols: _copy_depth(out, frame.depth[rows][::-1, cols]))
    if frame.normal is not None:
        planes["Normal"] = (3, lambda out, rows, cols: np.copyto(out, frame.normal[rows][::-1, cols]))
    if frame.uv is not None:
        planes["UV"] = (3, _copy_uv(frame))
    if frame.distance is not None:   # 1e10 for background, as Depth
        planes["Distance"] = (1, lambda out, rows, cols: _copy_depth(out, frame.distance[rows][::-1, cols]))
    if frame.vector is not None:     # y up already, as Cycles' raster
        planes["Vector"] = (4, lambda out, rows, cols: np.copyto(out, frame.vector[rows][::-1, cols]))
    planes.update(extra or {})
    step = _band_rows(w)
    buffers = {}   # one per pass and band height, reused by every band
    for r0 in range(0, h, step):
        r1 = min(h, r0 + step)
        # With a render border, the result is already placed at the border:
        # coordinates are relative to it. The region's row r (from the bottom)
        # is row H - 1 - (y0 + r) of the frame, which is stored top row first.
        result = engine.begin_result(0, r0, w, r1 - r0, layer=layer, view=view)
        try:
            passes = result.layers[0].passes
            rows = slice(H - y0 - r1, H - y0 - r0)
            for name, (channels, copy) in planes.items():
                if passes.find(name) < 0:
                    continue
                shape = (r1 - r0, w, channels) if channels > 1 else (r1 - r0, w)
                out = buffers.get((name, shape))
                if out is None:
                    out = buffers[(name, shape)] = np.empty(shape, np.float32)
                copy(out, rows, cols)
                passes[name].rect.foreach_set(out.reshape(-1))
        finally:
            engine.end_result(result)
