"""Triangle setup for the rasterizer: perspective divide, viewport, snapping to
fixed point, orientation, culling, bounding boxes and binning into tiles.

The per-sample loop itself (edge functions, top-left rule, depth test) is in
kernels/raster.c; this module prepares exactly what it reads.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernels
from .depth import reversed_depth
from .limits import PIECE_SWAPPED, PIECE_WHOLE, SUBPIXEL_BITS, SUBPIXEL_ONE, TILE_SIZE
from .workspace import WORKSPACE


@dataclass
class ScreenTriangles:
    xy: np.ndarray        # (N, 6) int32 fixed-point x0 y0 x1 y1 x2 y2, counter-clockwise
    screen: np.ndarray    # (N, 6) float64 the same vertices unsnapped, in pixels (for interpolation)
    bbox: np.ndarray      # (N, 4) int32 pixel bounds, half-open, clamped to the frame
    depth: np.ndarray     # (N, 3) float32 reversed-Z keys
    inv_w: np.ndarray     # (N, 3) float32
    piece: np.ndarray     # (N,) int32 PIECE_WHOLE, PIECE_SWAPPED or a row of piece_bary
    piece_bary: np.ndarray  # (M, 9) float64: clipped pieces' vertex barycentrics in the original triangle
    orig: np.ndarray      # (N,) int32 original triangle index
    culled: int = 0
    degenerate: int = 0
    offscreen: int = 0

    def __len__(self):
        return len(self.orig)

    def barycentrics(self, t) -> np.ndarray:
        """(len(t), 3, 3) float64: row k = screen vertex k's barycentrics in the original triangle."""
        piece = self.piece[t]
        out = np.broadcast_to(np.eye(3), (len(piece), 3, 3)).copy()
        out[piece == PIECE_SWAPPED] = np.eye(3)[[0, 2, 1]]
        cut = piece >= 0
        out[cut] = self.piece_bary[piece[cut]].reshape(-1, 3, 3)
        return out

    def subset(self, pick) -> "ScreenTriangles":
        return ScreenTriangles(xy=self.xy[pick], screen=self.screen[pick], bbox=self.bbox[pick],
                               depth=self.depth[pick], inv_w=self.inv_w[pick], piece=self.piece[pick],
                               piece_bary=self.piece_bary, orig=self.orig[pick])


def to_screen(clip: np.ndarray, width: int, height: int) -> np.ndarray:
    """Perspective divide and the notes' viewport transform: (.., 4) -> (.., 2) pixels, y up."""
    ndc = clip[..., :2] / clip[..., 3:4]
    return np.stack([(ndc[..., 0] + 1.0) * (width / 2), (ndc[..., 1] + 1.0) * (height / 2)], axis=-1)


def snap(screen: np.ndarray) -> np.ndarray:
    """Round to the fixed-point grid (SUBPIXEL_BITS fractional bits)."""
    return np.rint(screen * SUBPIXEL_ONE).astype(np.int64)


