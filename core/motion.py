"""The vector pass: how far each pixel's surface point moves, in pixels, towards
the previous and from the next frame, in Cycles' four channels.

Cycles' convention (``camera_motion_vector`` in intern/cycles/kernel/camera/camera.h,
called by ``primitive_motion_vector`` in kernel/geom/primitive.h): the shaded
point and the same surface point at the previous and the next frame are
projected to raster coordinates (pixels, x right, y up from the bottom edge)
by the camera of their own frame, and the pass holds

    (previous - now).x, (previous - now).y, (now - next).x, (now - next).y

so the first pair points back to where the point was and the second pair is
the motion from the next frame to this one (both are "motion towards the
past"; the forward motion is minus the last two). Blender's Vector Blur node
reads it so.

Here the point is where the pixel's centre ray meets the plane of the pixel's
one triangle (the triangle pass: one surface, never a blend), and its position
at another frame is the same barycentric blend of that triangle's vertices
there: each mesh's MeshPose (matrix, and positions when it deforms) projected
by Scene.previous_camera / next_camera. That covers camera motion, object
motion and deformation in one formula. A mesh without a pose, and a scene
without a camera for that frame, do not move; the background is 0.

Why a 3x3 matrix per triangle and frame is all a pixel needs: with r_i the
current raster-homogeneous coordinates (x w, y w, w) of vertex i, the point seen
at pixel p = (px, py, 1) has barycentrics b_i proportional to p . n_i, where
n_i = r_j x r_k (Cramer's rule on sum b_i r_i ~ p). Projection is linear in
homogeneous coordinates, so the point at another frame projects to
sum b_i r'_i ~ H p with H = sum_i r'_i n_i^T, and dividing by the third
coordinate cancels the barycentrics' normalisation. Triangles that cross the
camera plane need no clipping: this is the plane's intersection, not a
rasterization. The per-triangle and per-pixel work is element-wise NumPy in
float64, in bands of rows, on one thread: the pass is the same for any thread
count.
"""
from __future__ import annotations

import numpy as np

# Pixels per band: the per-triangle tables of one band stay small (a few MB)
# whatever the frame size.
BAND_PIXELS = 1 << 16


def raster_rows(camera, width: int, height: int) -> np.ndarray:
    """(3, 4): world point -> raster-homogeneous (x w, y w, w) of ``camera``, raster
    in pixels with x right and y up from the image's bottom-left corner."""
    clip = (camera.projection @ camera.view)[[0, 1, 3]]
    to_raster = np.array([[width / 2, 0, width / 2], [0, height / 2, height / 2], [0, 0, 1]])
    return to_raster @ clip


def _stacked(rows: np.ndarray, matrices: np.ndarray) -> np.ndarray:
    """rows (3, 4) times each of matrices (M, 4, 4), summed element-wise: (M, 3, 4)."""
    return (rows[None, :, :, None] * matrices[:, None, :, :]).sum(axis=2)


def _raster_homogeneous(affine: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Each triangle's affine map (3, 4, U) applied to its three points (3 vertices,
    3, U): (3 coordinates, 3 vertices, U), triangles last so that every step runs
    over them."""
    return (affine[:, None, :3] * points[None]).sum(axis=2) + affine[:, None, 3]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of (3, U) vectors, element-wise."""
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _take_last(table: np.ndarray, index: np.ndarray) -> np.ndarray:
    """table[..., index] as one 1-D gather per leading entry (NumPy's take along the last
    axis of a 2-D array goes element by element)."""
    flat = table.reshape(-1, table.shape[-1])
    out = np.empty((len(flat), len(index)), table.dtype)
    for row, values in enumerate(flat):
        np.take(values, index, out=out[row])
    return out.reshape(table.shape[:-1] + (len(index),))


