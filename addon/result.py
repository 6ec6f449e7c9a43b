"""Core's frame into Blender's render result, in bands of rows, and the tables the id
passes are looked up in; which passes there are and how each is copied: passes.py.

Blender's pass rectangles run bottom row first; the core's frames top row first.

Object Index and Material Index are Cycles' passes: the ``pass_index`` of the
object, and of the material, that the pixel shows, 0 for background. They come
from the pixel's one triangle (core's mesh and triangle passes), never a blend
of two.
"""
import numpy as np

# Background depth and distance: Cycles' value rather than inf
BACKGROUND_DEPTH = 1e10
# Floats of the widest pass written at once: 2 MiB, so that the band, flipped into
# a buffer reused for every band, is still in cache when Blender copies it into
# its result (end_result). Whole-frame bands cost a fresh 33 MB copy per pass at
# 1080p and the merge read it back from memory: about 4x the time.
BAND_FLOATS = 2**19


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


def write_frame(engine, frame, region=None, layer="", view="", extra=None):
    """Copy the frame into the result of ``layer`` and ``view``, in bands of rows: Combined, and
    ``extra``'s passes, Blender name -> (channels, copy(out, rows, cols)) (passes.planes)."""
    H, W = frame.color.shape[:2]
    x0, y0, x1, y1 = region if region is not None else (0, 0, W, H)
    w, h = x1 - x0, y1 - y0
    cols = slice(x0, x1)
    # Each pass: its channel count and how to copy a band of frame rows (a slice)
    # into Blender's order, bottom row first, in one pass over the band.
    planes = {"Combined": (4, lambda out, rows, cols: np.copyto(out, frame.color[rows][::-1, cols]))}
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
