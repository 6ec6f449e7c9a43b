/* The entry points of the stages compiled once per build: build.c, through
 * build_avx2.c (AVX2, with FMA where the stage's results allow it) and
 * build_baseline.c (the x86-64 baseline). Each build is a translation unit of
 * its own, so the three (module.c and the two builds) compile in parallel;
 * nothing that was inlined across them before is split (each build's stages
 * call only their own build and the per-sample paths of raster.c and
 * texture.c, which each build compiles too). dispatch.c calls the build the
 * CPU allows. In a build's translation unit TESSERA_BUILD is defined, and the
 * headers leave out the declarations only module.c's translation unit defines.
 * Arguments are pointers only: the two builds pass 32-byte vectors differently. */
#ifndef TESSERA_BUILDS_H
#define TESSERA_BUILDS_H

#include <stdint.h>
#include "kernel_frame.h"
#include "raster.h"
#include "shade.h"
#include "shade_lanes.h"

#define TESSERA_BUILD_ENTRIES(build) \
    /* raster_lanes.h: triangle t into one tile's sample buffers, in blocks */ \
    void rasterize_blocks_##build(const KernelFrame *f, const RasterLanes *l, int32_t t, int tx0, int ty0, int tx1, \
                                  int ty1, float *depth, int32_t *ids, int32_t *coverage, int64_t *stats); \
    /* shade.c: the batch's light sums */ \
    void light_terms_batch_##build(const KernelFrame *f, LightBatch *lb); \
    /* shade_lanes.c: the queue in lanes, in one of the TESSERA_LANE_VARIANTS */ \
    void shade_lane_queue_##build(const KernelFrame *f, int variant, const LaneTriangle *cache, LaneQueue *q);

#pragma GCC visibility push(hidden)   /* shared by the module's translation units, not exported */
TESSERA_BUILD_ENTRIES(avx2)
TESSERA_BUILD_ENTRIES(baseline)
#pragma GCC visibility pop

#endif
