/* Shared limits, record layouts and the frame context of the Tessera kernels.
 *
 * Every number the Python setup (core/limits.py) must agree with lives here;
 * the module exports them so the two sides are checked against each other at
 * import time instead of drifting apart.
 */
#ifndef TESSERA_LIMITS_H
#define TESSERA_LIMITS_H

#include <stdint.h>

/* 8 sub-pixel bits: MSAA positions are multiples of 1/16 pixel, and the notes'
 * pixel centre (+0.5) is exact. */
#define SUBPIXEL_BITS 8
#define SUBPIXEL_ONE (1 << SUBPIXEL_BITS)

/* Screen coordinates are kept within [-GUARD_BAND, size + GUARD_BAND] pixels by
 * clipping (core/clip.py). With 65536-pixel frames that is < 2^17 pixels, 2^25
 * in fixed point; edge-function products stay below 2^53, exact in int64 and
 * still exact when converted to double for barycentrics. */
#define GUARD_BAND 16384

/* Tiles are square; a tile's depth and id buffers (64*64*16 samples at most)
 * stay in L2 while every triangle binned to it is rasterized. */
#define TILE_SIZE 64
#define MAX_SAMPLES 16
#define MAX_THREADS 64

/* 1/r^2 is evaluated with r^2 >= LIGHT_MIN_DISTANCE^2 so a light touching a
 * surface gives a large but finite irradiance (documented in README). */
#define LIGHT_MIN_DISTANCE 1e-4f

/* Colours are clamped to this so that huge intensities never produce inf. */
#define COLOR_MAX 3.0e38f

/* Material record: float32 x MATERIAL_STRIDE. */
enum {
    MAT_KA = 0,          /* 3 */
    MAT_KD = 3,          /* 3 */
    MAT_KS = 6,          /* 3 */
    MAT_SHININESS = 9,
    MAT_EMISSION = 10,   /* 3 */
    MAT_TEXTURE = 13,    /* texture index, -1 for none */
    MAT_WRAP = 14,       /* WRAP_* */
    MAT_FILTER = 15,     /* FILTER_* */
    MAT_KA_FOLLOWS_KD = 16,
    MAT_HAS_SPECULAR = 17,
    MAT_HOLDOUT = 18,    /* 1: covers like a surface, writes transparent black */
    MATERIAL_STRIDE = 20
};

/* Light record: float32 x LIGHT_STRIDE. */
enum {
    LIGHT_TYPE = 0,
    LIGHT_POSITION = 1,  /* 3 */
    LIGHT_DIRECTION = 4, /* 3, where the light travels */
    LIGHT_INTENSITY = 7, /* 3: colour x intensity (point, spot) or irradiance (sun) */
    LIGHT_COS_OUTER = 10,
    LIGHT_COS_INNER = 11,
    LIGHT_STRIDE = 12
};
enum { LIGHT_POINT = 0, LIGHT_SUN = 1, LIGHT_SPOT = 2 };

enum { WRAP_REPEAT = 0, WRAP_EXTEND = 1, WRAP_CLIP = 2, WRAP_MIRROR = 3 };
enum { FILTER_NEAREST = 0, FILTER_BILINEAR = 1, FILTER_TRILINEAR = 2, FILTER_ANISOTROPIC = 3 };

/* Anisotropic filtering takes at most this many trilinear probes along the
 * footprint's major axis; beyond it the level rises instead (blur, no alias). */
#define MAX_ANISOTROPY 16
enum { LIGHTING_BLINN_PHONG = 0, LIGHTING_UNLIT = 1 };
enum { SHADING_FLAT = 0, SHADING_GOURAUD = 1, SHADING_PHONG = 2 };

/* Integer parameters of a frame. */
enum {
    P_WIDTH = 0, P_HEIGHT, P_SAMPLES, P_TILES_X, P_TILES_Y,
    P_LIGHTING, P_SHADING, P_N_LIGHTS, P_N_MATERIALS, P_THREADS,
    P_HAS_TEXTURES, P_NEED_UV_DERIVATIVES, P_HAS_COLORS, P_TWO_SIDED, P_ORTHOGRAPHIC,
    P_PASS_DEPTH, P_PASS_NORMAL, P_PASS_UV, P_SKIP_UNUSED,
    P_PASS_COVERAGE,
    P_REGION_X0, P_REGION_Y0, P_REGION_X1, P_REGION_Y1,
    P_PASS_MESH_INDEX,
    INT_PARAMS
};

/* The mesh_index pass: per pixel, the index in the scene's meshes of the
 * triangle that also gives the pixel's depth, normal and uv (the one covering
 * most of its samples), never blended; MESH_NONE where no triangle covers it. */
#define MESH_NONE (-1)

/* Float parameters of a frame. */
enum {
    F_AMBIENT = 0,        /* 3 */
    F_EYE = 3,            /* 3, camera position in world space */
    F_FORWARD = 6,        /* 3, unit view direction (orthographic viewer vector) */
    F_BACKGROUND = 9,     /* 4, premultiplied RGBA */
    F_VIEW_ROW_Z = 13,    /* 4, third row of the view matrix: axial depth = -row . (P, 1) */
    F_LOD_BIAS = 17,      /* added to every mip level D (TAA sub-frames: -0.5 log2 N) */
    FLOAT_PARAMS = 18
};

/* Statistics, int64, summed over threads. */
enum {
    S_TRIANGLES_BINNED = 0, S_SAMPLES_TESTED, S_SAMPLES_WRITTEN, S_PIXELS_SHADED,
    S_SHADES, S_RASTER_NS, S_SHADE_NS, S_TILES, STATS_COUNT
};

/* How a screen triangle's vertices map to its original triangle's corners:
 * the same ones in order, vertices 1 and 2 swapped (a clockwise triangle made
 * counter-clockwise), or, for a piece clipping cut out, a row (>= 0) of
 * barycentrics in double: float32 ones would move attributes by 2^-24 of the
 * triangle's extent, visible on a floor kilometres long. */
#define PIECE_WHOLE (-1)
#define PIECE_SWAPPED (-2)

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
    const int32_t *ip;
    const float *fp;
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
} Frame;

#endif
