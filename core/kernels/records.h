/* Record layouts and codes the Python setup writes and the kernels read.
 *
 * Each layout is one X-macro list, the only place its names and values are
 * written: the enums below are generated from the lists, and module.c
 * exports every entry (core/limits.py reads them from tessera._kernels), so
 * the two sides cannot disagree on an offset or a code.
 *   - offset lists: X(name, first float, width) in record order; the width
 *     only documents the field;
 *   - sequential lists: X(name), numbered from 0;
 *   - code lists: C(GROUP, NAME) -> GROUP_NAME, numbered from 0; Python also
 *     gets GROUP_CODES = {"NAME": code} (core/scene.py's mode names).
 */
#ifndef TESSERA_RECORDS_H
#define TESSERA_RECORDS_H

#define TESSERA_ENUM_OFFSET(name, at, width) name = at,
#define TESSERA_ENUM_NAME(name) name,
#define TESSERA_ENUM_CODE(group, name) group##_##name,

/* Material record: float32 x MATERIAL_STRIDE. */
#define TESSERA_MATERIAL_FIELDS(X) \
    X(MAT_KA, 0, 3) \
    X(MAT_KD, 3, 3) \
    X(MAT_KS, 6, 3) \
    X(MAT_SHININESS, 9, 1) \
    X(MAT_EMISSION, 10, 3) \
    X(MAT_TEXTURE, 13, 1)        /* texture index, -1 for none */ \
    X(MAT_WRAP, 14, 1)           /* WRAP_* */ \
    X(MAT_FILTER, 15, 1)         /* FILTER_* */ \
    X(MAT_KA_FOLLOWS_KD, 16, 1) \
    X(MAT_HAS_SPECULAR, 17, 1) \
    X(MAT_HOLDOUT, 18, 1)        /* 1: covers like a surface, writes transparent black */ \
    X(MATERIAL_STRIDE, 20, 0)
enum { TESSERA_MATERIAL_FIELDS(TESSERA_ENUM_OFFSET) };

/* Light record: float32 x LIGHT_STRIDE. */
#define TESSERA_LIGHT_FIELDS(X) \
    X(LIGHT_TYPE, 0, 1)          /* LIGHT_POINT, LIGHT_SUN, LIGHT_SPOT */ \
    X(LIGHT_POSITION, 1, 3) \
    X(LIGHT_DIRECTION, 4, 3)     /* where the light travels */ \
    X(LIGHT_INTENSITY, 7, 3)     /* colour x intensity (point, spot) or irradiance (sun) */ \
    X(LIGHT_COS_OUTER, 10, 1) \
    X(LIGHT_COS_INNER, 11, 1) \
    X(LIGHT_STRIDE, 12, 0)
enum { TESSERA_LIGHT_FIELDS(TESSERA_ENUM_OFFSET) };

/* Float parameters of a frame. */
#define TESSERA_FLOAT_PARAMS(X) \
    X(F_AMBIENT, 0, 3) \
    X(F_EYE, 3, 3)               /* camera position in world space */ \
    X(F_FORWARD, 6, 3)           /* unit view direction (orthographic viewer vector) */ \
    X(F_BACKGROUND, 9, 4)        /* premultiplied RGBA */ \
    X(F_VIEW_ROW_Z, 13, 4)       /* third row of the view matrix: axial depth = -row . (P, 1) */ \
    X(F_LOD_BIAS, 17, 1)         /* added to every mip level D (TAA sub-frames: -0.5 log2 N) */ \
    X(FLOAT_PARAMS, 18, 0)
enum { TESSERA_FLOAT_PARAMS(TESSERA_ENUM_OFFSET) };

/* Integer parameters of a frame (int32). */
#define TESSERA_INT_PARAMS(X) \
    X(P_WIDTH) X(P_HEIGHT) X(P_SAMPLES) X(P_TILES_X) X(P_TILES_Y) \
    X(P_LIGHTING) X(P_SHADING) X(P_N_LIGHTS) X(P_N_MATERIALS) X(P_THREADS) \
    X(P_HAS_TEXTURES) X(P_NEED_UV_DERIVATIVES) X(P_HAS_COLORS) X(P_TWO_SIDED) X(P_ORTHOGRAPHIC) \
    X(P_PASS_DEPTH) X(P_PASS_NORMAL) X(P_PASS_UV) X(P_SKIP_UNUSED) \
    X(P_PASS_COVERAGE) \
    X(P_REGION_X0) X(P_REGION_Y0) X(P_REGION_X1) X(P_REGION_Y1) \
    X(P_PASS_MESH_INDEX) X(P_PASS_SAMPLE_TRIANGLE)
