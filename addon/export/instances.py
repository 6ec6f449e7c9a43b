"""One pass over a depsgraph's object instances: which geometry is drawn where,
with which materials (each converted once), and the lights. What Blender has
but Tessera does not draw is collected here and warned about once, naming the
objects (see the package doc)."""
from __future__ import annotations

import time
from typing import Optional

import numpy as np

import tessera

from . import light as _light
from . import material as _material
from . import mesh as _mesh
from . import uv_unwrap as _uv

# Object types that evaluate to geometry Tessera does not draw (Blender's type -> what to call it).
UNSUPPORTED_TYPES = {"POINTCLOUD": "point clouds", "VOLUME": "volumes", "CURVES": "hair curves",
                     "GPENCIL": "grease pencil objects", "GREASEPENCIL": "grease pencil objects"}


# A material slot whose faces are left out (a volume-only material), in a use's material lut.
VOLUME_ONLY = -1

# The export step that is Blender's own work (deferred modifier evaluation), not Tessera's.
EVALUATION_STEP = "evaluated meshes (Blender)"


class Geometry:
    __slots__ = ("mesh", "name", "rest", "need_uv", "uv_maps", "uses", "owners", "pass_index", "object_names")

    def __init__(self, mesh, name, rest=None):
        self.mesh, self.name = mesh, name
        self.rest = rest              # the original Mesh datablock, for a UV unwrap's key
        self.need_uv = False
        self.uv_maps: set = set()
        self.uses: list = []
        self.owners: set = set()      # original objects (and instancers) whose change changes it
        self.pass_index: dict = {}    # each use's Mesh.key -> its object's pass_index (the IndexOB pass)
        self.object_names: dict = {}  # each use's Mesh.key -> its object's name (Cryptomatte)


def _is_holdout(inst, obj, view_layer) -> bool:
    """Holdout in this view layer: asked of the original object (or instancer), as Cycles does."""
    holder = inst.parent if inst.is_instance and inst.parent is not None else obj
    try:
        return bool(holder.original.holdout_get(view_layer=view_layer) or obj.original.is_holdout)
    except (AttributeError, TypeError, RuntimeError):
        return False


def _instance_name(inst, obj) -> str:
    if inst.is_instance and inst.parent is not None and inst.parent.name != obj.name:
        return f"{inst.parent.name}/{obj.name}"
    return obj.name


def _instance_key(inst, obj) -> tuple:
    """The instance's identity from one frame to the next (tessera.Mesh.key, which
    TAA's history follows): instancer, object and persistent id, as Cycles
    matches instances for motion blur."""
    parent = inst.parent.name_full if inst.is_instance and inst.parent is not None else ""
    return (parent, obj.name_full, tuple(inst.persistent_id))


class MaterialTable:
    """The scene's materials in the order meshes index them, each converted once
    (``cache``: name -> MaterialInfo kept from an earlier export, reused as is)."""

    def __init__(self, converter, cache: Optional[dict] = None):
        self.converter = converter
        self.cache = cache
        self.materials: list = []
        self.infos: list = []
        self.pass_indices: list = []   # each material's pass_index (the IndexMA pass), 0 for the default
        self.names: list = []          # each material's Blender name, None for the default (Cryptomatte)
        self._index: dict = {}
        self._holdout = None

    def index(self, bl_material) -> int:
        key = None if bl_material is None else bl_material.name_full
        i = self._index.get(key)
        if i is None:
            info = None if self.cache is None else self.cache.get(key)
            if info is None:
                info = self.converter.default() if bl_material is None else self.converter.convert(bl_material)
                if self.cache is not None:
                    self.cache[key] = info
            i = self._index[key] = len(self.materials)
            self.materials.append(info.material)
            self.infos.append(info)
            self.pass_indices.append(0 if bl_material is None else int(getattr(bl_material, "pass_index", 0)))
            self.names.append(None if bl_material is None else bl_material.name)
        return i

    def holdout(self) -> int:
        if self._holdout is None:
            self._holdout = len(self.materials)
            self.materials.append(tessera.Material("holdout", kd=(0, 0, 0), holdout=True))
            self.infos.append(_material.MaterialInfo(self.materials[-1]))
            self.pass_indices.append(0)
            self.names.append(None)
        return self._holdout


