"""The previous and the next frame, for the Vector pass, read as Cycles reads them.

Cycles (its Blender sync, with the vector pass on and motion blur off) evaluates
the scene at frame - 1 and frame + 1 through ``RenderEngine.frame_set`` and takes,
at each, every object's ``matrix_world``, the camera's matrix and lens, and a
mesh's evaluated vertex positions when their count is the current frame's (else
the object moves rigidly); then it returns to the frame being rendered. This
does the same: instances are matched by Mesh.key (instancer, object, persistent
id), so geometry-node and collection instances keep their identity. An instance
missing from the other frame, or positions that are not finite there, count as
not moving. Only run when the pass is on: it costs two scene evaluations (and
the one back to the frame).
"""
from __future__ import annotations

import time

import numpy as np

import tessera

from .instances import _instance_key
from .camera import view_camera
from .mesh import read_positions


def _read_frame(depsgraph, vertex_counts: dict) -> tuple:
    """({key: matrix_world}, {key: evaluated positions}) of the wanted instances at the
    depsgraph's current frame; positions only where the vertex count matches."""
    matrices, positions, read = {}, {}, {}
    for inst in depsgraph.object_instances:
        obj = inst.object
        if obj.type != "MESH" or not inst.show_self:
            continue
        key = _instance_key(inst, obj)
        count = vertex_counts.get(key)
        if count is None:
            continue
        matrices[key] = np.array(inst.matrix_world, np.float64)
        me = obj.data
        if me is None or len(me.vertices) != count:
            continue
        pointer = me.as_pointer()   # instances of one evaluated mesh read it once
        if pointer not in read:
            read[pointer] = read_positions(me)
        positions[key] = read[pointer]
    return matrices, positions


def _pose(mesh, matrix, positions, same: dict):
    """The MeshPose of ``mesh`` at another frame, or None where it did not move."""
    if matrix is None:
        return None
    deformed = None
    if positions is not None:
        seen = (id(positions), id(mesh.positions))
        if seen not in same:     # compared once per geometry, not per instance
            same[seen] = not np.isfinite(positions).all() or np.array_equal(positions, mesh.positions)
        deformed = None if same[seen] else positions
    if deformed is None and np.array_equal(matrix, mesh.matrix):
        return None
    return tessera.MeshPose(matrix, deformed)


def attach_frame_poses(engine, depsgraph, tscene, width: int, height: int, views=("",)) -> dict:
    """Set each mesh's previous and next pose (Mesh.set_poses) from the frames either
    side of the current one, and return {view: (previous camera, next camera)}; the
    scene is evaluated at the current frame again afterwards."""
    scene = depsgraph.scene
    frame, subframe = scene.frame_current, scene.frame_subframe
    vertex_counts = {m.key: len(m.positions) for m in tscene.meshes if m.key is not None}
    read, cameras = {}, {view: [] for view in views}
    try:
        for delta in (-1, 1):
            engine.frame_set(frame + delta, subframe)
            read[delta] = _read_frame(depsgraph, vertex_counts)
            for view in views:
                if view:
                    engine.active_view_set(view)
                cameras[view].append(view_camera(engine, depsgraph, scene, width, height))
    finally:
        engine.frame_set(frame, subframe)
    same: dict = {}
    for mesh in tscene.meshes:
        (m_prev, p_prev), (m_next, p_next) = ((r[0].get(mesh.key), r[1].get(mesh.key)) for r in (read[-1], read[1]))
        mesh.set_poses(_pose(mesh, m_prev, p_prev, same), _pose(mesh, m_next, p_next, same))
    return {view: tuple(pair) for view, pair in cameras.items()}


def timed_attach(engine, depsgraph, exported, views) -> dict:
    """attach_frame_poses on an export, its time in the export's timings."""
    t = time.perf_counter()
    cameras = attach_frame_poses(engine, depsgraph, exported.scene, exported.width, exported.height, views)
    exported.timings["previous and next frame (vector pass)"] = time.perf_counter() - t
    return cameras
