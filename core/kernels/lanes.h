/* Eight float32 lanes in GCC's vector extensions, and the few functions the
 * lane shading needs on them.
 *
 * Only correctly rounded operations are used (+ - * /, sqrt, floor, compares,
 * and fused multiply-add written out as f8_fma; -std=c11 keeps the compiler
 * from contracting anything else), so the AVX2 + FMA build and the baseline
 * build (two SSE halves, fmaf from libm) give bit-identical results. The
 * helpers are always inlined, so each build compiles them for its own target. */
#ifndef TESSERA_LANES_H
#define TESSERA_LANES_H

#include <stdint.h>

#pragma GCC diagnostic ignored "-Wpsabi"   /* f8 by value between inlined helpers: no ABI boundary */

typedef float f8 __attribute__((vector_size(32)));
typedef int32_t i8 __attribute__((vector_size(32)));

#define LANE_INLINE static inline __attribute__((always_inline))

/* A broadcast written as a shuffle: GCC 12 builds the initializer {x, ..., x}
 * from seven inserts inside target("avx2") functions, the shuffle is one vbroadcastss. */
LANE_INLINE f8 f8_set(float x) { return __builtin_shuffle((f8){x}, (i8){0}); }
LANE_INLINE f8 f8_select(i8 mask, f8 a, f8 b) { return (f8)(((i8)a & mask) | ((i8)b & ~mask)); }
/* min and max as x86's minps/maxps define them: the second operand where either is NaN */
LANE_INLINE f8 f8_min(f8 a, f8 b) { return f8_select(a < b, a, b); }
LANE_INLINE f8 f8_max(f8 a, f8 b) { return f8_select(a > b, a, b); }

/* a b + c rounded once: one instruction with FMA, libm's exact fmaf without */
LANE_INLINE f8 f8_fma(f8 a, f8 b, f8 c)
{
    f8 r;
    for (int i = 0; i < 8; i++) r[i] = __builtin_fmaf(a[i], b[i], c[i]);
    return r;
}

LANE_INLINE f8 f8_sqrt(f8 a)
{
    f8 r;
    for (int i = 0; i < 8; i++) r[i] = __builtin_sqrtf(a[i]);
    return r;
}

LANE_INLINE f8 f8_floor(f8 a)
{
    f8 r;
    for (int i = 0; i < 8; i++) r[i] = __builtin_floorf(a[i]);
    return r;
}

/* Bit i set where lane i of the mask is. */
LANE_INLINE unsigned i8_bits(i8 m)
{
    unsigned bits = 0;
    for (int i = 0; i < 8; i++) bits |= (unsigned)(m[i] != 0) << i;
    return bits;
}

/* Eight RGBA pixels from four channel vectors, pixel i at out[4 i]. */
LANE_INLINE void f8_store_rgba(const f8 c[4], float *out)
{
    const i8 lo = {0, 8, 1, 9, 4, 12, 5, 13}, hi = {2, 10, 3, 11, 6, 14, 7, 15};
    const i8 first = {0, 1, 8, 9, 2, 3, 10, 11}, second = {4, 5, 12, 13, 6, 7, 14, 15};
    f8 rg_lo = __builtin_shuffle(c[0], c[1], lo), rg_hi = __builtin_shuffle(c[0], c[1], hi);
    f8 ba_lo = __builtin_shuffle(c[2], c[3], lo), ba_hi = __builtin_shuffle(c[2], c[3], hi);
    f8 p01 = __builtin_shuffle(rg_lo, ba_lo, first), p45 = __builtin_shuffle(rg_lo, ba_lo, second);
    f8 p23 = __builtin_shuffle(rg_hi, ba_hi, first), p67 = __builtin_shuffle(rg_hi, ba_hi, second);
    __builtin_memcpy(out, &p01, 32);
    __builtin_memcpy(out + 8, &p23, 32);
    __builtin_memcpy(out + 16, &p45, 32);
    __builtin_memcpy(out + 24, &p67, 32);
}

/* ln x for x > 0 (below 1e-30 taken as 1e-30: its power is 0 anyway):
 * x = m 2^e, m in [sqrt(1/2), sqrt(2)), ln m = 2 atanh s, s = (m-1)/(m+1),
 * |s| < 0.172: the series to s^11 is within an ulp of float. */
LANE_INLINE f8 f8_log(f8 x)
{
    x = f8_max(x, f8_set(1e-30f));
    i8 bits = (i8)x;
    i8 exponent = ((bits >> 23) & 0xff) - 127;
    f8 m = (f8)((bits & 0x007fffff) | 0x3f800000);
    i8 big = m > f8_set(1.41421356f);
    m = f8_select(big, m * f8_set(0.5f), m);
    f8 e = __builtin_convertvector(exponent - big, f8);   /* big is -1 where true */
    f8 s = (m - f8_set(1.0f)) / (m + f8_set(1.0f)), s2 = s * s, s4 = s2 * s2, s8 = s4 * s4;
    /* Estrin's scheme: three levels of FMAs instead of Horner's five in a row */
    f8 p01 = f8_fma(s2, f8_set(1.0f / 3), f8_set(1.0f));
    f8 p23 = f8_fma(s2, f8_set(1.0f / 7), f8_set(1.0f / 5));
    f8 p45 = f8_fma(s2, f8_set(1.0f / 11), f8_set(1.0f / 9));
    f8 p = f8_fma(s8, p45, f8_fma(s4, p23, p01));
    return f8_set(2.0f) * s * p + e * f8_set(0.693147181f);
}

