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
from .limits import SUBPIXEL_ONE, TILE_SIZE


@dataclass
class ScreenTriangles:
    xy: np.ndarray        # (N, 6) int32 fixed-point x0 y0 x1 y1 x2 y2, counter-clockwise
    screen: np.ndarray    # (N, 6) float64 the same vertices unsnapped, in pixels (for interpolation)
    bbox: np.ndarray      # (N, 4) int32 pixel bounds, half-open, clamped to the frame
    depth: np.ndarray     # (N, 3) float32 reversed-Z keys
    inv_w: np.ndarray     # (N, 3) float32
    bary: np.ndarray      # (N, 9) float32 vertex barycentrics in the original triangle
    orig: np.ndarray      # (N,) int32 original triangle index
    culled: int = 0
    degenerate: int = 0
    offscreen: int = 0

    def __len__(self):
        return len(self.orig)


def to_screen(clip: np.ndarray, width: int, height: int) -> np.ndarray:
    """Perspective divide and the notes' viewport transform: (.., 4) -> (.., 2) pixels, y up."""
    ndc = clip[..., :2] / clip[..., 3:4]
    return np.stack([(ndc[..., 0] + 1.0) * (width / 2), (ndc[..., 1] + 1.0) * (height / 2)], axis=-1)


def snap(screen: np.ndarray) -> np.ndarray:
    """Round to the fixed-point grid (SUBPIXEL_BITS fractional bits)."""
    return np.rint(screen * SUBPIXEL_ONE).astype(np.int64)


def setup_triangles(clip, bary, orig, width, height, backface_culling=False, region=None) -> ScreenTriangles:
    """From clipped triangles (T, 3, 4) to the rasterizer's records."""
    screen = to_screen(clip, width, height)
    fixed = snap(screen)                                              # (T, 3, 2) int64
    e1 = fixed[:, 1] - fixed[:, 0]
    e2 = fixed[:, 2] - fixed[:, 0]
    area2 = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]                  # exact: < 2^53
    degenerate = area2 == 0
    back = area2 < 0
    drop = degenerate | (back if backface_culling else False)
    culled = int((back & ~degenerate).sum()) if backface_culling else 0

    keep = ~drop
    fixed, screen, clip, bary, orig, back = fixed[keep], screen[keep], clip[keep], bary[keep], orig[keep], back[keep]
    # Clockwise triangles are reordered (swap vertices 1 and 2) so the kernel
    # only ever sees one winding; their barycentric rows move with them.
    order = np.where(back[:, None], [0, 2, 1], [0, 1, 2])
    fixed = np.take_along_axis(fixed, order[:, :, None], axis=1)
    screen = np.take_along_axis(screen, order[:, :, None], axis=1)
    clip = np.take_along_axis(clip, order[:, :, None], axis=1)
    bary = np.take_along_axis(bary, order[:, :, None], axis=1)

    x0, y0, x1, y1 = 0, 0, width, height
    if region is not None:
        x0, y0, x1, y1 = region
    lo = fixed.min(axis=1)
    hi = fixed.max(axis=1)
    # A sample of pixel i lies in [i * ONE, (i + 1) * ONE] (16x MSAA has one on
    # the pixel's edge), so the pixels that can be hit are
    # ceil(lo / ONE) - 1 .. floor(hi / ONE).
    bbox = np.empty((len(fixed), 4), np.int64)
    bbox[:, 0] = np.clip(-(-lo[:, 0] // SUBPIXEL_ONE) - 1, x0, x1)
    bbox[:, 1] = np.clip(-(-lo[:, 1] // SUBPIXEL_ONE) - 1, y0, y1)
    bbox[:, 2] = np.clip(hi[:, 0] // SUBPIXEL_ONE + 1, x0, x1)
    bbox[:, 3] = np.clip(hi[:, 1] // SUBPIXEL_ONE + 1, y0, y1)
    onscreen = (bbox[:, 2] > bbox[:, 0]) & (bbox[:, 3] > bbox[:, 1])

    sel = onscreen
    return ScreenTriangles(
        xy=np.ascontiguousarray(fixed[sel].reshape(-1, 6), dtype=np.int32),
        # Coverage uses the snapped triangle; interpolation the exact one, since
        # a 1/512-pixel snap of a near-plane vertex (w ~ near) moves attributes
        # far away by up to 1e-4 relative (seen on a floor through the camera).
        screen=np.ascontiguousarray(screen[sel].reshape(-1, 6), dtype=np.float64),
        bbox=np.ascontiguousarray(bbox[sel], dtype=np.int32),
        depth=np.ascontiguousarray(reversed_depth(clip[sel]), dtype=np.float32),
        inv_w=np.ascontiguousarray(1.0 / clip[sel][..., 3], dtype=np.float32),
        bary=np.ascontiguousarray(bary[sel].reshape(-1, 9), dtype=np.float32),
        orig=np.ascontiguousarray(orig[sel], dtype=np.int32),
        culled=culled,
        degenerate=int(degenerate.sum()),
        offscreen=int((~onscreen).sum()),
    )


def tile_grid(width: int, height: int) -> tuple[int, int]:
    return -(-width // TILE_SIZE), -(-height // TILE_SIZE)


def bin_triangles(tris: ScreenTriangles, width: int, height: int):
    """Per-tile lists of triangle indices (CSR: offsets (tiles + 1,), indices)."""
    tiles_x, tiles_y = tile_grid(width, height)
    counts = np.zeros(tiles_x * tiles_y, np.int32)
    _kernels.bin_triangles(tris.bbox, tiles_x, tiles_y, counts, counts, False)
    offsets = np.zeros(len(counts) + 1, np.int64)
    np.cumsum(counts, out=offsets[1:])
    if offsets[-1] >= 2**31:
        raise ValueError(f"render: {offsets[-1]} triangle-tile pairs exceed the binning limit of 2^31")
    offsets = offsets.astype(np.int32)
    indices = np.empty(max(int(offsets[-1]), 1), np.int32)
    _kernels.bin_triangles(tris.bbox, tiles_x, tiles_y, offsets, indices, True)
    return offsets, indices
