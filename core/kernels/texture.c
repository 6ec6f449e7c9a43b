/* Texture sampling: nearest and bilinear on one level, trilinear across the
 * mip pyramid with D = log2 L (the notes). Conventions match core/texture.py:
 * row 0 is v = 0, texel (i, j) is centred at ((i + .5) / w, (j + .5) / h). */
#include <math.h>
#include "texture.h"

/* Integer texel index under the wrap mode; -1 means "outside" (CLIP). */
static inline int wrap_index(int64_t i, int n, int wrap)
{
    switch (wrap) {
    case WRAP_REPEAT: {
        /* after wrap_scaled i is in [-1, n]: a compare instead of a division */
        if (i >= 0 && i < n) return (int)i;
        if (i == -1) return n - 1;
        if (i == n) return 0;
        int64_t m = i % n;
        return (int)(m < 0 ? m + n : m);
    }
    case WRAP_EXTEND: return (int)(i < 0 ? 0 : (i >= n ? n - 1 : i));
    case WRAP_MIRROR: {
        int64_t m = i;
        if (m < 0 || m >= 2 * n) { m = i % (2 * n); if (m < 0) m += 2 * n; }
        return (int)(m >= n ? 2 * n - 1 - m : m);
    }
    default: return (i < 0 || i >= n) ? -1 : (int)i;
    }
}

static inline Texel texel_fetch(const Textures *tx, int level, int i, int j)
{
    Texel t = {0, 0, 0, 0};
    if (i < 0 || j < 0) return t;
    const int32_t *lv = tx->level_table + 4 * level;
    const float *p = tx->texels + 4 * ((int64_t)lv[0] + (int64_t)j * lv[1] + i);
    t.r = p[0]; t.g = p[1]; t.b = p[2]; t.a = p[3];
    return t;
}

static Texel sample_nearest(const Textures *tx, int level, double u, double v, int wrap)
{
    const int32_t *lv = tx->level_table + 4 * level;
    int w = lv[1], h = lv[2];
    int64_t i = (int64_t)floor(wrap_scaled(u, (double)w, wrap)), j = (int64_t)floor(wrap_scaled(v, (double)h, wrap));
    return texel_fetch(tx, level, wrap_index(i, w, wrap), wrap_index(j, h, wrap));
}

static Texel sample_bilinear(const Textures *tx, int level, double u, double v, int wrap)
{
    const int32_t *lv = tx->level_table + 4 * level;
    int w = lv[1], h = lv[2];
    double x = wrap_scaled(u, (double)w, wrap) - 0.5, y = wrap_scaled(v, (double)h, wrap) - 0.5;
    double fx0 = floor(x), fy0 = floor(y);
    double fx = x - fx0, fy = y - fy0;
    int64_t i0 = (int64_t)fx0, j0 = (int64_t)fy0;
    int ia = wrap_index(i0, w, wrap), ib = wrap_index(i0 + 1, w, wrap);
    int ja = wrap_index(j0, h, wrap), jb = wrap_index(j0 + 1, h, wrap);
    Texel t00 = texel_fetch(tx, level, ia, ja), t10 = texel_fetch(tx, level, ib, ja);
    Texel t01 = texel_fetch(tx, level, ia, jb), t11 = texel_fetch(tx, level, ib, jb);
    double w00 = (1 - fx) * (1 - fy), w10 = fx * (1 - fy), w01 = (1 - fx) * fy, w11 = fx * fy;
    Texel r;
    r.r = (float)(w00 * t00.r + w10 * t10.r + w01 * t01.r + w11 * t11.r);
    r.g = (float)(w00 * t00.g + w10 * t10.g + w01 * t01.g + w11 * t11.g);
    r.b = (float)(w00 * t00.b + w10 * t10.b + w01 * t01.b + w11 * t11.b);
    r.a = (float)(w00 * t00.a + w10 * t10.a + w01 * t01.a + w11 * t11.a);
    return r;
}

static Texel sample_trilinear(const Textures *tx, int texture, double u, double v, double lod, int wrap)
{
    int first = tx->texture_table[2 * texture], count = tx->texture_table[2 * texture + 1];
    double frac;
    int l0 = (int)mip_level(lod, (double)(count - 1), &frac);
    int l1 = l0 + 1 < count ? l0 + 1 : count - 1;
    Texel a = sample_bilinear(tx, first + l0, u, v, wrap);
    if (frac == 0) return a;
    Texel b = sample_bilinear(tx, first + l1, u, v, wrap);
    Texel r;
    r.r = (float)((1 - frac) * a.r + frac * b.r);
    r.g = (float)((1 - frac) * a.g + frac * b.g);
    r.b = (float)((1 - frac) * a.b + frac * b.b);
    r.a = (float)((1 - frac) * a.a + frac * b.a);
    return r;
}

/* Anisotropic: the pixel's footprint is an ellipse-like parallelogram whose
 * axes are the screen derivatives. N trilinear probes spread along the major
 * axis cover its length, each at the level of the minor axis, so the long
 * direction is neither blurred (trilinear's max rule) nor aliased. */
static Texel sample_anisotropic(const Textures *tx, int texture, double u, double v, const double duv[4], int wrap,
                                double lod_bias)
{
    const int32_t *lv0 = tx->level_table + 4 * tx->texture_table[2 * texture];
    double major, minor, au, av;
    const double probes = anisotropic_probes(duv, (double)lv0[1], (double)lv0[2], &major, &minor, &au, &av);
    if (!(major < 1e300) || !(minor < 1e300)) return sample_trilinear(tx, texture, u, v, INFINITY, wrap);
    const int n = (int)probes;
    /* a bias shrinks (or grows) the whole footprint: the probes' span with it */
    double scale = exp2(lod_bias);
    au *= scale;
    av *= scale;
    double lod = major > 0 ? log2(major / n) + lod_bias : -INFINITY;
    if (n == 1) return sample_trilinear(tx, texture, u, v, lod, wrap);
    double r = 0, g = 0, b = 0, a = 0;
    for (int i = 0; i < n; i++) {
        double t = probe_offset((double)n, i);
        Texel p = sample_trilinear(tx, texture, u + t * au, v + t * av, lod, wrap);
        r += p.r; g += p.g; b += p.b; a += p.a;
    }
    Texel out = {(float)(r / n), (float)(g / n), (float)(b / n), (float)(a / n)};
    return out;
}

/* Out of line: inlined into its one caller in module.c's translation unit
 * (resolve.c's general path), it made the shade stage 3 % slower. */
__attribute__((noinline)) static Texel sample_texture(const Textures *tx, int texture, int filter, int wrap,
                                                      double u, double v, const double duv[4], double lod_bias)
{
    int first = tx->texture_table[2 * texture];
    if (!isfinite(u) || !isfinite(v)) { Texel zero = {0, 0, 0, 0}; return zero; }
    if (filter == FILTER_NEAREST) return sample_nearest(tx, first, u, v, wrap);
    if (filter == FILTER_BILINEAR) return sample_bilinear(tx, first, u, v, wrap);
    if (filter == FILTER_ANISOTROPIC) return sample_anisotropic(tx, texture, u, v, duv, wrap, lod_bias);
    const int32_t *lv = tx->level_table + 4 * first;
    return sample_trilinear(tx, texture, u, v, mip_lod(duv, (double)lv[1], (double)lv[2], lod_bias), wrap);
}
