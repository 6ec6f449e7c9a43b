/* Limits of the Tessera kernels: sizes and bounds, nothing else.
 *
 * Each value is written once, here; TESSERA_LIMITS lists them for module.c,
 * which exports them, and core/limits.py reads them from tessera._kernels.
 */
#ifndef TESSERA_LIMITS_H
#define TESSERA_LIMITS_H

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
/* The pool's workers (pool.c), kept between frames: as many as the most
 * threads a job has asked for, less the calling thread, which works too. */
#define POOL_MAX_WORKERS (MAX_THREADS - 1)

/* Anisotropic filtering takes at most this many trilinear probes along the
 * footprint's major axis; beyond it the level rises instead (blur, no alias). */
#define MAX_ANISOTROPY 16

/* 1/r^2 is evaluated with r^2 >= LIGHT_MIN_DISTANCE^2 so a light touching a
 * surface gives a large but finite irradiance (documented in README). */
#define LIGHT_MIN_DISTANCE 1e-4f

/* Shading in float32 lanes (shade_lanes.h): LANES pixels per instruction. A
 * triangle's pixels take the double-precision general path instead when
 * float32 would lose what double keeps: the triangle is thinner than
 * LANE_MIN_HEIGHT pixels (steep barycentrics; the snapped coverage lets
 * centres fall outside it), its uvs exceed LANE_MAX_UV after whole periods
 * are taken out (float32 keeps 2^-18 of a unit there), it spans more than
 * LANE_MAX_TEXEL_SPAN level-0 texels (float32 weights, 2^-24 relative, place
 * a texel to about 2^-22 of the span: within 1/256 texel up to this span, the
 * sub-texel precision of GPUs' 8 fraction bits), or its largest camera-relative corner
 * exceeds its distance from the camera or from a point or spot light by more
 * than 1 / LANE_POSITION_RATIO (the shaded point would move by more than
 * 2^-13 of that distance). */
#define LANES 8
/* A triangle of a dense mesh covers a pixel or two: its record would cost
 * more than its pixels save, and its lanes would all gather (bounding boxes,
 * widened by a pixel each way, of at most this many pixels: general path). */
#define LANE_MIN_BOX_PIXELS 36
#define LANE_MIN_HEIGHT 0.25
#define LANE_MAX_UV 64.0
#define LANE_MAX_TEXEL_SPAN 16384.0
#define LANE_POSITION_RATIO (1.0 / 1024)

/* Colours are clamped to this so that huge intensities never produce inf. */
#define COLOR_MAX 3.0e38f

/* The exported limits: X(name) for integers, F(name) for floats. */
#define TESSERA_LIMITS(X, F) \
    X(SUBPIXEL_BITS) X(SUBPIXEL_ONE) X(GUARD_BAND) X(TILE_SIZE) X(MAX_SAMPLES) X(MAX_THREADS) \
    X(POOL_MAX_WORKERS) X(MAX_ANISOTROPY) F(LIGHT_MIN_DISTANCE) F(COLOR_MAX) \
    X(LANES) X(LANE_MIN_BOX_PIXELS) F(LANE_MIN_HEIGHT) F(LANE_MAX_UV) F(LANE_MAX_TEXEL_SPAN) F(LANE_POSITION_RATIO)

#endif
