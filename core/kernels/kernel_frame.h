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
    const int32_t *mesh;    /* the id written to out_pixel_id for each triangle: itself or its mesh (read for P_PASS_MESH_INDEX only) */
} Corners;

typedef struct {
    const float *texels;        /* RGBA */
    const int32_t *level_table; /* offset, width, height, pad */
    const int32_t *texture_table; /* first level, level count */
} Textures;

/* The passes the kernel writes, in core/passes.py's PASS_TABLE order of its
 * kernel rows (tests/test_passes_table.py compares the two):
 * OUTPUT(Y, render_tiles' buffer, KernelFrame field, C element, ElementType, the
 * frame parameter that switches it on or PASS_ALWAYS, values per pixel), Y
 * passed through to OUTPUT (render_buffers.h's X). Each is H x W x values, top
 * row first; a buffer switched off is never read or written. */
#define TESSERA_FRAME_OUTPUTS(OUTPUT, Y) \
    OUTPUT(Y, out_color, out_color, float, FLOAT32, PASS_ALWAYS, 4)                   /* premultiplied RGBA */ \
    OUTPUT(Y, out_depth, out_depth, float, FLOAT32, P_PASS_DEPTH, 1) \
    OUTPUT(Y, out_normal, out_normal, float, FLOAT32, P_PASS_NORMAL, 3) \
    OUTPUT(Y, out_uv, out_uv, float, FLOAT32, P_PASS_UV, 2) \
    OUTPUT(Y, out_coverage, out_coverage, int32_t, INT32, P_PASS_COVERAGE, samples)  /* before the depth test */ \
    OUTPUT(Y, out_pixel_id, out_mesh_index, int32_t, INT32, P_PASS_MESH_INDEX, 1)   /* corners.mesh of the pixel's triangle, MESH_NONE */ \
    OUTPUT(Y, out_sample_triangle, out_sample_triangle, int32_t, INT32, P_PASS_SAMPLE_TRIANGLE, samples) /* TRIANGLE_NONE */
#define PASS_ALWAYS (-1)

#define KERNEL_FRAME_OUTPUT(Y, name, field, ctype, type, flag, values) ctype *field;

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
    TESSERA_FRAME_OUTPUTS(KERNEL_FRAME_OUTPUT, _)
    int64_t *stats;             /* STATS_COUNT: the tile workers' statistics are added to these */
} KernelFrame;

#endif