class _Geometry:
    """Every mesh's triangles and its positions at each frame, concatenated once per
    frame (meshes that share their arrays, such as instances, share one copy)."""

    def __init__(self, meshes):
        self.triangle_start = np.zeros(len(meshes) + 1, np.int64)
        np.cumsum([len(m.triangles) for m in meshes], out=self.triangle_start[1:])
        shapes, self.shape_of_mesh = {}, np.zeros(len(meshes), np.int64)
        chosen = []
        for i, m in enumerate(meshes):
            arrays = (m.triangles, m.positions, *(p.positions if p is not None and p.positions is not None
                                                  else m.positions for p in (m.previous, m.next)))
            key = tuple(id(a) for a in arrays)
            if key not in shapes:
                shapes[key] = len(chosen)
                chosen.append(arrays)
            self.shape_of_mesh[i] = shapes[key]
        counts = np.array([[len(a[0]), len(a[1])] for a in chosen], np.int64).reshape(-1, 2)
        self.shape_triangle_start = np.concatenate([[0], np.cumsum(counts[:, 0])])
        vertex_start = np.concatenate([[0], np.cumsum(counts[:, 1])])
        self.triangles = (np.concatenate([a[0] + vertex_start[s] for s, a in enumerate(chosen)])
                          if chosen else np.zeros((0, 3), np.int64))
        self.positions = []      # per frame (now, previous, next): (3, V), one row per coordinate
        for frame in range(3):
            same = frame and all(a[1 + frame] is a[1] for a in chosen)
            self.positions.append(self.positions[0] if same else
                                  np.ascontiguousarray(np.concatenate([a[1 + frame] for a in chosen]).T)
                                  if chosen else np.zeros((3, 0), np.float32))

    def corners(self, triangles: np.ndarray) -> tuple:
        """(mesh of each, and per frame its corners (3 vertices, 3, U)) for global triangle numbers."""
        mesh = np.searchsorted(self.triangle_start, triangles, side="right") - 1
        rows = self.shape_triangle_start[self.shape_of_mesh[mesh]] + (triangles - self.triangle_start[mesh])
        vertices = self.triangles[rows].T                       # (3, U)
        done: dict = {}
        for p in self.positions:
            if id(p) not in done:
                done[id(p)] = np.stack([_take_last(p, v) for v in vertices]).astype(np.float64)
        return mesh, [done[id(p)] for p in self.positions]


def _frame_rows(scene, width, height, which):
    """(the frame's raster rows per mesh (M, 3, 4), which meshes move there (M,) bool)."""
    camera = getattr(scene, f"{which}_camera")
    poses = [getattr(m, which) for m in scene.meshes]
    matrices = np.stack([m.matrix if p is None or p.matrix is None else p.matrix
                         for m, p in zip(scene.meshes, poses)]) if poses else np.zeros((0, 4, 4))
    moves = np.array([camera is not None or p is not None for p in poses], bool)
    return _stacked(raster_rows(camera or scene.camera, width, height), matrices), moves


def _homographies(geometry, now, frames, triangles) -> np.ndarray:
    """(9 per frame, U + 1): each triangle's 3x3 map from a pixel (px, py, 1) of this frame
    to the raster-homogeneous point at each frame, row-major; a triangle that does not move
    there, and the extra last column (the background), get the identity, which maps a
    pixel onto itself exactly (a motion of 0, not 1e-13)."""
    mesh, corners = geometry.corners(triangles)
    r = _raster_homogeneous(_take_last(now, mesh), corners[0])
    n = np.stack([_cross(r[:, 1], r[:, 2]), _cross(r[:, 2], r[:, 0]), _cross(r[:, 0], r[:, 1])], axis=1)
    table = np.empty((len(frames), 3, 3, len(triangles) + 1))
    table[..., -1] = np.eye(3)
    for t, (f, rows, moves) in enumerate(frames):
        r_f = _raster_homogeneous(_take_last(rows, mesh), corners[f])
        table[t, ..., :-1] = (r_f[:, None] * n[None]).sum(axis=2)    # sum over vertices i of r_f[c, i] n[k, i]
        still = np.flatnonzero(~moves[mesh])
        if len(still):
            table[t][..., still] = np.eye(3)[:, :, None]
    return table.reshape(len(frames) * 9, len(triangles) + 1)