def setup_triangles(clip, bary, orig, width, height, backface_culling=False, region=None) -> ScreenTriangles:
    """From clipped triangles (T, 3, 4) to the rasterizer's records.

    ``bary`` and ``orig`` may be None: identity barycentrics, triangles in order."""
    n = len(clip)
    screen = to_screen(clip, width, height)                           # (T, 3, 2) float64
    fixed = snap(screen)                                              # (T, 3, 2) int64
    x, y = fixed[..., 0], fixed[..., 1]
    area2 = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (y[:, 1] - y[:, 0]) * (x[:, 2] - x[:, 0])  # exact: < 2^53
    degenerate = area2 == 0
    back = area2 < 0
    drop = degenerate | back if backface_culling else degenerate
    culled = int((back & ~degenerate).sum()) if backface_culling else 0

    x0, y0, x1, y1 = (0, 0, width, height) if region is None else region
    lo_x = np.minimum(np.minimum(x[:, 0], x[:, 1]), x[:, 2])
    lo_y = np.minimum(np.minimum(y[:, 0], y[:, 1]), y[:, 2])
    hi_x = np.maximum(np.maximum(x[:, 0], x[:, 1]), x[:, 2])
    hi_y = np.maximum(np.maximum(y[:, 0], y[:, 1]), y[:, 2])
    # A sample of pixel i lies in [i * ONE, (i + 1) * ONE] (16x MSAA has one on
    # the pixel's edge), so the pixels that can be hit are
    # ceil(lo / ONE) - 1 .. floor(hi / ONE). (>> is floor division, also below 0.)
    bbox = np.empty((n, 4), np.int32)
    bbox[:, 0] = np.clip(-((-lo_x) >> SUBPIXEL_BITS) - 1, x0, x1)
    bbox[:, 1] = np.clip(-((-lo_y) >> SUBPIXEL_BITS) - 1, y0, y1)
    bbox[:, 2] = np.clip((hi_x >> SUBPIXEL_BITS) + 1, x0, x1)
    bbox[:, 3] = np.clip((hi_y >> SUBPIXEL_BITS) + 1, y0, y1)
    onscreen = (bbox[:, 2] > bbox[:, 0]) & (bbox[:, 3] > bbox[:, 1])
    keep = onscreen & ~drop
    every = bool(keep.all())
    take = (lambda a: a) if every else (lambda a: a[keep])  # noqa: E731

    depth = reversed_depth(clip).astype(np.float32)
    inv_w = (1.0 / clip[..., 3]).astype(np.float32)
    fixed32 = take(fixed.astype(np.int32).reshape(n, 6))
    screen = take(screen.reshape(n, 6))
    depth, inv_w = take(depth), take(inv_w)
    kept_back = take(back)
    if bary is None:
        piece_bary = np.zeros((0, 9))
        piece = np.where(kept_back, PIECE_SWAPPED, PIECE_WHOLE).astype(np.int32)
        orig32 = np.nonzero(keep)[0].astype(np.int32)
    else:
        piece_bary = np.array(take(bary.reshape(n, 9)), np.float64)
        piece = np.arange(len(piece_bary), dtype=np.int32)
        orig32 = take(np.asarray(orig, np.int32))
    # Clockwise triangles get vertices 1 and 2 swapped so the kernel only ever
    # sees one winding; everything per vertex moves with them.
    flip = np.nonzero(kept_back)[0]
    if len(flip):
        arrays = ((fixed32, 2), (screen, 2), (depth, 1), (inv_w, 1)) + (((piece_bary, 3),) if bary is not None else ())
        for arr, width_ in arrays:
            v1 = arr[flip, width_:2 * width_].copy()
            arr[flip, width_:2 * width_] = arr[flip, 2 * width_:3 * width_]
            arr[flip, 2 * width_:3 * width_] = v1
    return ScreenTriangles(
        xy=np.ascontiguousarray(fixed32),
        # Coverage uses the snapped triangle; interpolation the exact one, since
        # a 1/512-pixel snap of a near-plane vertex (w ~ near) moves attributes
        # far away by up to 1e-4 relative (seen on a floor through the camera).
        screen=np.ascontiguousarray(screen),
        bbox=np.ascontiguousarray(take(bbox)),
        depth=np.ascontiguousarray(depth),
        inv_w=np.ascontiguousarray(inv_w),
        piece=np.ascontiguousarray(piece),
        piece_bary=np.ascontiguousarray(piece_bary),
        orig=np.ascontiguousarray(orig32),
        culled=culled,
        degenerate=int(degenerate.sum()),
        offscreen=int((~onscreen & ~drop).sum()),
    )


