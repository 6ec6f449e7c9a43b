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
 * - o_k for sample points p of the block's rectangle R (its pixels, corners
 * included, in fixed point), with o_k = 0 for an edge partial in the block and
 * o_k = the edge's smallest value over the block's samples when every sample
 * is inside it. Let span_k = |a_k| w + |b_k| h, w and h R's sides in fixed
 * point: every value of E_k + bias_k on R lies within span_k of any other.
 * A partial edge takes a negative and a non-negative value on R, an accepted
 * edge takes the value o_k there, so |v_k| <= span_k + 1 either way. Blocks
 * are at most 16 pixels a side (w, h <= 2^12) and the block path takes only
 * triangles with |a_k| + |b_k| <= 2^18 (edges under 1024 pixels a side), so
 * |v_k| <= 2^30 + 1 < 2^31. Lane arithmetic is modulo 2^32 (unsigned), so
 * any intermediate sum may wrap: a lane's final value is the true one.
 * Larger triangles take the scalar path, whose int64 bound is limits.h's.
 * The depth weights are w_k = (double)v_k + (double)(o_k - bias_k) = E_k(p):
 * both terms are integers below 2^53, so the sum is exact, as the scalar
 * path's (double)(e - bias) is. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <emmintrin.h>
#include "raster.h"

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

/* Boxes of at most this many pixels take the scalar path: its setup is
 * cheaper, and a box of a few pixels leaves most of 8 lanes empty (the 1M
 * sphere: 104 against 153 ms of raster CPU time at MSAA 4). */
#define SCALAR_BOX_PIXELS 16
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
    i32x8 id;
} LaneTriangle;

typedef struct {
    i32x8 tested, written;  /* lane counts, each lane -1 per sample */
} LaneCounts;

/* The block [X0, X0 + w) x [Y0, Y0 + h) (pixels): 0 rejected, 1 accepted,
 * 2 partial, and each edge's o_k (see the bound above). Exact int64. */