def motion_vectors(scene, triangle: np.ndarray, jitter=(0.0, 0.0)) -> np.ndarray:
    """(H, W, 4) float32, top row first: Cycles' Vector pass for the pixels of
    ``triangle`` (the triangle pass, -1 for background, which gets 0) rendered
    with the image shifted by ``jitter`` pixels (the ray at a pixel centre c is
    then the unshifted camera's ray at c - jitter, which is where "now" is)."""
    H, W = triangle.shape
    out = np.zeros((H, W, 4), np.float32)
    frames = [(1 + f, *_frame_rows(scene, W, H, which)) for f, which in enumerate(("previous", "next"))]
    frames = [f for f in frames if f[2].any()]
    if not frames:
        return out
    geometry = _Geometry(scene.meshes)
    # per frame, (3, 4, M): mesh last, for one gather per entry
    now = np.ascontiguousarray(_stacked(raster_rows(scene.camera, W, H),
                                        np.stack([m.matrix for m in scene.meshes])).transpose(1, 2, 0))
    frames = [(f, np.ascontiguousarray(rows.transpose(1, 2, 0)), moves) for f, rows, moves in frames]
    # Each triangle's column in its band's table, found without sorting: after the
    # scatter, the pixels that kept their own number are one per triangle. The slot
    # past the end is where -1 (background) reads: the table's identity column.
    slot = np.empty(int(geometry.triangle_start[-1]) + 1, np.int64)
    jx, jy = (float(v) for v in jitter)
    band_rows = max(1, BAND_PIXELS // W)
    px_rows = np.tile(np.arange(W) + (0.5 - jx), band_rows)
    for r0 in range(0, H, band_rows):
        r1 = min(H, r0 + band_rows)
        tri = triangle[r0:r1].reshape(-1)
        if tri.max() < 0:
            continue
        order = np.arange(len(tri))
        slot[tri] = order
        triangles = tri[slot[tri] == order]
        triangles = triangles[triangles >= 0]
        slot[triangles] = np.arange(len(triangles))
        slot[-1] = len(triangles)
        table = _take_last(_homographies(geometry, now, frames, triangles), slot[tri])
        px = px_rows[:len(tri)]
        py = np.repeat((H - 1 - np.arange(r0, r1)) + (0.5 - jy), W)
        vector = out[r0:r1].reshape(-1, 4)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            for t, (f, _, _) in enumerate(frames):
                h = table[9 * t:9 * t + 9]
                w = h[6] * px + h[7] * py + h[8]
                x, y = (h[0] * px + h[1] * py + h[2]) / w, (h[3] * px + h[4] * py + h[5]) / w
                # previous - now; now - next
                vector[:, 2 * f - 2], vector[:, 2 * f - 1] = (x - px, y - py) if f == 1 else (px - x, py - y)
        # a point on the other frame's camera plane (w = 0) has no raster position
        vector[~np.isfinite(vector)] = 0.0
    return out


def describe(scene) -> str:
    """The report line: what moves between the frames the pass looks at."""
    cameras = [w for w in ("previous", "next") if getattr(scene, f"{w}_camera") is not None]
    moving = sum(1 for m in scene.meshes if m.previous is not None or m.next is not None)
    deforming = sum(1 for m in scene.meshes
                    if any(p is not None and p.positions is not None for p in (m.previous, m.next)))
    camera = f"camera at the {' and '.join(cameras)} frame" if cameras else "still camera"
    return (f"Cycles' Vector from the pixel's triangle: {camera}, {moving} of {len(scene.meshes)} meshes "
            f"with poses ({deforming} deforming); background 0")
