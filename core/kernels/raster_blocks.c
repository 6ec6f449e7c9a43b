/* The block rasterizer: the scalar path's coverage and depth keys (raster.c),
 * eight samples an instruction.
 *
 * Inside a tile, a triangle's box is cut into 16 x 16-pixel blocks aligned to
 * the tile, and a partly covered block into fine blocks (8 x 4 pixels at one
 * sample, 4 x 4 otherwise), as llvmpipe's lp_rast_tri and Intel's Masked
 * Occlusion Culling do. Each block is classified exactly, in int64, from the
 * extremes of E_k + bias_k over its samples (E is affine, so they are at the
 * corners plus the extreme sample offsets): rejected when some edge's largest
 * value is negative, accepted when every edge's smallest is >= 0, partial
 * otherwise. Accepted and partial blocks are then evaluated sample by sample
 * in 32-bit lanes: eight consecutive samples of the tile buffer (8 / S pixels
 * of a row, or half a pixel at 16 samples), the same inside test (E + bias
 * >= 0, so the same top-left rule and watertightness) and the same depth key,
 * (float)((w0 d0 + w1 d1 + w2 d2) / (2 area)) in double, the same operations
 * in the same order with no contraction, so the buffers are bit-identical to
 * the scalar path's. Within one triangle every sample is written at most once,
 * so the order in which lanes are visited cannot change a result; triangles
 * still arrive in bin order, and the strict '>' keeps the earlier on a tie.
 *
 * Why 32-bit lanes cannot overflow. A block's lanes hold v_k = E_k(p) + bias_k
 * - o_k for samples p of the block only (lanes of pixels outside the box are
 * computed, then masked, but are still the block's samples), so v_k lies in
 * [lo_k - o_k, hi_k - o_k], lo_k and hi_k the extremes classify_block finds.
 * Those differ by at most span_k = (|a_k| + |b_k|) 2^8 16: a block is at most
 * 16 pixels a side and a sample lies within its pixel. The block path takes
 * only triangles with |a_k| + |b_k| <= 2^18 (edges under 1024 pixels a side),
 * so span_k <= 2^30. o_k = 0 when the edge is partial in the block (lo_k < 0
 * <= hi_k, so |v_k| <= span_k) or when hi_k <= 2^30; otherwise (every sample
 * inside the edge, far from it) o_k = lo_k and v_k is in [0, span_k]. Either
 * way |v_k| <= 2^30, and v_k - bias_k (bias_k is 0 or -1) fits too. Lane
 * arithmetic is modulo 2^32 (unsigned), so an intermediate sum may wrap: a
 * lane's final value is the true one. Larger triangles take the scalar path,
 * whose int64 bound is limits.h's.
 * The depth weights are w_k = (double)(v_k - bias_k) when every o_k is 0 and
 * (double)v_k + (double)(o_k - bias_k) otherwise, both equal to E_k(p): the
 * terms are integers below 2^53, so the sum is exact, as the scalar
 * path's (double)(e - bias) is. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <immintrin.h>
#include "raster.h"
#include "dispatch.h"

/* 32-byte vectors in the baseline build are passed only between inlined functions */
#pragma GCC diagnostic ignored "-Wpsabi"

typedef int32_t i32x8 __attribute__((vector_size(32)));
typedef uint32_t u32x8 __attribute__((vector_size(32)));
typedef int32_t i32x4 __attribute__((vector_size(16)));
typedef double f64x4 __attribute__((vector_size(32)));
typedef float f32x4 __attribute__((vector_size(16)));
typedef float f32x8 __attribute__((vector_size(32)));

#define LANES 8
#define COARSE_BLOCK 16
#define FINE_BLOCK_H 4
#define LANE_EDGE_MAX (1 << 18)     /* |a_k| + |b_k| above this: the scalar path (see the bound above) */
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

static RasterLanes *raster_lanes_new(const KernelFrame *f)
{
    RasterLanes *l = aligned_alloc(32, (sizeof(RasterLanes) + 31) / 32 * 32);
    if (!l) return NULL;
    const int S = f->ip[P_SAMPLES];
    l->samples = S;
    l->group_px = S <= LANES ? LANES / S : 1;
    l->group_shift = __builtin_ctz((unsigned)l->group_px);
    l->group_vectors = S <= LANES ? 1 : S / LANES;
    l->fine_w = l->group_px > 4 ? l->group_px : 4;
    for (int h = 0; h < 2; h++)
        for (int j = 0; j < LANES; j++) {
            int lane = h * LANES + j, s = lane % S, pixel = S <= LANES ? lane / S : 0;
            l->lane_x[h][j] = (pixel << SUBPIXEL_BITS) + f->sample_xy[2 * s];
            l->lane_y[h][j] = f->sample_xy[2 * s + 1];
            if (h == 0) l->lane_px[j] = pixel;
        }
    return l;
}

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
 * 2 partial, and each edge's o_k (see the bound above). Exact int64. */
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

