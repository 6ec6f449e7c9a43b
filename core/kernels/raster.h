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

/* The lane layout of one frame's samples, made once per tile worker (free()
 * it); NULL when out of memory. */
typedef struct RasterLanes RasterLanes;
static RasterLanes *raster_lanes_new(const KernelFrame *f);

/* Screen triangle t into one tile's sample buffers, the build chosen at load
 * (choose_raster_build); every build writes the same buffers. */
static void rasterize_triangle(const KernelFrame *f, const RasterLanes *lanes, int32_t t, int tx0, int ty0, int tx1, int ty1,
                               float *depth, int32_t *ids, int32_t *coverage, int64_t *stats);
static void rasterize_triangle_scalar(const KernelFrame *f, int32_t t, int tx0, int ty0, int tx1, int ty1,
                                      float *depth, int32_t *ids, int32_t *coverage, int64_t *stats);

/* Once, when the module loads: TESSERA_RASTER=scalar forces the per-sample
 * path, TESSERA_SIMD=0 the block rasterizer's portable build; -1 (and
 * *why set) for an unknown TESSERA_RASTER. */
static int choose_raster_build(const char **why);
/* "scalar", "baseline" or "avx2". */
static const char *raster_build_name(void);

#endif