/* e^y for y <= 88 (below -87 it is 0: no subnormals): y = k ln 2 + r,
 * |r| <= ln2 / 2, Taylor to r^8, 2^k put into the exponent bits. */
LANE_INLINE f8 f8_exp(f8 y)
{
    i8 zero = y < f8_set(-87.0f);
    y = f8_min(f8_max(y, f8_set(-87.0f)), f8_set(88.0f));
    f8 k = f8_floor(y * f8_set(1.44269504f) + f8_set(0.5f));
    f8 r = (y - k * f8_set(0.693359375f)) - k * f8_set(-2.12194440e-4f);
    /* Estrin's scheme: four levels of FMAs instead of Horner's eight in a row */
    f8 r2 = r * r, r4 = r2 * r2, r8 = r4 * r4;
    f8 p01 = f8_fma(r, f8_set(1.0f), f8_set(1.0f)), p23 = f8_fma(r, f8_set(1.0f / 6), f8_set(0.5f));
    f8 p45 = f8_fma(r, f8_set(1.0f / 120), f8_set(1.0f / 24)), p67 = f8_fma(r, f8_set(1.0f / 5040), f8_set(1.0f / 720));
    f8 p03 = f8_fma(r2, p23, p01), p47 = f8_fma(r2, p67, p45);
    f8 p = f8_fma(r8, f8_set(1.0f / 40320), f8_fma(r4, p47, p03));
    i8 scale = (__builtin_convertvector(k, i8) + 127) << 23;
    return f8_select(zero, f8_set(0.0f), p * (f8)scale);
}

/* The colour clamp of shade.h's clamp_color: NaN and negatives to 0, at most COLOR_MAX. */
LANE_INLINE f8 f8_clamp_color(f8 c, float color_max)
{
    return f8_select(c > f8_set(0.0f), f8_min(c, f8_set(color_max)), f8_set(0.0f));
}

/* ---- one formula for the general path and the lanes ----------------------
 * A formula written with + - * /, compares and the operators below reads the
 * same for a double (the general path), a float and an f8 (the lanes):
 * LANE_GENERIC defines it once for each type, and _Generic picks the type's
 * copy where it is called. Each scalar operator is its f8 operator's
 * definition, lane by lane (min and max as minps/maxps: the second operand
 * where either is NaN), so the copies differ only in precision and width. */
LANE_INLINE double d_select(int mask, double a, double b) { return mask ? a : b; }
LANE_INLINE double d_floor(double a) { return __builtin_floor(a); }
LANE_INLINE double d_ceil(double a) { return __builtin_ceil(a); }
LANE_INLINE double d_sqrt(double a) { return __builtin_sqrt(a); }
LANE_INLINE double d_log2(double a) { return __builtin_log2(a); }
LANE_INLINE double d_min(double a, double b) { return a < b ? a : b; }
LANE_INLINE double d_max(double a, double b) { return a > b ? a : b; }
LANE_INLINE float s_select(int mask, float a, float b) { return mask ? a : b; }
LANE_INLINE float s_min(float a, float b) { return a < b ? a : b; }
LANE_INLINE float s_max(float a, float b) { return a > b ? a : b; }

/* log2 x: libm's in double, ln x / ln 2 with f8_log in the lanes */
LANE_INLINE f8 f8_log2(f8 a) { return f8_set(1.44269504f) * f8_log(a); }
LANE_INLINE f8 f8_ceil(f8 a) { return -f8_floor(-a); }

#define lane_select(mask, a, b) _Generic((a), f8: f8_select, float: s_select, default: d_select)(mask, a, b)
#define lane_min(a, b) _Generic((a), f8: f8_min, float: s_min, default: d_min)(a, b)
#define lane_max(a, b) _Generic((a), f8: f8_max, float: s_max, default: d_max)(a, b)
#define lane_floor(a) _Generic((a), f8: f8_floor, default: d_floor)(a)
#define lane_ceil(a) _Generic((a), f8: f8_ceil, default: d_ceil)(a)
#define lane_sqrt(a) _Generic((a), f8: f8_sqrt, default: d_sqrt)(a)
#define lane_log2(a) _Generic((a), f8: f8_log2, default: d_log2)(a)
/* the constant c in the type of x (a broadcast for lanes) */
#define lane_const(x, c) _Generic((x), f8: f8_set((float)(c)), float: (float)(c), default: (double)(c))
/* the largest magnitude x's formulas take as finite, and the value they give
 * where it is exceeded: far past any other (an infinity would need care in
 * the lanes' integer conversions) */
#define lane_huge(x) _Generic((x), f8: f8_set(3.0e38f), float: 3.0e38f, default: 1e300)
#define lane_far(x) _Generic((x), f8: f8_set(3.0e38f), float: 3.0e38f, default: __builtin_inf())

/* LANE_GENERIC(name, F): F(double, double, name_double) and F(f8, float,
 * name_f8), each F(T, S, function) defining `function` on the lane type T
 * whose scalar is S; lane_generic(name, x) is the copy for x's type. */
#define LANE_GENERIC(name, F) F(double, double, name##_double) F(f8, float, name##_f8)
#define lane_generic(name, x) _Generic((x), f8: name##_f8, default: name##_double)

#endif
