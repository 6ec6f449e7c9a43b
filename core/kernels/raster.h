/* Rasterization and the depth test (raster.c: the exact per-sample path and
 * the edge setup; raster_blocks.c: the block rasterizer and the dispatch). */
#ifndef TESSERA_RASTER_H
#define TESSERA_RASTER_H

#include <stdint.h>
#include "kernel_frame.h"

typedef struct {
    int64_t a[3], b[3];     /* E_k(p) = a_k * px + b_k * py + c_k, px/py fixed point */
    int64_t c[3];
    int64_t bias[3];        /* 0 for top-left edges, -1 otherwise: E + bias >= 0 is inside */
    double inv_area2;
} EdgeSetup;

static void edge_setup(const int32_t *xy, EdgeSetup *e);

/* The block rasterizer's lanes (raster_blocks.h), passed by value only
 * between inlined functions (no ABI boundary) */
#pragma GCC diagnostic ignored "-Wpsabi"
typedef int32_t i32x8 __attribute__((vector_size(32)));
typedef uint32_t u32x8 __attribute__((vector_size(32)));
typedef int32_t i32x4 __attribute__((vector_size(16)));
typedef double f64x4 __attribute__((vector_size(32)));
typedef float f32x4 __attribute__((vector_size(16)));
typedef float f32x8 __attribute__((vector_size(32)));

/* The coverage test and the depth plane, one source for the per-sample path
 * (raster.c: one sample, int64 and double) and the block rasterizer's lanes
 * (raster_lanes.h: 8 samples in int32, their weights 4 at a time in double).
 * A sample is inside when every edge value E_k + bias_k is >= 0 (the top-left
 * rule is in the bias); its depth key is (float)((w0 d0 + w1 d1 + w2 d2) /
 * (2 area)) for the weights w_k = E_k, exact integers in double, summed in
 * this order without contraction so that both paths give the same bits. */
#define RASTER_INLINE static inline __attribute__((always_inline))
#define EDGES_INSIDE(T, M, function) RASTER_INLINE M function(T e0, T e1, T e2) { return (e0 | e1 | e2) >= 0; }
EDGES_INSIDE(int64_t, int, edges_inside_int64) EDGES_INSIDE(i32x8, i32x8, edges_inside_i32x8)
#undef EDGES_INSIDE
#define edges_inside(e0, e1, e2) _Generic((e0), i32x8: edges_inside_i32x8, default: edges_inside_int64)(e0, e1, e2)
#define DEPTH_PLANE(T, function) \
    RASTER_INLINE T function(const T w[3], const T d[3], T inv_area2) \
    { \
        return (w[0] * d[0] + w[1] * d[1] + w[2] * d[2]) * inv_area2; \
    }
DEPTH_PLANE(double, depth_plane_double) DEPTH_PLANE(f64x4, depth_plane_f64x4)
#undef DEPTH_PLANE
#define depth_plane(w, d, inv_area2) \
    _Generic((inv_area2), f64x4: depth_plane_f64x4, default: depth_plane_double)(w, d, inv_area2)

/* The lane layout of one frame's samples (raster_blocks.h). */
typedef struct RasterLanes RasterLanes;

/* Screen triangle t into one tile's sample buffers one sample at a time: the
 * per-sample path (raster.c). */
static void rasterize_triangle_scalar(const KernelFrame *f, int32_t t, int tx0, int ty0, int tx1, int ty1,
                                      float *depth, int32_t *ids, int32_t *coverage, int64_t *stats);

#ifndef TESSERA_BUILD   /* raster_blocks.c and dispatch.c: module.c's translation unit only */
/* The lane layout for this frame, made once per tile worker (free() it);
 * NULL when out of memory. */
static RasterLanes *raster_lanes_new(const KernelFrame *f);

/* Screen triangle t into one tile's sample buffers, the build chosen at load
 * (choose_raster_build); every build writes the same buffers. */
static void rasterize_triangle(const KernelFrame *f, const RasterLanes *lanes, int32_t t, int tx0, int ty0, int tx1, int ty1,
                               float *depth, int32_t *ids, int32_t *coverage, int64_t *stats);

/* Once, when the module loads: TESSERA_RASTER=scalar forces the per-sample
 * path, TESSERA_SIMD=0 the block rasterizer's portable build; -1 (and
 * *why set) for an unknown TESSERA_RASTER. */
static int choose_raster_build(const char **why);
/* "scalar", "baseline" or "avx2". */
static const char *raster_build_name(void);
#endif

#endif
