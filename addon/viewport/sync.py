"""The scene as the 3D view last exported it, brought up to date from
``depsgraph.updates`` on every ``view_update`` (main thread only).

What an update costs (``SyncStats`` says which path ran and what it read):

* **moved objects** (transform-only updates of plain mesh objects the view
  already has): their instances get the new ``matrix_world``, nothing else is
  read: no walk over the scene, no mesh, no material;
* **anything else** (geometry, materials, lights, world, collections, objects
  added or deleted, visibility): one walk over ``depsgraph.object_instances``
  (export.walk_instances) in which a mesh is read again only if its object or
  mesh datablock reported a geometry change (export.build_meshes' cache keeps
  the rest, arrays and validated ``tessera.Mesh``), and a material is
  converted again only if a material, node tree or image changed.

A material edit also tags its objects' geometry; Blender tags the Mesh
datablock's geometry only when the mesh itself changed, so an object's
geometry update alone, in the same batch as a material update, keeps its mesh.

Undo, redo and file loads rebuild everything: Blender replaces every datablock
then, and the cache's keys (evaluated mesh pointers) mean nothing afterwards.

Every sync makes a new ``tessera.Scene`` from new lists: a scene handed to
the render worker is a snapshot nothing changes afterwards.
"""
from __future__ import annotations

import copy
import dataclasses
import time

import bpy
import numpy as np

import tessera

from .. import export as _export
from ..export import material as _material
from ..export import world as _world
from ..export.texture_cache import TEXTURES

# Bumped by the undo, redo and load handlers (register_handlers): a sync that
# sees another value than its last rebuilds from scratch.
_EPOCH = [0]

# Datablocks whose effect arrives as updates of the datablocks they drive.
_SELF_REPORTING = ("Action", "Screen", "WorkSpace", "WindowManager", "Text", "Brush", "Palette")
_MATERIAL_TYPES = ("Material", "ShaderNodeTree", "Image", "Texture", "NodeTree", "GeometryNodeTree")
# The updates a material edit makes, whose objects' geometry tags are the edit's own
# (a Geometry Nodes tree, a Displace texture or an image do change geometry).
_SHADER_TYPES = ("Material", "ShaderNodeTree")
# A camera that sees nothing in particular: the scene's placeholder until a view's camera replaces it.
_PLACEHOLDER = tessera.Camera(np.eye(4), tessera.perspective(1.0, 1.0, 0.1, 100.0), name="3D view")


@bpy.app.handlers.persistent
def _bump_epoch(*_args):
    _EPOCH[0] += 1


_HANDLERS = ("undo_post", "redo_post", "load_post")


def register_handlers():
    for name in _HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        if _bump_epoch not in handlers:
            handlers.append(_bump_epoch)


def unregister_handlers():
    for name in _HANDLERS:
        handlers = getattr(bpy.app.handlers, name)
        while _bump_epoch in handlers:
            handlers.remove(_bump_epoch)


@dataclasses.dataclass
class SyncStats:
    path: str = ""                 # "full", "walk", "moved" or "none"
    meshes_read: tuple = ()        # objects whose mesh was read from Blender
    materials_converted: int = 0
    matrices: int = 0              # instances given a new matrix
    seconds: float = 0.0


@dataclasses.dataclass
class _Changes:
    structure: bool = False        # walk the instances again
    moved: list = dataclasses.field(default_factory=list)
    geometry_objects: set = dataclasses.field(default_factory=set)
    geometry_meshes: set = dataclasses.field(default_factory=set)
    materials: bool = False
    shader_only: bool = True       # every material-like update is a material or a shader node tree
    settings: bool = False

    @property
    def any(self) -> bool:
        return bool(self.structure or self.moved or self.materials or self.settings)


def _original_name(id_) -> str:
    """The datablock's full name (a linked "Cube" and a local one differ)."""
    original = getattr(id_, "original", None)
    return (original or id_).name_full


def classify(updates) -> _Changes:
    """What a batch of ``depsgraph.updates`` asks of the exported scene."""
    c = _Changes()
    for u in updates:
        id_ = u.id
        kind = type(id_).__name__
        if isinstance(id_, bpy.types.Object):
            if id_.type == "CAMERA":
                continue        # the view's camera is the region's, not an object's
            # (an animated transform also comes tagged as shading)
            if id_.type == "MESH" and u.is_updated_transform and not u.is_updated_geometry:
                c.moved.append(id_)
                continue
            c.structure = True
            if u.is_updated_geometry:
                c.geometry_objects.add(_original_name(id_))
        elif isinstance(id_, bpy.types.Mesh):
            c.structure = True
            if u.is_updated_geometry:
                c.geometry_meshes.add(_original_name(id_))
        elif kind in _MATERIAL_TYPES or isinstance(id_, (bpy.types.Material, bpy.types.NodeTree, bpy.types.Image)):
            c.structure = c.materials = True
            c.shader_only &= kind in _SHADER_TYPES
        elif kind in _SELF_REPORTING:
            continue        # what they change reports itself (an animated object, a material)
        else:
            # collections, worlds, lights, anything new, and the scene: hiding an object
            # or a collection, Film > Transparent, linking and unlinking all come as a
            # bare Scene update. Walk again (what did not change is not read again).
            c.structure = True
            c.settings |= isinstance(id_, bpy.types.Scene)
    if c.materials and c.shader_only:
        c.geometry_objects.clear()      # the material edit's own tag, not a geometry change
    return c