ALWAYS_INLINE int classify_block(const LaneTriangle *r, int64_t X0, int64_t Y0, int w, int h, int64_t o[3])
{
    int partial = 0;
    for (int k = 0; k < 3; k++) {
        int64_t corner = r->e.a[k] * (X0 << SUBPIXEL_BITS) + r->e.b[k] * (Y0 << SUBPIXEL_BITS) + r->e.c[k];
        int64_t dx = r->e.a[k] * ((int64_t)(w - 1) << SUBPIXEL_BITS);
        int64_t dy = r->e.b[k] * ((int64_t)(h - 1) << SUBPIXEL_BITS);
        int64_t lo = corner + (dx < 0 ? dx : 0) + (dy < 0 ? dy : 0) + r->sample_lo[k];
        int64_t hi = corner + (dx > 0 ? dx : 0) + (dy > 0 ? dy : 0) + r->sample_hi[k];
        if (hi < 0) return 0;
        if (lo >= 0) o[k] = lo;
        else { o[k] = 0; partial = 1; }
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

/* The depth keys of 8 lanes: the scalar path's expression, 4 doubles at a time. */
ALWAYS_INLINE f32x8 lane_keys(const LaneTriangle *r, const i32x8 v[3], const f64x4 base[3])
{
    f64x4 lo[3], hi[3];
    for (int k = 0; k < 3; k++) {
        lo[k] = __builtin_convertvector(low_half(v[k]), f64x4) + base[k];
        hi[k] = __builtin_convertvector(high_half(v[k]), f64x4) + base[k];
    }
    f32x4 a = __builtin_convertvector((lo[0] * r->d[0] + lo[1] * r->d[1] + lo[2] * r->d[2]) * r->inv_area2, f32x4);
    f32x4 b = __builtin_convertvector((hi[0] * r->d[0] + hi[1] * r->d[1] + hi[2] * r->d[2]) * r->inv_area2, f32x4);
    return __builtin_shufflevector(a, b, 0, 1, 2, 3, 4, 5, 6, 7);
}

/* Rows [y0, y1) of the block whose pixel columns start at X0 and span `w`
 * (a multiple of group_px), only pixels in [x0, x1) written. */
ALWAYS_INLINE void run_block_vectors(const RasterLanes *l, const LaneTriangle *r, int64_t X0, int w, int y0, int y1,
                                     int x0, int x1, const int64_t o[3], int partial, int tx0, int ty0,
                                     float *depth, int32_t *ids, int32_t *coverage, LaneCounts *n, const int vectors)
{
    f64x4 base[3];
    int64_t corner[3];
    for (int k = 0; k < 3; k++) {
        base[k] = splat_f64((double)(o[k] - r->e.bias[k]));
        corner[k] = r->e.a[k] * (X0 << SUBPIXEL_BITS) + r->e.b[k] * ((int64_t)y0 << SUBPIXEL_BITS) + r->e.c[k] - o[k];
    }
    const int groups = w >> l->group_shift, S = l->samples;
    const i32x8 left = splat_i32(x0), right = splat_i32(x1);
    for (int py = y0; py < y1; py++) {
        u32x8 row[2][3];
        for (int k = 0; k < 3; k++) {
            for (int h = 0; h < vectors; h++) row[h][k] = splat_u32((uint32_t)corner[k]) + r->offset[h][k];
            corner[k] += r->e.b[k] << SUBPIXEL_BITS;
        }
        int64_t at = ((int64_t)(py - ty0) * TILE_SIZE + (X0 - tx0)) * S;
        for (int g = 0; g < groups; g++) {
            i32x8 px = splat_i32((int32_t)X0 + g * l->group_px) + l->lane_px;
            i32x8 columns = (px >= left) & (px < right);
            for (int h = 0; h < vectors; h++, at += LANES) {
                i32x8 v[3] = {(i32x8)row[h][0], (i32x8)row[h][1], (i32x8)row[h][2]};
                for (int k = 0; k < 3; k++) row[h][k] += r->group_step[k];
                i32x8 inside = ((v[0] | v[1] | v[2]) >= splat_i32(0)) & columns;
                if (partial) n->tested += columns;
                if (!any_lane(inside)) continue;
                f32x8 key = lane_keys(r, v, base);
                f32x8 old;
                i32x8 old_id, cov;
                memcpy(&old, depth + at, sizeof old);
                memcpy(&old_id, ids + at, sizeof old_id);
                i32x8 nearer = (key > old) & inside;
                i32x8 new_depth = ((i32x8)key & nearer) | ((i32x8)old & ~nearer);
                i32x8 new_id = (r->id & nearer) | (old_id & ~nearer);
                memcpy(depth + at, &new_depth, sizeof new_depth);
                memcpy(ids + at, &new_id, sizeof new_id);
                n->written += nearer;
                if (coverage) {
                    memcpy(&cov, coverage + at, sizeof cov);
                    cov -= inside;
                    memcpy(coverage + at, &cov, sizeof cov);
                }
            }
        }
    }
}

/* run_block_vectors with the vectors per group a constant in each copy. */
ALWAYS_INLINE void run_block(const RasterLanes *l, const LaneTriangle *r, int64_t X0, int w, int y0, int y1,
                             int x0, int x1, const int64_t o[3], int partial, int tx0, int ty0,
                             float *depth, int32_t *ids, int32_t *coverage, LaneCounts *n)
{
    if (l->group_vectors == 1) run_block_vectors(l, r, X0, w, y0, y1, x0, x1, o, partial, tx0, ty0, depth, ids, coverage, n, 1);
    else run_block_vectors(l, r, X0, w, y0, y1, x0, x1, o, partial, tx0, ty0, depth, ids, coverage, n, 2);
}

ALWAYS_INLINE int64_t lane_sum(i32x8 v)
{
    i32x4 s = low_half(v) + high_half(v);
    return (int64_t)s[0] + s[1] + s[2] + s[3];
}

ALWAYS_INLINE void rasterize_triangle_blocks_body(const KernelFrame *f, const RasterLanes *l, int32_t t,
                                                  int tx0, int ty0, int tx1, int ty1,
                                                  float *depth, int32_t *ids, int32_t *coverage, int64_t *stats)
{
    const int32_t *xy = f->tri.xy + 6 * (int64_t)t;
    const int32_t *bb = f->tri.bbox + 4 * (int64_t)t;
    const float *dz = f->tri.depth + 3 * (int64_t)t;
    int x0 = bb[0] > tx0 ? bb[0] : tx0, x1 = bb[2] < tx1 ? bb[2] : tx1;
    int y0 = bb[1] > ty0 ? bb[1] : ty0, y1 = bb[3] < ty1 ? bb[3] : ty1;
    if (x0 >= x1 || y0 >= y1) return;

    LaneTriangle r;
    edge_setup(xy, &r.e);
    for (int k = 0; k < 3; k++) {
        int64_t a = r.e.a[k] < 0 ? -r.e.a[k] : r.e.a[k], b = r.e.b[k] < 0 ? -r.e.b[k] : r.e.b[k];
        if (a + b > LANE_EDGE_MAX) {
            rasterize_triangle_scalar(f, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
            return;
        }
    }
    const int S = l->samples, gp = l->group_px;
    const int32_t *sxy = f->sample_xy;
    for (int k = 0; k < 3; k++) {
        /* |a_k|, |b_k| <= 2^18 and sample offsets <= 2^8: these fit 32 bits */
        const int32_t a = (int32_t)r.e.a[k], b = (int32_t)r.e.b[k], bias = (int32_t)r.e.bias[k];
        int32_t lo = a * sxy[0] + b * sxy[1], hi = lo;
        for (int s = 1; s < S; s++) {
            int32_t v = a * sxy[2 * s] + b * sxy[2 * s + 1];
            lo = v < lo ? v : lo;
            hi = v > hi ? v : hi;
        }
        r.sample_lo[k] = lo + bias;
        r.sample_hi[k] = hi + bias;
        for (int h = 0; h < l->group_vectors; h++)
            r.offset[h][k] = (u32x8)(splat_i32(a) * l->lane_x[h] + splat_i32(b) * l->lane_y[h] + splat_i32(bias));
        r.group_step[k] = splat_u32((uint32_t)(a * (gp << SUBPIXEL_BITS)));
        r.d[k] = splat_f64(dz[k]);
    }
    r.inv_area2 = splat_f64(r.e.inv_area2);
    r.id = splat_i32(t);

    LaneCounts n = {splat_i32(0), splat_i32(0)};
    int64_t o[3];
    /* columns of whole groups, counted from the tile buffer's first column */
    const int gx0 = tx0 + ((x0 - tx0) & -gp);
    const int gx1 = tx0 + ((x1 - tx0 + gp - 1) & -gp);
    if (gx1 - gx0 <= COARSE_BLOCK && y1 - y0 <= COARSE_BLOCK) {
        /* a small box is one block: most triangles of a dense mesh */
        int c = classify_block(&r, gx0, y0, gx1 - gx0, y1 - y0, o);
        if (c) run_block(l, &r, gx0, gx1 - gx0, y0, y1, x0, x1, o, c == 2, tx0, ty0, depth, ids, coverage, &n);
    } else {
        const int fw = l->fine_w;
        for (int cy = ty0 + ((y0 - ty0) & -COARSE_BLOCK); cy < y1; cy += COARSE_BLOCK)
            for (int cx = tx0 + ((x0 - tx0) & -COARSE_BLOCK); cx < x1; cx += COARSE_BLOCK) {
                int rows0 = cy > y0 ? cy : y0, rows1 = cy + COARSE_BLOCK < y1 ? cy + COARSE_BLOCK : y1;
                int c = classify_block(&r, cx, cy, COARSE_BLOCK, COARSE_BLOCK, o);
                if (c == 1)
                    run_block(l, &r, cx, COARSE_BLOCK, rows0, rows1, x0, x1, o, 0, tx0, ty0, depth, ids, coverage, &n);
                if (c != 2) continue;
                for (int fy = cy; fy < rows1; fy += FINE_BLOCK_H) {
                    if (fy + FINE_BLOCK_H <= rows0) continue;
                    int f0 = fy > rows0 ? fy : rows0, f1 = fy + FINE_BLOCK_H < rows1 ? fy + FINE_BLOCK_H : rows1;
                    for (int fx = cx; fx < cx + COARSE_BLOCK && fx < x1; fx += fw) {
                        if (fx + fw <= x0) continue;
                        int fc = classify_block(&r, fx, fy, fw, FINE_BLOCK_H, o);
                        if (fc) run_block(l, &r, fx, fw, f0, f1, x0, x1, o, fc == 2, tx0, ty0, depth, ids, coverage, &n);
                    }
                }
            }
    }
    stats[S_SAMPLES_TESTED] -= lane_sum(n.tested);
    stats[S_SAMPLES_WRITTEN] -= lane_sum(n.written);
}

/* The same body for AVX2 (8 int32 / 4 double lanes an instruction; no FMA,
 * so nothing can be contracted) and for the x86-64 baseline (SSE2 halves). */
__attribute__((target("avx2"), optimize("fp-contract=off")))
static void rasterize_triangle_avx2(const KernelFrame *f, const RasterLanes *l, int32_t t, int tx0, int ty0, int tx1, int ty1,
                                    float *depth, int32_t *ids, int32_t *coverage, int64_t *stats)
{
    rasterize_triangle_blocks_body(f, l, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
}

__attribute__((optimize("fp-contract=off")))
static void rasterize_triangle_baseline(const KernelFrame *f, const RasterLanes *l, int32_t t, int tx0, int ty0, int tx1, int ty1,
                                        float *depth, int32_t *ids, int32_t *coverage, int64_t *stats)
{
    rasterize_triangle_blocks_body(f, l, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
}

enum { RASTER_SCALAR, RASTER_BASELINE, RASTER_AVX2 };
static int raster_build = RASTER_BASELINE;

static int choose_raster_build(const char **why)
{
    const char *mode = getenv("TESSERA_RASTER"), *simd = getenv("TESSERA_SIMD");
    if (mode && mode[0] && strcmp(mode, "scalar") != 0 && strcmp(mode, "blocks") != 0) {
        *why = "TESSERA_RASTER must be 'scalar' (the per-sample path) or 'blocks' (the default)";
        return -1;
    }
    __builtin_cpu_init();
    if (mode && strcmp(mode, "scalar") == 0) raster_build = RASTER_SCALAR;
    else if (!(simd && simd[0] == '0') && __builtin_cpu_supports("avx2")) raster_build = RASTER_AVX2;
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
