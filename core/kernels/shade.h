/* Blinn-Phong lighting (shade.c): vectors, the colour clamp and the batched light loop. */
#ifndef TESSERA_SHADE_H
#define TESSERA_SHADE_H

#include <math.h>
#include <stdint.h>
#include "kernel_frame.h"
#include "lanes.h"

typedef struct { double x, y, z; } Vec3;

static inline Vec3 v3(double x, double y, double z) { Vec3 v = {x, y, z}; return v; }
static inline Vec3 v3_load(const float *p) { return v3(p[0], p[1], p[2]); }
static inline double v3_dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static inline Vec3 v3_scale(Vec3 a, double s) { return v3(a.x * s, a.y * s, a.z * s); }

/* Unit vector, or `fallback` for a zero (or non-finite) vector instead of NaN. */
static inline Vec3 v3_normalize_or(Vec3 a, Vec3 fallback)
{
    double len2 = v3_dot(a, a);
    if (!(len2 > 0) || len2 > 1e300) return fallback;
    return v3_scale(a, 1.0 / sqrt(len2));
}

static inline float clamp_color(double c)
{
    if (!(c > 0)) return 0.0f;          /* also maps NaN to 0 */
    return c < COLOR_MAX ? (float)c : COLOR_MAX;
}

/* A spot light's cone on `scale` (its I / r^2): 1 within the inner cone, 0
 * outside the outer, smoothstep between in t = (cos - cos_outer) / (cos_inner
 * - cos_outer) (inv_soft its 1 / (cos_inner - cos_outer); `soft` when
 * cos_inner > cos_outer), a hard edge at the outer cone otherwise. One source
 * for the general path (double) and the lanes (f8, shade_lanes.c); NumPy's
 * is core/shade.py, the independent reference. */
#define SPOT_CONE(T, S, function) \
    LANE_INLINE T function(T scale, T cos_angle, S cos_outer, S inv_soft, int soft) \
    { \
        if (!soft) return lane_select(cos_angle >= cos_outer, scale, lane_const(scale, 0)); \
        T t = lane_min(lane_max((cos_angle - cos_outer) * inv_soft, lane_const(scale, 0)), lane_const(scale, 1)); \
        return scale * (t * t * (3 - 2 * t)); \
    }
LANE_GENERIC(spot_cone, SPOT_CONE)
#undef SPOT_CONE
#define spot_cone(scale, ...) lane_generic(spot_cone, scale)(scale, __VA_ARGS__)

/* ---- the lighting, for a batch of points, SIMD-friendly ------------------
 *
 * Per-pixel Phong lighting is most of a frame's shading time, and for one
 * point it is a chain of square roots, divisions, a log and an exp that
 * cannot overlap. Over a batch of points, in arrays, the compiler vectorizes
 * it (an AVX2 + FMA clone is chosen at load time where the CPU has them).
 * Branches are selects, and exp and log are polynomials, not libm calls. */
#define LIGHT_BATCH 64

typedef struct {
    int n;
    double px[LIGHT_BATCH], py[LIGHT_BATCH], pz[LIGHT_BATCH];   /* position, relative to the camera */
    double nx[LIGHT_BATCH], ny[LIGHT_BATCH], nz[LIGHT_BATCH];   /* unit normal */
    double shininess[LIGHT_BATCH], want_specular[LIGHT_BATCH];  /* 1 or 0 */
    double diffuse[3][LIGHT_BATCH], specular[3][LIGHT_BATCH];
} LightBatch;

#ifndef TESSERA_BUILD   /* dispatch.c: module.c's translation unit only */
/* Once, when the module loads (before any thread). */
static void choose_lighting_build(void);
/* Diffuse and specular light sums of the batch's points (shade.c's, in the build chosen). */
static void light_terms_batch(const KernelFrame *f, LightBatch *lb);
#endif

#endif