def walk_instances(depsgraph, table: MaterialTable, log, tm=None):
    """One pass over ``depsgraph.object_instances``: ({evaluated mesh pointer:
    Geometry with its uses}, [tessera lights]); materials land in ``table``."""
    view_layer = depsgraph.view_layer
    geometries: dict = {}
    lights: list = []
    unsupported: dict = {}
    volume_only: set = set()
    for inst in depsgraph.object_instances:
        obj = inst.object
        kind = obj.type
        if kind in UNSUPPORTED_TYPES and inst.show_self:
            unsupported.setdefault(UNSUPPORTED_TYPES[kind], set()).add(_instance_name(inst, obj))
            continue
        if kind == "LIGHT":
            light = _light.convert_light(obj, np.array(inst.matrix_world, np.float64), log)
            if light is not None:
                lights.append(light)
            continue
        # Curves, surfaces, text and metaballs evaluate to a geometry set whose mesh
        # arrives as its own MESH instance: exporting their objects too would double them.
        if kind != "MESH" or not inst.show_self:
            continue
        if not getattr(obj, "visible_camera", True):
            log.note(f"object '{obj.name}' is invisible to the camera (Visibility > Ray Visibility): skipped")
            continue
        # Blender defers a last Subdivision Surface modifier (GPU subdivision) until
        # the mesh is first asked for: its evaluation is Blender's, timed apart.
        t_mesh = time.perf_counter()
        me = obj.data
        if tm is not None:
            tm.lap(EVALUATION_STEP, t_mesh)
        if me is None:
            continue
        matrix = np.array(inst.matrix_world, np.float64)
        name = _instance_name(inst, obj)
        lut = tuple(table.index(m) for m in _mesh.slot_materials(obj, me))
        if _is_holdout(inst, obj, view_layer):
            lut = (table.holdout(),) * len(lut)
        if any(table.infos[i].volume_only for i in lut):
            volume_only.add(name)
            # a left-out slot is VOLUME_ONLY in the lut: _instances drops its faces
            lut = tuple(VOLUME_ONLY if table.infos[i].volume_only else i for i in lut)
            if all(i == VOLUME_ONLY for i in lut):
                continue
        key = me.as_pointer()
        g = geometries.get(key)
        if g is None:
            g = geometries[key] = Geometry(me, name, _uv.rest_mesh(obj))
        g.owners.add((obj.original or obj).name_full)
        if inst.is_instance and inst.parent is not None:
            g.owners.add((inst.parent.original or inst.parent).name_full)
        for i in set(lut) - {VOLUME_ONLY}:
            if table.infos[i].textured:
                g.need_uv = True
                g.uv_maps.add(table.infos[i].uv_map)
        key_of_use = _instance_key(inst, obj)
        g.uses.append((matrix, lut, name, key_of_use))
        g.pass_index[key_of_use] = int(getattr(obj, "pass_index", 0))
        g.object_names[key_of_use] = obj.name

    for what, names in sorted(unsupported.items()):
        log.warn(f"{what} are not rendered: {len(names)} object{'s' if len(names) > 1 else ''} skipped "
                 f"({_shown(names)})")
    if volume_only:
        log.warn("volume-only materials (a Volume shader, nothing in Surface) are not rendered: their faces "
                 f"are left out of {len(volume_only)} object{'s' if len(volume_only) > 1 else ''} "
                 f"({_shown(volume_only)})")
    return geometries, lights


def _shown(names) -> str:
    """Up to five names, quoted, for a warning."""
    return ", ".join(f"'{n}'" for n in sorted(names)[:5]) + (" ..." if len(names) > 5 else "")