/* The lane loops for AVX2 (8 int32 / 4 double lanes an instruction; no FMA,
 * so nothing can be contracted) ... */
#define LANES_NAME(name) name##_avx2
#define LANES_INLINE static inline __attribute__((always_inline, target("avx2")))
#define LANES_TO_F64(q) ((f64x4)_mm256_cvtepi32_pd((__m128i)(q)))
#define LANES_SPLAT_I32(x) ((i32x8)_mm256_set1_epi32(x))
#define LANES_SPLAT_U32(x) ((u32x8)_mm256_set1_epi32((int32_t)(x)))
#define LANES_SELECT(m, a, b) ((i32x8)_mm256_blendv_epi8((__m256i)(b), (__m256i)(a), (__m256i)(m)))
#include "raster_lanes.h"
#undef LANES_NAME
#undef LANES_INLINE
#undef LANES_TO_F64
#undef LANES_SPLAT_I32
#undef LANES_SPLAT_U32
#undef LANES_SELECT

/* ... and for the x86-64 baseline (each 8-lane operation in two SSE2 halves). */
#define LANES_NAME(name) name##_baseline
#define LANES_INLINE static inline __attribute__((always_inline))
#define LANES_TO_F64(q) __builtin_convertvector((q), f64x4)
#define LANES_SPLAT_I32(x) splat_i32(x)
#define LANES_SPLAT_U32(x) splat_u32(x)
#define LANES_SELECT(m, a, b) (((a) & (m)) | ((b) & ~(m)))
#include "raster_lanes.h"

/* The two builds' entry points. */
__attribute__((target("avx2"), optimize("fp-contract=off")))
static void rasterize_triangle_avx2(const KernelFrame *f, const RasterLanes *l, int32_t t, int tx0, int ty0, int tx1, int ty1,
                                    float *depth, int32_t *ids, int32_t *coverage, int64_t *stats)
{
    rasterize_triangle_blocks_body_avx2(f, l, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
}

__attribute__((optimize("fp-contract=off")))
static void rasterize_triangle_baseline(const KernelFrame *f, const RasterLanes *l, int32_t t, int tx0, int ty0, int tx1, int ty1,
                                        float *depth, int32_t *ids, int32_t *coverage, int64_t *stats)
{
    rasterize_triangle_blocks_body_baseline(f, l, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
}

enum { RASTER_SCALAR, RASTER_BASELINE, RASTER_AVX2 };
static int raster_build = RASTER_BASELINE;

static int choose_raster_build(const char **why)
{
    const char *mode = getenv("TESSERA_RASTER");
    if (mode && mode[0] && strcmp(mode, "scalar") != 0 && strcmp(mode, "blocks") != 0) {
        *why = "TESSERA_RASTER must be 'scalar' (the per-sample path) or 'blocks' (the default)";
        return -1;
    }
    if (mode && strcmp(mode, "scalar") == 0) raster_build = RASTER_SCALAR;
    else if (avx2_build_allowed(0)) raster_build = RASTER_AVX2;
    else raster_build = RASTER_BASELINE;
    return 0;
}

static const char *raster_build_name(void)
{
    return raster_build == RASTER_SCALAR ? "scalar" : raster_build == RASTER_AVX2 ? "avx2" : "baseline";
}

static void rasterize_triangle(const KernelFrame *f, const RasterLanes *l, int32_t t, int tx0, int ty0, int tx1, int ty1,
                               float *depth, int32_t *ids, int32_t *coverage, int64_t *stats)
{
    /* tiny boxes straight to the scalar path, which inlines here */
    const int32_t *bb = f->tri.bbox + 4 * (int64_t)t;
    int x0 = bb[0] > tx0 ? bb[0] : tx0, x1 = bb[2] < tx1 ? bb[2] : tx1;
    int y0 = bb[1] > ty0 ? bb[1] : ty0, y1 = bb[3] < ty1 ? bb[3] : ty1;
    if (raster_build == RASTER_SCALAR || (int64_t)(x1 - x0) * (y1 - y0) <= SCALAR_BOX_PIXELS)
        rasterize_triangle_scalar(f, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
    else if (raster_build == RASTER_AVX2) rasterize_triangle_avx2(f, l, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
    else rasterize_triangle_baseline(f, l, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
}
