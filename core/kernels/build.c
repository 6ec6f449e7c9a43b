/* One build of the stages whose hot loops run in vectors: the block
 * rasterizer's lane loops (raster_lanes.h), the general path's batched
 * lighting (shade.c), texture sampling in lanes (texture_lanes.c) and the
 * lane shading variants (shade_lanes.c). Compiled once per build, as its own
 * translation unit (build_avx2.c, build_baseline.c: they define BUILD_NAME,
 * the target attributes BUILD_RASTER, BUILD_FMA and BUILD_LIGHTING, and
 * raster_lanes.h's LANES_* operations); builds.h declares the entry points.
 * The formulas are written once, in the included files; only their target
 * differs between the builds. */
#define PY_SSIZE_T_CLEAN
#include <stdint.h>
#include <string.h>
#include "limits.h"
#include "records.h"
#include "kernel_frame.h"
#include "builds.h"
#include "raster.c"
#include "raster_blocks.h"
#include "texture.c"
#include "shade.c"
#include "texture_lanes.c"
#include "shade_lanes.c"

/* ---- the rasterizer ---------------------------------------------------- */

#define LANES_NAME BUILD_NAME
#define LANES_INLINE static inline __attribute__((always_inline)) BUILD_RASTER
#include "raster_lanes.h"

BUILD_RASTER __attribute__((optimize("fp-contract=off")))
void BUILD_NAME(rasterize_blocks)(const KernelFrame *f, const RasterLanes *l, int32_t t, int tx0, int ty0, int tx1,
                                  int ty1, float *depth, int32_t *ids, int32_t *coverage, int64_t *stats)
{
    BUILD_NAME(rasterize_triangle_blocks_body)(f, l, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
}

/* ---- the general path's lighting ---------------------------------------- */

BUILD_LIGHTING void BUILD_NAME(light_terms_batch)(const KernelFrame *f, LightBatch *lb)
{
    light_terms_batch_body(f, lb);
}

/* ---- texture sampling in lanes ------------------------------------------ */

/* The sampler is its own function, not inlined into each shading variant:
 * the variants' code (and what the compiler makes of it) stays as it is
 * without texturing. One function per wrap and filter mode (each mode a
 * constant in its copy): as one function of all sixteen, the compiler's
 * redundancy elimination took most of the build's compile time (45 s of the
 * baseline build's 70, against 12 s for the sixteen). Vectors pass by
 * address, as between the translation units. */
#define SAMPLER(wrap, filter) \
    BUILD_FMA __attribute__((noinline)) static void BUILD_NAME(sample_##wrap##_##filter)( \
        const Textures *tx, int texture, const f8 *u, const f8 *v, const f8 *duv, float lod_bias, unsigned active, \
        f8 *rgb) \
    { \
        sample_lanes(tx, texture, FILTER_##filter, WRAP_##wrap, *u, *v, duv, lod_bias, active, rgb); \
    }
#define SAMPLERS(wrap) SAMPLER(wrap, NEAREST) SAMPLER(wrap, BILINEAR) SAMPLER(wrap, TRILINEAR) SAMPLER(wrap, ANISOTROPIC)
SAMPLERS(REPEAT) SAMPLERS(EXTEND) SAMPLERS(MIRROR) SAMPLERS(CLIP)
#undef SAMPLERS
#undef SAMPLER

#define SAMPLE(wrap, filter) BUILD_NAME(sample_##wrap##_##filter)(tx, texture, &u, &v, duv, lod_bias, active, rgb)
#define SAMPLE_FILTERS(wrap) \
    switch (filter) { \
    case FILTER_NEAREST: SAMPLE(wrap, NEAREST); break; \
    case FILTER_BILINEAR: SAMPLE(wrap, BILINEAR); break; \
    case FILTER_ANISOTROPIC: SAMPLE(wrap, ANISOTROPIC); break; \
    default: SAMPLE(wrap, TRILINEAR); break; \
    }

/* shade_lanes.c's sampler: this build's */
LANE_INLINE void sample_texture_lanes(const Textures *tx, int texture, int filter, int wrap, f8 u, f8 v,
                                      const f8 duv[4], float lod_bias, unsigned active, f8 rgb[3])
{
    switch (wrap) {
    case WRAP_REPEAT: SAMPLE_FILTERS(REPEAT); break;
    case WRAP_EXTEND: SAMPLE_FILTERS(EXTEND); break;
    case WRAP_MIRROR: SAMPLE_FILTERS(MIRROR); break;
    default: SAMPLE_FILTERS(CLIP); break;
    }
}
#undef SAMPLE_FILTERS
#undef SAMPLE

/* ---- the lane shading variants ------------------------------------------ */

/* One function per variant, for the same reason: as one function of all
 * eight, the AVX2 build took 18 s to compile, against 10 s. */
#define VARIANT(lighting, textured, specular) \
    BUILD_FMA __attribute__((noinline)) static void BUILD_NAME(shade_##lighting##_##textured##_##specular)( \
        const KernelFrame *f, const LaneTriangle *cache, LaneQueue *q) \
    { \
        shade_queue_body(f, cache, q, LIGHT_KIND_##lighting, textured, specular); \
    }
VARIANT(UNLIT, 0, 0) VARIANT(UNLIT, 1, 0) VARIANT(PRELIT, 0, 0) VARIANT(PRELIT, 1, 0)
VARIANT(PHONG, 0, 0) VARIANT(PHONG, 1, 0) VARIANT(PHONG, 0, 1) VARIANT(PHONG, 1, 1)
#undef VARIANT
#define RUN(lighting, textured, specular) BUILD_NAME(shade_##lighting##_##textured##_##specular)(f, cache, q)

BUILD_FMA void BUILD_NAME(shade_lane_queue)(const KernelFrame *f, int variant, const LaneTriangle *cache, LaneQueue *q)
{
    switch (variant) {
    case LANES_UNLIT: RUN(UNLIT, 0, 0); break;
    case LANES_UNLIT_TEXTURED: RUN(UNLIT, 1, 0); break;
    case LANES_PRELIT: RUN(PRELIT, 0, 0); break;
    case LANES_PRELIT_TEXTURED: RUN(PRELIT, 1, 0); break;
    case LANES_PHONG_DIFFUSE: RUN(PHONG, 0, 0); break;
    case LANES_PHONG_DIFFUSE_TEXTURED: RUN(PHONG, 1, 0); break;
    case LANES_PHONG: RUN(PHONG, 0, 1); break;
    case LANES_PHONG_TEXTURED: RUN(PHONG, 1, 1); break;
    }
}
