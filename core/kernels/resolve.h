/* Shading from the visibility buffer and the resolve (resolve.c): the per-tile entry. */
#ifndef TESSERA_RESOLVE_H
#define TESSERA_RESOLVE_H

#include <stdint.h>
#include "kernel_frame.h"
#include "interpolate.h"
#include "shade.h"
#include "shade_lanes.h"

/* Triangle setups kept while shading a tile, direct-mapped by id (a power of two). */
#define TRIANGLE_CACHE 16

typedef struct {
    double color[3];
    double normal[3];
    double uv[2];
    double depth;       /* axial camera depth */
    double alpha;       /* 0 for a holdout material */
    /* a point lit in a LightBatch: color = base + kd diffuse + ks specular */
    int batched;
    double base[3], kd[3], ks[3];
} ShadedPoint;

/* A run of pixels whose shading points are lit together. */
typedef struct {
    int pixels, points;
    int px[LIGHT_BATCH], py[LIGHT_BATCH], first[LIGHT_BATCH + 1], covered[LIGHT_BATCH];
    int count[LIGHT_BATCH];             /* samples of each point */
    int32_t tri[LIGHT_BATCH];
    double sx[LIGHT_BATCH], sy[LIGHT_BATCH];
    ShadedPoint point[LIGHT_BATCH];
    LightBatch light;
    TriangleSetup cache[TRIANGLE_CACHE];
    /* fully covered pixels, shaded in lanes (shade_lanes.h): eight of one
     * triangle at a time, and the rest mixed (each lane its own triangle) */
    LaneQueue lanes, uniform_group;
    LaneTriangle lane_cache[LANE_CACHE];
    LanePending lane_pending[LANE_CACHE];
    /* anti-aliased edge pixels whose shares are shaded in lanes: their
     * accumulated RGBA per tile cell (zero between tiles) and coverage */
    LaneQueue edge_points;
    int n_edges;
    int32_t edge_cell[TILE_SIZE * TILE_SIZE];
    int32_t edge_covered[TILE_SIZE * TILE_SIZE];
    float edge_accumulate[TILE_SIZE * TILE_SIZE * 4];
} PixelBatch;

/* Pixels [px0, px1) of row py, which no triangle covers: the background and the passes' empty values. */
static void write_background(const KernelFrame *f, int px0, int px1, int py);
/* Once per PixelBatch, before its first tile. */
static void pixel_batch_init(PixelBatch *pb);
/* Shade and resolve one tile's pixels from its triangle ids (scratch: batch),
 * the fully covered ones in lanes of `variant` unless it is LANES_OFF. */
static void shade_tile(const KernelFrame *f, int tx0, int ty0, int tx1, int ty1,
                       const int32_t *ids, int64_t *stats, PixelBatch *pb, int variant);

#endif