def setup_screen_triangles(clip_vertices, corner_vertex, width, height, backface_culling=False, region=None,
                           threads=1):
    """Every triangle of the frame set up: (ScreenTriangles, plane cuts, triangles clipped).

    The C kernel sets up the triangles that need no clipping in one pass and
    flags the rest; kernels/clip.c clips those in homogeneous space (as
    core/clip.py does, bit for bit), sets the pieces up and merges them with
    the others in submission order."""
    from .clip import clip_planes  # noqa: PLC0415

    n = len(corner_vertex)
    x0, y0, x1, y1 = (0, 0, width, height) if region is None else region
    planes = clip_planes(width, height)
    gx, gy = float(planes[2, 3]), float(planes[4, 3])
    ws = WORKSPACE
    out = _records(n)
    needs_clip = ws.empty("needs clip", n, np.uint8)
    kept, degenerate, culled, offscreen, flagged, planes_crossed = _kernels.setup_triangles(
        clip_vertices, corner_vertex, width, height, x0, y0, x1, y1, bool(backface_culling), gx, gy,
        out["xy"], out["screen"], out["bbox"], out["depth"], out["inv_w"], out["piece"], out["orig"], needs_clip,
        ws.empty("screen vertices", len(clip_vertices) * _kernels.SCREEN_VERTEX_BYTES, np.uint8), threads)
    rows, piece_bary, cuts = kept, np.zeros((0, 9)), 0
    if flagged:
        shared = (clip_vertices, corner_vertex, needs_clip, width, height, x0, y0, x1, y1, bool(backface_culling),
                  gx, gy, planes_crossed)
        pieces, cuts, more_degenerate, more_culled, more_offscreen = _kernels.count_clipped_pieces(
            *shared, threads)
        degenerate += more_degenerate
        culled += more_culled
        offscreen += more_offscreen
        if pieces:
            rows = kept + pieces
            if rows > n:   # more pieces than the triangles they replace: larger records, the unclipped rows copied
                grown = _records(rows, "clipped ")
                for k in out:
                    grown[k][:kept] = out[k][:kept]
                out = grown
            piece_bary = ws.empty("piece barycentrics", (pieces, 9), np.float64)
            _kernels.fill_clipped_pieces(*shared, kept, out["xy"], out["screen"], out["bbox"], out["depth"],
                                         out["inv_w"], out["piece"], out["orig"], piece_bary, threads)
    tris = ScreenTriangles(**{k: v[:rows] for k, v in out.items()}, piece_bary=piece_bary, culled=int(culled),
                           degenerate=int(degenerate), offscreen=int(offscreen))
    return tris, int(cuts), int(flagged)


def _records(rows: int, tag: str = "") -> dict:
    """Uninitialised screen-triangle records for ``rows`` triangles, from the workspace."""
    ws = WORKSPACE
    return dict(xy=ws.empty(tag + "xy", (rows, 6), np.int32), screen=ws.empty(tag + "screen", (rows, 6), np.float64),
                bbox=ws.empty(tag + "bbox", (rows, 4), np.int32), depth=ws.empty(tag + "depth", (rows, 3), np.float32),
                inv_w=ws.empty(tag + "inv_w", (rows, 3), np.float32), piece=ws.empty(tag + "piece", rows, np.int32),
                orig=ws.empty(tag + "orig", rows, np.int32))


def tile_grid(width: int, height: int) -> tuple[int, int]:
    return -(-width // TILE_SIZE), -(-height // TILE_SIZE)


def bin_triangles(tris: ScreenTriangles, width: int, height: int, threads: int = 1):
    """Per-tile lists of triangle indices (CSR: offsets (tiles + 1,), indices)."""
    tiles_x, tiles_y = tile_grid(width, height)
    chunk_counts = np.empty((max(threads, 1), tiles_x * tiles_y), np.int32)
    none = np.zeros(1, np.int32)
    chunks = _kernels.bin_triangles(tris.bbox, tiles_x, tiles_y, chunk_counts, none, none, False, threads)
    offsets = np.zeros(tiles_x * tiles_y + 1, np.int64)
    np.cumsum(chunk_counts[:chunks].sum(axis=0, dtype=np.int64), out=offsets[1:])
    if offsets[-1] >= 2**31:
        raise ValueError(f"render: {offsets[-1]} triangle-tile pairs exceed the binning limit of 2^31")
    offsets = offsets.astype(np.int32)
    indices = WORKSPACE.empty("tile triangles", max(int(offsets[-1]), 1), np.int32)
    _kernels.bin_triangles(tris.bbox, tiles_x, tiles_y, chunk_counts, offsets, indices, True, threads)
    return offsets, indices
