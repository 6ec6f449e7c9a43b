/* KernelFrame: one render_tiles call's view of its buffers, as the stages
 * read them (not the Python Frame, which is the finished image). */
#ifndef TESSERA_KERNEL_FRAME_H
#define TESSERA_KERNEL_FRAME_H

#include <stdint.h>
#include "limits.h"
#include "records.h"

/* A clipped, snapped, counter-clockwise screen triangle. */
typedef struct {
    const int32_t *xy;      /* 6: fixed-point x0 y0 x1 y1 x2 y2 */
    const double *screen;   /* 6: the same, unsnapped, in pixels: interpolation uses these */
    const int32_t *bbox;    /* 4: pixel x0 y0 x1 y1, half-open */
    const float *depth;     /* 3: reversed-Z key per vertex */
    const float *inv_w;     /* 3 */
    const int32_t *piece;   /* PIECE_WHOLE, PIECE_SWAPPED, or a row of piece_bary (a clipped piece) */
    const double *piece_bary; /* 9 per row: row k = barycentrics of vertex k in the original triangle */
    const int32_t *orig;    /* original triangle index */
} ScreenTriangles;

/* Per original triangle, per corner attributes (world space). */
typedef struct {
    const float *position;  /* 9 */
    const float *normal;    /* 9 */
    const float *uv;        /* 6 */
    const float *color;     /* 9, may be unused (P_HAS_COLORS) */
    const float *light;     /* 18: per corner diffuse RGB + specular RGB (Gouraud) */
    const float *face_light;/* 6: diffuse RGB + specular RGB at the centroid (flat) */
    const float *face_normal; /* 3 */
    const int32_t *material;
    const float *facing;    /* +1 front, -1 back (two-sided lighting flips back faces) */
    const int32_t *mesh;    /* index of the triangle's mesh in the scene (read for P_PASS_MESH_INDEX only) */
} Corners;

typedef struct {
    const float *texels;        /* RGBA */
    const int32_t *level_table; /* offset, width, height, pad */
    const int32_t *texture_table; /* first level, level count */
} Textures;

typedef struct {
    const int32_t *ip;          /* INT_PARAMS: P_* */
    const float *fp;            /* FLOAT_PARAMS: F_* */
    const int32_t *sample_xy;   /* 2 x samples, fixed-point offset inside the pixel */
    ScreenTriangles tri;
    const int32_t *tile_offsets;
    const int32_t *tile_triangles;
    Corners corners;
    const float *materials;
    const float *lights;
    Textures textures;
    float *out_color;           /* H x W x 4, top row first */
    float *out_depth;           /* H x W */
    float *out_normal;          /* H x W x 3 */
    float *out_uv;              /* H x W x 2 */
    int32_t *out_coverage;      /* H x W x samples: triangles covering each sample, before the depth test */
    int32_t *out_mesh_index;    /* H x W: see MESH_NONE */
    int32_t *out_sample_triangle; /* H x W x samples: each sample's visible triangle, see TRIANGLE_NONE */
    int64_t *stats;             /* STATS_COUNT: the tile workers' statistics are added to these */
} KernelFrame;

#endif