class ViewportSync:
    """One 3D view's exported scene."""

    def __init__(self):
        self._geometry: dict = {}         # export.build_meshes' cache
        self._materials: dict = {}        # material name -> MaterialInfo
        self._plain: dict = {}            # original object name -> index in meshes (objects drawn once, not instanced)
        self._epoch = None
        self._dirty = False               # a sync failed: what it was to read has not been read
        self._instancers: set = set()     # objects whose instances (geometry nodes, collections) are drawn
        self.meshes: list = []
        self.scene = None                 # tessera.Scene with a placeholder camera
        self.background = (0.0, 0.0, 0.0, 0.0)
        self.warnings: list = []
        self.generation = 0               # bumped by every sync that changed the scene
        self.stats = SyncStats()

    def update(self, depsgraph) -> SyncStats:
        """Bring the scene up to date with ``depsgraph`` and its ``updates``."""
        t0 = time.perf_counter()
        if self.scene is None or self._epoch != _EPOCH[0] or self._dirty:
            # after a failed sync the batch it dropped from the caches is gone: read everything again
            self._dirty = True
            self._rebuild(depsgraph, "full")
            self._dirty = False
        else:
            changes = classify(depsgraph.updates)
            if changes.moved and not changes.structure and not self._movable(changes.moved):
                changes.structure = True    # an object the view lacks, an instancer or a zero scale: walk
            if changes.structure:
                self._dirty = True
                self._drop_changed(changes)
                self._rebuild(depsgraph, "walk")
                self._dirty = False
            elif changes.moved:
                self._move(changes.moved)
            else:
                self.stats = SyncStats("none")
        self.stats.seconds = time.perf_counter() - t0
        return self.stats

    def _drop_changed(self, changes: _Changes):
        if changes.materials:
            self._materials.clear()
        if not (changes.geometry_objects or changes.geometry_meshes):
            return
        for key in list(self._geometry):
            owners, mesh_names = self._geometry[key][2:]
            if owners & changes.geometry_objects or mesh_names & changes.geometry_meshes:
                del self._geometry[key]

    def _rebuild(self, depsgraph, path: str):
        if path == "full":
            self._geometry.clear()
            self._materials.clear()
            self._epoch = _EPOCH[0]
        scene = getattr(depsgraph, "scene_eval", None) or depsgraph.scene
        log = _export.Log()
        converted_before = len(self._materials)
        cache = {k: v[:2] for k, v in self._geometry.items()}
        textures = TEXTURES.begin()
        try:
            TEXTURES.drop_removed_images()
            table = _export.MaterialTable(_material.MaterialConverter(log, frame=scene.frame_current), self._materials)
            geometries, lights = _export.walk_instances(depsgraph, table, log)
            # never xatlas on Blender's UI thread: a cached unwrap or a box projection
            unwrap = {"run_xatlas": False}
            known = {ck[0] for ck in cache}
            read = tuple(sorted(g.name for k, g in geometries.items() if k not in known))
            meshes, _n = _export.build_meshes(geometries, _export._uv_pass_requested(depsgraph), log,
                                              _export._mesh.Timings(), unwrap, cache=cache)
            radiance = _world.world_radiance(scene.world, log)
            tscene = tessera.Scene(meshes, table.materials, lights, _PLACEHOLDER, ambient=radiance, name=scene.name)
            textures.commit()
        finally:
            textures.close()
        owners = {}
        for k, g in geometries.items():
            names = {g.mesh.name_full}
            if getattr(g.mesh, "original", None) is not None:
                names.add(g.mesh.original.name_full)
            owners[k] = (frozenset(g.owners), frozenset(names))
        self._geometry = {ck: (*v, *owners[ck[0]]) for ck, v in cache.items() if ck[0] in owners}
        self._plain = {}
        self._instancers = set()
        for i, m in enumerate(meshes):
            parent, name, _pid = m.key
            if not parent:
                self._plain.setdefault(name, []).append(i)
            else:
                self._instancers.add(parent)
        self.meshes = meshes
        self.scene = tscene
        self.background = ((0.0, 0.0, 0.0, 0.0) if scene.render.film_transparent
                           else (*(float(c) for c in radiance), 1.0))
        self.warnings = log.warnings
        self.generation += 1
        self.stats = SyncStats(path, read, len(self._materials) - converted_before if path != "full"
                               else len(self._materials))

    @staticmethod
    def _matrix(obj):
        matrix = np.array(obj.matrix_world, np.float64)
        ok = np.isfinite(matrix).all() and abs(np.linalg.det(matrix[:3, :3])) >= 1e-300
        return matrix if ok else None

    def _movable(self, moved) -> bool:
        # an object that instances others (geometry nodes' instances do not make it an
        # "instancer") moves them too: that takes a walk
        return all(_original_name(obj) in self._plain and _original_name(obj) not in self._instancers
                   and not obj.is_instancer and self._matrix(obj) is not None for obj in moved)

    def _move(self, moved):
        meshes = list(self.meshes)
        count = 0
        for obj in moved:
            matrix = self._matrix(obj)
            for i in self._plain[_original_name(obj)]:
                m = copy.copy(meshes[i])
                m.matrix = matrix
                meshes[i] = m
                count += 1
        if count == 0:
            self.stats = SyncStats("none")
            return
        self.meshes = meshes
        scene = copy.copy(self.scene)
        scene.meshes = meshes
        self.scene = scene
        self.generation += 1
        self.stats = SyncStats("moved", (), 0, count)
