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
#include "raster.h"

typedef int32_t i32x8 __attribute__((vector_size(32)));
typedef uint32_t u32x8 __attribute__((vector_size(32)));
typedef int32_t i32x4 __attribute__((vector_size(16)));
typedef uint64_t u64x4 __attribute__((vector_size(32)));
typedef double f64x4 __attribute__((vector_size(32)));
typedef float f32x4 __attribute__((vector_size(16)));
typedef float f32x8 __attribute__((vector_size(32)));

#define LANES 8
#define COARSE_BLOCK 16
#define FINE_BLOCK_H 4
#define LANE_EDGE_MAX (1 << 18)     /* |a_k| + |b_k| above this: the scalar path (see the bound above) */

/* One triangle's setup for the lanes. */
typedef struct {
    EdgeSetup e;
    int samples, group_px, group_vectors, fine_w;   /* a group: the pixels 1 (or 2) vectors hold */
    int64_t sample_lo[3], sample_hi[3];   /* extremes of a_k sx + b_k sy + bias_k over the samples */
    u32x8 offset[2][3];     /* lane j of vector h of a group: E_k + bias_k at its sample - E_k at the group's corner */
    u32x8 group_step[3];    /* a_k * group_px * ONE */
    i32x8 lane_px;          /* each lane's pixel within its group */
    f64x4 d[3], inv_area2;
    i32x8 id;
} LaneTriangle;

typedef struct {
    i32x8 tested, written;  /* lane counts, each lane -1 per sample */
} LaneCounts;

/* The block [X0, X0 + w) x [Y0, Y0 + h) (pixels): 0 rejected, 1 accepted,
 * 2 partial, and each edge's o_k (see the bound above). Exact int64. */
static inline __attribute__((always_inline)) int classify_block(const LaneTriangle *r, int64_t X0, int64_t Y0,
                                                                int w, int h, int64_t o[3])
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

static inline __attribute__((always_inline)) i32x8 splat_i32(int32_t x) { return (i32x8){x, x, x, x, x, x, x, x}; }
static inline __attribute__((always_inline)) u32x8 splat_u32(uint32_t x) { return (u32x8){x, x, x, x, x, x, x, x}; }
static inline __attribute__((always_inline)) f64x4 splat_f64(double x) { return (f64x4){x, x, x, x}; }

/* The depth keys of 8 lanes: the scalar path's expression, 4 doubles at a time. */
static inline __attribute__((always_inline)) f32x8 lane_keys(const LaneTriangle *r, const i32x8 v[3], const f64x4 base[3])
{
    f32x4 half[2];
    for (int h = 0; h < 2; h++) {
        f64x4 w[3];
        for (int k = 0; k < 3; k++) {
            i32x4 q = h ? __builtin_shufflevector(v[k], v[k], 4, 5, 6, 7) : __builtin_shufflevector(v[k], v[k], 0, 1, 2, 3);
            w[k] = __builtin_convertvector(q, f64x4) + base[k];
        }
        half[h] = __builtin_convertvector((w[0] * r->d[0] + w[1] * r->d[1] + w[2] * r->d[2]) * r->inv_area2, f32x4);
    }
    return __builtin_shufflevector(half[0], half[1], 0, 1, 2, 3, 4, 5, 6, 7);
}

/* Rows [y0, y1) of the block whose pixel columns start at X0 and span `w`
 * (a multiple of group_px), only pixels in [x0, x1) written. */
