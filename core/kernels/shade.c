/* Blinn-Phong, exactly as in the notes, in linear float:
 *     L = k_a I_a + sum_lights [ k_d (I/r^2) max(0, n.l) + k_s (I/r^2) max(0, n.h)^p ]
 * light_terms_batch() returns the two sums without the material factors, so the
 * same code lights pixels (Phong), vertices (Gouraud) and face centroids (flat). */
#include <math.h>
#include <stdint.h>
#include <string.h>
#include "shade.h"

static inline uint64_t bits_of(double x) { uint64_t b; memcpy(&b, &x, 8); return b; }
static inline double double_of(uint64_t b) { double x; memcpy(&x, &b, 8); return x; }

/* ln x for x > 0 (x below 1e-300 is taken as 1e-300: its power is 0 anyway):
 * x = m 2^e with m in [sqrt(1/2), sqrt(2)), ln m = 2 atanh s, s = (m-1)/(m+1),
 * |s| < 0.172, the series to s^21: within 2 ulp. */
static inline double log_poly(double x)
{
    x = x > 1e-300 ? x : 1e-300;
    uint64_t b = bits_of(x);
    /* the exponent field to double through 2^52's mantissa: AVX2 has no int64 -> double */
    double e = double_of(((b >> 52) & 0x7ff) | 0x4330000000000000ULL) - (4503599627370496.0 + 1023.0);
    double m = double_of((b & 0x000fffffffffffffULL) | 0x3ff0000000000000ULL);
    double big = m > 1.4142135623730951 ? 1.0 : 0.0;
    m = big > 0 ? m * 0.5 : m;
    e += big;
    double s = (m - 1.0) / (m + 1.0), s2 = s * s;
    double p = 1.0 / 21;
    p = p * s2 + 1.0 / 19; p = p * s2 + 1.0 / 17; p = p * s2 + 1.0 / 15; p = p * s2 + 1.0 / 13;
    p = p * s2 + 1.0 / 11; p = p * s2 + 1.0 / 9;  p = p * s2 + 1.0 / 7;  p = p * s2 + 1.0 / 5;
    p = p * s2 + 1.0 / 3;  p = p * s2 + 1.0;
    return 2.0 * s * p + e * 0.6931471805599453;
}

/* e^y for y <= 710 (below -708 it is 0: no subnormals): y = k ln 2 + r,
 * |r| <= ln2 / 2, Taylor to r^13, and 2^k put straight into the exponent bits
 * (k + 1.5 2^52 leaves k in the low bits: no double-to-int64 conversion). */
static inline double exp_poly(double y)
{
    double zero = y < -708.0 ? 0.0 : 1.0;
    y = y < -708.0 ? -708.0 : (y > 709.0 ? 709.0 : y);
    double k = floor(y * 1.4426950408889634 + 0.5);
    double r = (y - k * 0.693145751953125) - k * 1.4286068203094173e-06;
    double p = 1.0 / 6227020800.0;
    p = p * r + 1.0 / 479001600.0; p = p * r + 1.0 / 39916800.0; p = p * r + 1.0 / 3628800.0;
    p = p * r + 1.0 / 362880.0;    p = p * r + 1.0 / 40320.0;    p = p * r + 1.0 / 5040.0;
    p = p * r + 1.0 / 720.0;       p = p * r + 1.0 / 120.0;      p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;         p = p * r + 0.5;              p = p * r + 1.0;
    p = p * r + 1.0;
    uint64_t biased = bits_of(k + 6755399441055744.0) - 0x4338000000000000ULL + 1023;   /* k + 1023 */
    return p * double_of(biased << 52) * zero;
}

