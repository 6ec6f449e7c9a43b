/* Blinn-Phong, exactly as in the notes, in linear float:
 *     L = k_a I_a + sum_lights [ k_d (I/r^2) max(0, n.l) + k_s (I/r^2) max(0, n.h)^p ]
 * light_terms() returns the two sums without the material factors, so the same
 * code lights a pixel (Phong), a vertex (Gouraud) or a face centroid (flat). */
#include <math.h>
#include "limits.h"

typedef struct { double x, y, z; } Vec3;

static inline Vec3 v3(double x, double y, double z) { Vec3 v = {x, y, z}; return v; }
static inline Vec3 v3_load(const float *p) { return v3(p[0], p[1], p[2]); }
static inline Vec3 v3_sub(Vec3 a, Vec3 b) { return v3(a.x - b.x, a.y - b.y, a.z - b.z); }
static inline Vec3 v3_add(Vec3 a, Vec3 b) { return v3(a.x + b.x, a.y + b.y, a.z + b.z); }
static inline double v3_dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static inline Vec3 v3_scale(Vec3 a, double s) { return v3(a.x * s, a.y * s, a.z * s); }

/* Unit vector, or `fallback` for a zero (or non-finite) vector instead of NaN. */
static inline Vec3 v3_normalize_or(Vec3 a, Vec3 fallback)
{
    double len2 = v3_dot(a, a);
    if (!(len2 > 0) || len2 > 1e300) return fallback;
    return v3_scale(a, 1.0 / sqrt(len2));
}

static inline double smoothstep01(double t)
{
    if (t <= 0) return 0;
    if (t >= 1) return 1;
    return t * t * (3 - 2 * t);
}

/* Diffuse and specular light sums at point P with unit normal n and viewer
 * direction v. The specular sum is skipped when the material has k_s = 0. */
static void light_terms(const Frame *f, Vec3 P, Vec3 n, Vec3 v, double shininess, int want_specular,
                        double diffuse[3], double specular[3])
{
    diffuse[0] = diffuse[1] = diffuse[2] = 0;
    specular[0] = specular[1] = specular[2] = 0;
    const int n_lights = f->ip[P_N_LIGHTS];
    const double r2_min = (double)LIGHT_MIN_DISTANCE * LIGHT_MIN_DISTANCE;
    for (int i = 0; i < n_lights; i++) {
        const float *L = f->lights + (int64_t)LIGHT_STRIDE * i;
        int type = (int)L[LIGHT_TYPE];
        Vec3 l;
        double scale;
        if (type == LIGHT_SUN) {
            l = v3_scale(v3_load(L + LIGHT_DIRECTION), -1.0);
            scale = 1.0;
        } else {
            Vec3 d = v3_sub(v3_load(L + LIGHT_POSITION), P);
            double r2 = v3_dot(d, d);
            l = v3_normalize_or(d, n);  /* light on the surface: treat as head-on */
            scale = 1.0 / (r2 > r2_min ? r2 : r2_min);
            if (type == LIGHT_SPOT) {
                double cos_angle = -v3_dot(l, v3_load(L + LIGHT_DIRECTION));
                double outer = L[LIGHT_COS_OUTER], inner = L[LIGHT_COS_INNER];
                double mask = inner > outer ? smoothstep01((cos_angle - outer) / (inner - outer))
                                            : (cos_angle >= outer ? 1.0 : 0.0);
                scale *= mask;
                if (scale == 0) continue;
            }
        }
        double ndl = v3_dot(n, l);
        double kd_factor = ndl > 0 ? ndl * scale : 0;
        double ks_factor = 0;
        if (want_specular) {
            Vec3 h = v3_normalize_or(v3_add(l, v), n);
            double ndh = v3_dot(n, h);
            /* (n.h)^p as exp(p log(n.h)): a third of pow's time, and within
             * 1e-13 relative for p up to 1e6 (log's error, times p); pow's
             * answers for n.h = 0 are kept (0^0 = 1) */
            double spec = ndh > 0 ? exp(shininess * log(ndh)) : (shininess == 0 ? 1.0 : 0.0);
            ks_factor = spec * scale;
        }
        for (int c = 0; c < 3; c++) {
            diffuse[c] += L[LIGHT_INTENSITY + c] * kd_factor;
            specular[c] += L[LIGHT_INTENSITY + c] * ks_factor;
        }
    }
}

static inline Vec3 viewer_direction(const Frame *f, Vec3 P)
{
    Vec3 forward = v3_load(f->fp + F_FORWARD);
    if (f->ip[P_ORTHOGRAPHIC]) return v3_scale(forward, -1.0);
    return v3_normalize_or(v3_sub(v3_load(f->fp + F_EYE), P), v3_scale(forward, -1.0));
}

static inline float clamp_color(double c)
{
    if (!(c > 0)) return 0.0f;          /* also maps NaN to 0 */
    return c < COLOR_MAX ? (float)c : COLOR_MAX;
}
