/* Rasterization and the depth test (raster.c). */
#ifndef TESSERA_RASTER_H
#define TESSERA_RASTER_H

#include <stdint.h>
#include "kernel_frame.h"

/* Screen triangle t into one tile's sample buffers (see raster.c). */
static void rasterize_triangle(const KernelFrame *f, int32_t t, int tx0, int ty0, int tx1, int ty1,
                               float *depth, int32_t *ids, int32_t *coverage, int64_t *stats);

#endif
