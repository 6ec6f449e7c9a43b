/* Shading in eight float32 lanes (shade_lanes.c): the fast path of resolve.c.
 *
 * A pixel whose samples are all covered by one triangle (every pixel without
 * anti-aliasing, the inside of every triangle with MSAA) is queued; eight
 * queued pixels are shaded together, each lane reading its own triangle's
 * LaneTriangle. Everything else (pixels on triangle edges under MSAA, and the
 * triangles a LaneTriangle cannot represent precisely, see usable) takes the
 * double-precision general path of resolve.c. */
#ifndef TESSERA_SHADE_LANES_H
#define TESSERA_SHADE_LANES_H

#include <stdint.h>
#include "kernel_frame.h"

#define LANE_QUEUE 64          /* pixels shaded per flush: eight groups of eight */
#define LANE_CACHE 256         /* triangle records kept while shading a tile, direct-mapped by id */

/* LANES and the limits of what a LaneTriangle represents (LANE_MIN_HEIGHT,
 * LANE_MAX_UV, LANE_MAX_TEXEL_SPAN, LANE_POSITION_RATIO) are in limits.h. */

/* One screen triangle as the lanes read it: every field a float32 (or int32)
 * at a fixed offset, so a lane gathers its own triangle's field. Attributes
 * are per SCREEN vertex (a clipped piece's corners already mapped through its
 * barycentrics), interpolated with perspective-correct weights from the
 * screen barycentrics lambda_k = l0_k + lx_k (x - rx) + ly_k (y - ry). */
typedef struct {
    int32_t t;                  /* screen triangle, -1: empty slot */
    int32_t usable;             /* 0: its pixels go to the general path */
    int32_t queued;             /* queued pixels that point at this slot */
    int32_t texture, filter, wrap, mesh;
    float rx, ry;
    float l0[3], lx[3], ly[3];
    float inv_w[3];
    float dsx[3], dsy[3], den_x, den_y;   /* screen derivatives of lambda_k / w_k and their sums */
    float position[3][3], normal[3][3], uv[3][2], color[3][3], light[3][6];
    float uv_shift[2];          /* whole periods taken out of the uvs (REPEAT, MIRROR) */
    float face_normal[3];       /* times the facing sign, like normal */
    float kd[3], ka_ambient[3], ka_follows_kd, ks[3], shininess, emission[3], alpha, want_specular;
} LaneTriangle;

typedef struct {
    int n;
    int32_t slot[LANE_QUEUE];   /* LaneTriangle of each queued pixel */
    int32_t px[LANE_QUEUE], py[LANE_QUEUE];
    float cx[LANE_QUEUE] __attribute__((aligned(32)));   /* pixel centres */
    float cy[LANE_QUEUE] __attribute__((aligned(32)));
    uint8_t general[LANE_QUEUE];/* set by the lanes: this pixel is left to the general path */
    /* Points of anti-aliased edge pixels (accumulate != NULL): each lane is one
     * triangle's share of a pixel, shaded at the centroid of its samples and
     * added, times `weight` (its samples / all samples), to the pixel's cell of
     * `accumulate` (RGBA, premultiplied); the pixel's largest share (`main`)
     * writes the passes. resolve.c adds the background and writes the colour. */
    float *accumulate;
    float weight[LANE_QUEUE];
    int32_t cell[LANE_QUEUE];
    uint8_t main[LANE_QUEUE];
} LaneQueue;

/* Pixels of one triangle waiting to fill a group: a full group reads one
 * record, broadcast to every lane (no gathers). */
typedef struct {
    int32_t n;
    int32_t px[LANES], py[LANES];
} LanePending;

/* The compile-time variants of the lanes: what the scene's shading needs. */
#define TESSERA_LANE_VARIANTS(X) \
    X(LANES_UNLIT) X(LANES_UNLIT_TEXTURED) \
    X(LANES_PRELIT) X(LANES_PRELIT_TEXTURED) \
    X(LANES_PHONG_DIFFUSE) X(LANES_PHONG_DIFFUSE_TEXTURED) \
    X(LANES_PHONG) X(LANES_PHONG_TEXTURED)
enum { LANES_OFF = -1, TESSERA_LANE_VARIANTS(TESSERA_ENUM_NAME) LANE_VARIANTS };

#ifndef TESSERA_BUILD   /* dispatch.c and lane_setup.c: module.c's translation unit only */
/* Once, when the module loads: the AVX2 build or the baseline (TESSERA_SIMD=0),
 * and whether the lanes run at all (TESSERA_LANES=0: every pixel on the general path). */
static void choose_lanes_build(void);
/* The variant for this frame's settings and materials, or LANES_OFF. */
static int lane_variant(const KernelFrame *f);
/* Set up slot `rec` for screen triangle t. */
static void lane_triangle_setup(const KernelFrame *f, int32_t t, LaneTriangle *rec);
/* Shade and write the queued pixels; those the lanes leave get q->general set. */
static void shade_lane_queue(const KernelFrame *f, int variant, const LaneTriangle *cache, LaneQueue *q);
/* 1 when the AVX2 build runs. */
static int lanes_use_avx2(void);
#endif

#endif