static inline __attribute__((always_inline)) void run_block(
    const LaneTriangle *r, int64_t X0, int w, int y0, int y1, int x0, int x1, const int64_t o[3], int partial,
    int tx0, int ty0, float *depth, int32_t *ids, int32_t *coverage, LaneCounts *n)
{
    f64x4 base[3];
    for (int k = 0; k < 3; k++) base[k] = splat_f64((double)(o[k] - r->e.bias[k]));
    const int groups = w / r->group_px, S = r->samples;
    for (int py = y0; py < y1; py++) {
        u32x8 row[2][3];
        for (int k = 0; k < 3; k++) {
            int64_t corner = r->e.a[k] * (X0 << SUBPIXEL_BITS) + r->e.b[k] * ((int64_t)py << SUBPIXEL_BITS)
                             + r->e.c[k] - o[k];
            for (int h = 0; h < r->group_vectors; h++) row[h][k] = splat_u32((uint32_t)corner) + r->offset[h][k];
        }
        int64_t at = ((int64_t)(py - ty0) * TILE_SIZE + (X0 - tx0)) * S;
        for (int g = 0; g < groups; g++) {
            i32x8 px = splat_i32((int32_t)X0 + g * r->group_px) + r->lane_px;
            i32x8 columns = (px >= splat_i32(x0)) & (px < splat_i32(x1));
            for (int h = 0; h < r->group_vectors; h++, at += LANES) {
                i32x8 v[3] = {(i32x8)row[h][0], (i32x8)row[h][1], (i32x8)row[h][2]};
                for (int k = 0; k < 3; k++) row[h][k] += r->group_step[k];
                i32x8 inside = ((v[0] | v[1] | v[2]) >= splat_i32(0)) & columns;
                if (partial) n->tested += columns;
                u64x4 any = (u64x4)inside;
                if (!(any[0] | any[1] | any[2] | any[3])) continue;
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

static inline __attribute__((always_inline)) int64_t lane_sum(i32x8 v)
{
    int64_t s = 0;
    for (int i = 0; i < LANES; i++) s += v[i];
    return s;
}

static inline __attribute__((always_inline)) void rasterize_triangle_blocks_body(
    const KernelFrame *f, int32_t t, int tx0, int ty0, int tx1, int ty1,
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
    const int S = f->ip[P_SAMPLES];
    r.samples = S;
    r.group_px = S <= LANES ? LANES / S : 1;
    r.group_vectors = S <= LANES ? 1 : S / LANES;
    r.fine_w = r.group_px > 4 ? r.group_px : 4;
    const int32_t *sxy = f->sample_xy;
    for (int k = 0; k < 3; k++) {
        int64_t lo = INT64_MAX, hi = INT64_MIN;
        for (int s = 0; s < S; s++) {
            int64_t v = r.e.a[k] * sxy[2 * s] + r.e.b[k] * sxy[2 * s + 1] + r.e.bias[k];
            lo = v < lo ? v : lo;
            hi = v > hi ? v : hi;
        }
        r.sample_lo[k] = lo;
        r.sample_hi[k] = hi;
        for (int h = 0; h < r.group_vectors; h++)
            for (int j = 0; j < LANES; j++) {
                int lane = h * LANES + j, pixel = lane / S, s = lane % S;
                int64_t v = r.e.a[k] * ((int64_t)(pixel << SUBPIXEL_BITS) + sxy[2 * s]) + r.e.b[k] * sxy[2 * s + 1]
                            + r.e.bias[k];
                r.offset[h][k][j] = (uint32_t)v;
            }
        r.group_step[k] = splat_u32((uint32_t)(r.e.a[k] * ((int64_t)r.group_px << SUBPIXEL_BITS)));
    }
    for (int j = 0; j < LANES; j++) r.lane_px[j] = S <= LANES ? j / S : 0;
    for (int k = 0; k < 3; k++) r.d[k] = splat_f64(dz[k]);
    r.inv_area2 = splat_f64(r.e.inv_area2);
    r.id = splat_i32(t);

    LaneCounts n = {splat_i32(0), splat_i32(0)};
    int64_t o[3];
    /* columns of whole groups, counted from the tile buffer's first column */
    const int gx0 = tx0 + (x0 - tx0) / r.group_px * r.group_px;
    const int gx1 = tx0 + (x1 - tx0 + r.group_px - 1) / r.group_px * r.group_px;
    if (gx1 - gx0 <= COARSE_BLOCK && y1 - y0 <= COARSE_BLOCK) {
        /* a small box is one block: most triangles of a dense mesh */
        int c = classify_block(&r, gx0, y0, gx1 - gx0, y1 - y0, o);
        if (c) run_block(&r, gx0, gx1 - gx0, y0, y1, x0, x1, o, c == 2, tx0, ty0, depth, ids, coverage, &n);
    } else {
        const int fw = r.fine_w;
        for (int cy = ty0 + (y0 - ty0) / COARSE_BLOCK * COARSE_BLOCK; cy < y1; cy += COARSE_BLOCK)
            for (int cx = tx0 + (x0 - tx0) / COARSE_BLOCK * COARSE_BLOCK; cx < x1; cx += COARSE_BLOCK) {
                int rows0 = cy > y0 ? cy : y0, rows1 = cy + COARSE_BLOCK < y1 ? cy + COARSE_BLOCK : y1;
                int c = classify_block(&r, cx, cy, COARSE_BLOCK, COARSE_BLOCK, o);
                if (c == 1) run_block(&r, cx, COARSE_BLOCK, rows0, rows1, x0, x1, o, 0, tx0, ty0, depth, ids, coverage, &n);
                if (c != 2) continue;
                for (int fy = cy; fy < rows1; fy += FINE_BLOCK_H) {
                    if (fy + FINE_BLOCK_H <= rows0) continue;
                    int f0 = fy > rows0 ? fy : rows0, f1 = fy + FINE_BLOCK_H < rows1 ? fy + FINE_BLOCK_H : rows1;
                    for (int fx = cx; fx < cx + COARSE_BLOCK && fx < x1; fx += fw) {
                        if (fx + fw <= x0) continue;
                        int fc = classify_block(&r, fx, fy, fw, FINE_BLOCK_H, o);
                        if (fc) run_block(&r, fx, fw, f0, f1, x0, x1, o, fc == 2, tx0, ty0, depth, ids, coverage, &n);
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
static void rasterize_triangle_avx2(const KernelFrame *f, int32_t t, int tx0, int ty0, int tx1, int ty1,
                                    float *depth, int32_t *ids, int32_t *coverage, int64_t *stats)
{
    rasterize_triangle_blocks_body(f, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
}

__attribute__((optimize("fp-contract=off")))
static void rasterize_triangle_baseline(const KernelFrame *f, int32_t t, int tx0, int ty0, int tx1, int ty1,
                                        float *depth, int32_t *ids, int32_t *coverage, int64_t *stats)
{
    rasterize_triangle_blocks_body(f, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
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

static void rasterize_triangle(const KernelFrame *f, int32_t t, int tx0, int ty0, int tx1, int ty1,
                               float *depth, int32_t *ids, int32_t *coverage, int64_t *stats)
{
    if (raster_build == RASTER_AVX2) rasterize_triangle_avx2(f, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
    else if (raster_build == RASTER_BASELINE)
        rasterize_triangle_baseline(f, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
    else rasterize_triangle_scalar(f, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
}