enum { TESSERA_INT_PARAMS(TESSERA_ENUM_NAME) INT_PARAMS };

/* Statistics, int64, summed over threads. S_SAMPLES_TESTED counts the
 * samples whose inside test ran one by one: the scalar path's (the pixels of
 * each row's span), the block rasterizer's lanes inside the box in blocks its
 * block tests left partial (samples of accepted blocks are not tested one by
 * one, and lanes of a partial block outside the triangle's span are); so it
 * differs between raster builds. S_SAMPLES_WRITTEN (depth test passed) does
 * not. S_RASTER_NS and S_SHADE_NS are the tile workers' thread CPU time. */
#define TESSERA_STATS(X) \
    X(S_TRIANGLES_BINNED) X(S_SAMPLES_TESTED) X(S_SAMPLES_WRITTEN) X(S_PIXELS_SHADED) \
    X(S_SHADES) X(S_RASTER_NS) X(S_SHADE_NS) X(S_TILES) \
    X(S_LANE_PIXELS)             /* covered pixels shaded in float32 lanes (shade_lanes.h) */
enum { TESSERA_STATS(TESSERA_ENUM_NAME) STATS_COUNT };

/* The counts that close the sequential lists. */
#define TESSERA_COUNTS(X) X(INT_PARAMS) X(STATS_COUNT)

/* Mode codes, one list per group. */
#define TESSERA_LIGHT_TYPES(C) C(LIGHT, POINT) C(LIGHT, SUN) C(LIGHT, SPOT)
#define TESSERA_WRAP_MODES(C) C(WRAP, REPEAT) C(WRAP, EXTEND) C(WRAP, CLIP) C(WRAP, MIRROR)
#define TESSERA_FILTER_MODES(C) C(FILTER, NEAREST) C(FILTER, BILINEAR) C(FILTER, TRILINEAR) C(FILTER, ANISOTROPIC)
#define TESSERA_LIGHTING_MODES(C) C(LIGHTING, BLINN_PHONG) C(LIGHTING, UNLIT)
#define TESSERA_SHADING_MODES(C) C(SHADING, FLAT) C(SHADING, GOURAUD) C(SHADING, PHONG)
enum { TESSERA_LIGHT_TYPES(TESSERA_ENUM_CODE) };
enum { TESSERA_WRAP_MODES(TESSERA_ENUM_CODE) };
enum { TESSERA_FILTER_MODES(TESSERA_ENUM_CODE) };
enum { TESSERA_LIGHTING_MODES(TESSERA_ENUM_CODE) };
enum { TESSERA_SHADING_MODES(TESSERA_ENUM_CODE) };
#define TESSERA_CODES(C) TESSERA_LIGHT_TYPES(C) TESSERA_WRAP_MODES(C) TESSERA_FILTER_MODES(C) \
    TESSERA_LIGHTING_MODES(C) TESSERA_SHADING_MODES(C)

/* Markers inside records: X(name, value). */
#define TESSERA_MARKERS(X) \
    X(PIECE_WHOLE, -1) X(PIECE_SWAPPED, -2) X(MESH_NONE, -1) X(TRIANGLE_NONE, -1)
/* How a screen triangle's vertices map to its original triangle's corners:
 * the same ones in order (PIECE_WHOLE), vertices 1 and 2 swapped
 * (PIECE_SWAPPED: a clockwise triangle made counter-clockwise), or, for a
 * piece clipping cut out, a row (>= 0) of barycentrics in double: float32 ones
 * would move attributes by 2^-24 of the triangle's extent, visible on a floor
 * kilometres long.
 * The mesh_index pass: per pixel, the index in the scene's meshes of the
 * triangle that also gives the pixel's depth, normal and uv (the one covering
 * most of its samples), never blended; MESH_NONE where no triangle covers it.
 * The sample_triangle output: per sample, the original triangle that won its
 * depth test (Cryptomatte's coverage counts these), TRIANGLE_NONE where none did. */
#define TESSERA_ENUM_MARKER(name, value) name = value,
enum { TESSERA_MARKERS(TESSERA_ENUM_MARKER) };

#endif