static inline __attribute__((always_inline)) void light_terms_batch_body(const KernelFrame *f, LightBatch *lb)
{
    const int n = lb->n;
    const int n_lights = f->ip[P_N_LIGHTS];
    const double r2_min = (double)LIGHT_MIN_DISTANCE * LIGHT_MIN_DISTANCE;
    const int ortho = f->ip[P_ORTHOGRAPHIC];
    const double ex = f->fp[F_EYE], ey = f->fp[F_EYE + 1], ez = f->fp[F_EYE + 2];
    const double bx = -f->fp[F_FORWARD], by = -f->fp[F_FORWARD + 1], bz = -f->fp[F_FORWARD + 2];
    double vx[LIGHT_BATCH], vy[LIGHT_BATCH], vz[LIGHT_BATCH];
    for (int i = 0; i < n; i++) {
        /* viewer direction; the view axis where the eye is on the point */
        double dx = ortho ? bx : ex - lb->px[i], dy = ortho ? by : ey - lb->py[i], dz = ortho ? bz : ez - lb->pz[i];
        double len2 = dx * dx + dy * dy + dz * dz;
        int ok = (len2 > 0) & (len2 <= 1e300);
        double inv = 1.0 / sqrt(ok ? len2 : 1.0);    /* always computed: no branch in the loop */
        vx[i] = ok ? dx * inv : bx; vy[i] = ok ? dy * inv : by; vz[i] = ok ? dz * inv : bz;
    }
    memset(lb->diffuse, 0, sizeof lb->diffuse);
    memset(lb->specular, 0, sizeof lb->specular);
    for (int li = 0; li < n_lights; li++) {
        const float *L = f->lights + (int64_t)LIGHT_STRIDE * li;
        const int type = (int)L[LIGHT_TYPE];
        const double lpx = L[LIGHT_POSITION], lpy = L[LIGHT_POSITION + 1], lpz = L[LIGHT_POSITION + 2];
        const double ldx = L[LIGHT_DIRECTION], ldy = L[LIGHT_DIRECTION + 1], ldz = L[LIGHT_DIRECTION + 2];
        const double outer = L[LIGHT_COS_OUTER], inner = L[LIGHT_COS_INNER];
        const double ir = L[LIGHT_INTENSITY], ig = L[LIGHT_INTENSITY + 1], ib = L[LIGHT_INTENSITY + 2];
        const int soft = inner > outer;
        const double inv_soft = soft ? 1.0 / (inner - outer) : 0.0;
        double lx[LIGHT_BATCH], ly[LIGHT_BATCH], lz[LIGHT_BATCH], scale[LIGHT_BATCH];
        /* the direction to the light and its I / r^2 factor, one loop per kind
         * (a kind tested inside the loop keeps the compiler from vectorizing) */
        if (type == LIGHT_SUN) {
            for (int i = 0; i < n; i++) { lx[i] = -ldx; ly[i] = -ldy; lz[i] = -ldz; scale[i] = 1.0; }
        } else {
            for (int i = 0; i < n; i++) {
                double dx = lpx - lb->px[i], dy = lpy - lb->py[i], dz = lpz - lb->pz[i];
                double r2 = dx * dx + dy * dy + dz * dz;
                int ok = (r2 > 0) & (r2 <= 1e300);     /* light on the surface: head-on */
                double inv = 1.0 / sqrt(ok ? r2 : 1.0);
                lx[i] = ok ? dx * inv : lb->nx[i];
                ly[i] = ok ? dy * inv : lb->ny[i];
                lz[i] = ok ? dz * inv : lb->nz[i];
                scale[i] = 1.0 / (r2 > r2_min ? r2 : r2_min);
            }
            if (type == LIGHT_SPOT) {
                for (int i = 0; i < n; i++) {
                    double cos_angle = -(lx[i] * ldx + ly[i] * ldy + lz[i] * ldz);
                    scale[i] = spot_cone(scale[i], cos_angle, outer, inv_soft, soft);
                }
            }
        }
        for (int i = 0; i < n; i++) {
            const double nx = lb->nx[i], ny = lb->ny[i], nz = lb->nz[i];
            double ndl = nx * lx[i] + ny * ly[i] + nz * lz[i];
            double kd_factor = ndl > 0 ? ndl * scale[i] : 0.0;
            double hx = lx[i] + vx[i], hy = ly[i] + vy[i], hz = lz[i] + vz[i];
            double h2 = hx * hx + hy * hy + hz * hz;
            int hok = (h2 > 0) & (h2 <= 1e300);
            double hinv = 1.0 / sqrt(hok ? h2 : 1.0);
            double ndh = hok ? (nx * hx + ny * hy + nz * hz) * hinv : 1.0;   /* h falls back to n */
            double p = lb->shininess[i];
            double power = exp_poly(p * log_poly(ndh > 0 ? ndh : 1.0));
            power = ndh > 0 ? power : (p == 0 ? 1.0 : 0.0);
            double ks_factor = power * scale[i] * lb->want_specular[i];
            lb->diffuse[0][i] += ir * kd_factor; lb->diffuse[1][i] += ig * kd_factor; lb->diffuse[2][i] += ib * kd_factor;
            lb->specular[0][i] += ir * ks_factor; lb->specular[1][i] += ig * ks_factor; lb->specular[2][i] += ib * ks_factor;
        }
    }
}
