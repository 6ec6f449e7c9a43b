/* Which build each stage runs (builds.h), chosen once when the module loads
 * by dispatch.h's rule, and the calls into it. */
#include <stdlib.h>
#include <string.h>
#include "builds.h"
#include "dispatch.h"
#include "raster_blocks.h"

/* ---- the rasterizer ---------------------------------------------------- */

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
    else if (raster_build == RASTER_AVX2) rasterize_blocks_avx2(f, l, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
    else rasterize_blocks_baseline(f, l, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
}

/* ---- the general path's lighting ---------------------------------------- */

static int lighting_uses_avx2 = 0;

/* Once, when the module loads (before any thread): TESSERA_SIMD=0 forces
 * the baseline (the tests compare the two). */
static void choose_lighting_build(void)
{
    lighting_uses_avx2 = avx2_build_allowed(1);
}

static void light_terms_batch(const KernelFrame *f, LightBatch *lb)
{
    if (lighting_uses_avx2) light_terms_batch_avx2(f, lb);
    else light_terms_batch_baseline(f, lb);
}

/* ---- the lanes (shading and, within each build, texture sampling) ------- */

static int lanes_avx2 = 0, lanes_enabled = 1;

static void choose_lanes_build(void)
{
    const char *lanes = getenv("TESSERA_LANES");
    lanes_avx2 = avx2_build_allowed(1);
    lanes_enabled = !(lanes && lanes[0] == '0');
}

static int lanes_use_avx2(void) { return lanes_avx2; }

static int lane_variant(const KernelFrame *f)
{
    if (!lanes_enabled) return LANES_OFF;
    const int textured = f->ip[P_HAS_TEXTURES] != 0;
    if (f->ip[P_LIGHTING] != LIGHTING_BLINN_PHONG) return textured ? LANES_UNLIT_TEXTURED : LANES_UNLIT;
    if (f->ip[P_SHADING] != SHADING_PHONG) return textured ? LANES_PRELIT_TEXTURED : LANES_PRELIT;
    /* specular is left out of the loop when no material has any */
    int specular = !f->ip[P_SKIP_UNUSED];
    for (int m = 0; m < f->ip[P_N_MATERIALS] && !specular; m++)
        specular = f->materials[(int64_t)MATERIAL_STRIDE * m + MAT_HAS_SPECULAR] != 0;
    if (specular) return textured ? LANES_PHONG_TEXTURED : LANES_PHONG;
    return textured ? LANES_PHONG_DIFFUSE_TEXTURED : LANES_PHONG_DIFFUSE;
}

static void shade_lane_queue(const KernelFrame *f, int variant, const LaneTriangle *cache, LaneQueue *q)
{
    if (lanes_avx2) shade_lane_queue_avx2(f, variant, cache, q);
    else shade_lane_queue_baseline(f, variant, cache, q);
}
