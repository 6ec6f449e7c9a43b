/* The block rasterizer's types and helpers (raster_blocks.c: the lane
 * layout and the proof of its bounds; raster_lanes.h: the lane loops, compiled
 * once per build in build.c). */
#ifndef TESSERA_RASTER_BLOCKS_H
#define TESSERA_RASTER_BLOCKS_H

#include <stdint.h>
#include <immintrin.h>
#include "limits.h"
#include "raster.h"

#define COARSE_BLOCK 16
#define FINE_BLOCK_H 4
#define LANE_EDGE_MAX (1 << 18)     /* |a_k| + |b_k| above this: the scalar path (the bound in raster_blocks.c) */
#define LANE_VALUE_MAX (1 << 30)

/* Boxes of at most this many pixels take the scalar path (rasterize_triangle
 * decides): its setup is cheaper, and a box of a few pixels leaves most of 8
 * lanes empty (the 1M sphere's raster CPU ms with every box in lanes: 94
 * against 68 without AA, 119 against 100 at MSAA 4). */
#define SCALAR_BOX_PIXELS 16
/* 1: a vector with no lane inside skips its depth keys. The branch costs
 * more than it saves (fill 10k, raster CPU ms: 8.0 against 7.6 without AA,
 * 18.5 against 17.3 at MSAA 4; the 9.8k sphere 9.1 against 7.7). */
#define SKIP_EMPTY_VECTORS 0
#define ALWAYS_INLINE static inline __attribute__((always_inline))

/* One frame's lane geometry (raster.h). */
struct RasterLanes {
    int samples, group_px, group_shift, group_vectors, fine_w;   /* a group: the pixels of 1 (or, at 16 samples, 2) vectors; group_px = 1 << group_shift */
    i32x8 lane_x[2], lane_y[2];     /* each lane's sample from its group's lower-left corner, fixed point */
    i32x8 lane_px;                  /* each lane's pixel within its group */
};

/* One triangle's setup for the lanes. */
typedef struct {
    EdgeSetup e;
    int64_t sample_lo[3], sample_hi[3];   /* extremes of a_k sx + b_k sy + bias_k over the samples */
    u32x8 offset[2][3];     /* lane j of vector h of a group: E_k + bias_k at its sample - E_k at the group's corner */
    u32x8 group_step[3];    /* a_k * group_px * ONE */
    f64x4 d[3], inv_area2;
    i32x8 id, bias[3];
} BlockTriangle;

typedef struct {
    int64_t tested;         /* samples of partial blocks inside the box */
    i32x8 written;          /* each lane -1 per sample written */
} LaneCounts;

/* The block [X0, X0 + w) x [Y0, Y0 + h) (pixels): 0 rejected, 1 accepted,
 * 2 partial, and each edge's o_k (the bound in raster_blocks.c). Exact int64. */
ALWAYS_INLINE int classify_block(const BlockTriangle *r, int64_t X0, int64_t Y0, int w, int h, int64_t o[3])
{
    int partial = 0;
    for (int k = 0; k < 3; k++) {
        int64_t corner = r->e.a[k] * (X0 << SUBPIXEL_BITS) + r->e.b[k] * (Y0 << SUBPIXEL_BITS) + r->e.c[k];
        int64_t dx = r->e.a[k] * ((int64_t)(w - 1) << SUBPIXEL_BITS);
        int64_t dy = r->e.b[k] * ((int64_t)(h - 1) << SUBPIXEL_BITS);
        int64_t lo = corner + (dx < 0 ? dx : 0) + (dy < 0 ? dy : 0) + r->sample_lo[k];
        int64_t hi = corner + (dx > 0 ? dx : 0) + (dy > 0 ? dy : 0) + r->sample_hi[k];
        if (hi < 0) return 0;
        if (lo < 0) partial = 1;
        o[k] = lo >= 0 && hi > LANE_VALUE_MAX ? lo : 0;
    }
    return partial ? 2 : 1;
}

ALWAYS_INLINE i32x8 splat_i32(int32_t x) { return (i32x8){x, x, x, x, x, x, x, x}; }
ALWAYS_INLINE u32x8 splat_u32(uint32_t x) { return (u32x8){x, x, x, x, x, x, x, x}; }
ALWAYS_INLINE f64x4 splat_f64(double x) { return (f64x4){x, x, x, x}; }
ALWAYS_INLINE i32x4 low_half(i32x8 v) { return __builtin_shufflevector(v, v, 0, 1, 2, 3); }
ALWAYS_INLINE i32x4 high_half(i32x8 v) { return __builtin_shufflevector(v, v, 4, 5, 6, 7); }

/* Whether any lane of a mask (lanes 0 or -1) is set: SSE2's movemask on the
 * two halves, in both builds. */
ALWAYS_INLINE int any_lane(i32x8 m)
{
    return _mm_movemask_epi8((__m128i)(low_half(m) | high_half(m))) != 0;
}

ALWAYS_INLINE int64_t lane_sum(i32x8 v)
{
    i32x4 s = low_half(v) + high_half(v);
    return (int64_t)s[0] + s[1] + s[2] + s[3];
}

#endif
