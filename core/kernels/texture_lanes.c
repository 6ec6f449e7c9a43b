/* Texture sampling for eight lanes: the conventions of texture.c (row 0 is
 * v = 0, texel (i, j) centred at ((i + .5) / w, (j + .5) / h), D = log2 L
 * for trilinear) with the addressing in lanes and each lane's texels read
 * as one RGBA quad.
 *
 * The uvs arrive with whole periods taken out (lane_setup.c), so float32
 * keeps their fraction and u - floor(u) is exact. */
#include "texture_lanes.h"

typedef float f4 __attribute__((vector_size(16)));

/* The texel coordinate of texture.c's wrap_scaled. */
LANE_INLINE f8 wrap_scaled_lanes(f8 u, f8 size, int wrap)
{
    if (wrap == WRAP_REPEAT) return (u - f8_floor(u)) * size;
    if (wrap == WRAP_MIRROR) return (u - f8_set(2.0f) * f8_floor(u * f8_set(0.5f))) * size;
    return f8_min(f8_max(u * size, f8_set(-2.0f)), size + f8_set(2.0f));
}

/* The texel index of texture.c's wrap_index; -1 outside (CLIP). After
 * wrap_scaled an index lies in [-1, n] (REPEAT) or [-1, 2n] (MIRROR). */
LANE_INLINE i8 wrap_index_lanes(i8 i, i8 n, int wrap)
{
    const i8 zero = {0}, minus_one = zero - 1;   /* {0} zeroes every element */
    if (wrap == WRAP_REPEAT) {
        i = (i8)f8_select(i < zero, (f8)(i + n), (f8)i);
        return (i8)f8_select(i >= n, (f8)(i - n), (f8)i);
    }
    if (wrap == WRAP_EXTEND) {
        i = (i8)f8_select(i < zero, (f8)zero, (f8)i);
        return (i8)f8_select(i >= n, (f8)(n - 1), (f8)i);
    }
    if (wrap == WRAP_MIRROR) {
        i8 n2 = n + n;
        i = (i8)f8_select(i < zero, (f8)(i + n2), (f8)i);
        i = (i8)f8_select(i >= n2, (f8)(i - n2), (f8)i);
        return (i8)f8_select(i >= n, (f8)(n2 - 1 - i), (f8)i);
    }
    return (i8)f8_select((i < zero) | (i >= n), (f8)minus_one, (f8)i);
}

typedef struct {
    i8 texel[4];     /* index of each tap's RGBA in tx->texels / 4, -1: transparent black */
    f8 fx, fy;       /* the bilinear fractions (0 for nearest: tap 0 alone) */
} Taps;

/* The level of each lane: its first texel and size. */
LANE_INLINE void level_lanes(const Textures *tx, i8 level, i8 *offset, i8 *width, i8 *height)
{
    for (int i = 0; i < LANES; i++) {
        const int32_t *lv = tx->level_table + 4 * level[i];
        (*offset)[i] = lv[0]; (*width)[i] = lv[1]; (*height)[i] = lv[2];
    }
}

/* Bilinear taps (nearest: one tap of weight 1) on each lane's level. */
LANE_INLINE void taps_lanes(const Textures *tx, i8 level, f8 u, f8 v, int wrap, int nearest, Taps *taps)
{
    i8 offset, w, h;
    level_lanes(tx, level, &offset, &w, &h);
    f8 wf = __builtin_convertvector(w, f8), hf = __builtin_convertvector(h, f8);
    f8 x = wrap_scaled_lanes(u, wf, wrap), y = wrap_scaled_lanes(v, hf, wrap);
    const i8 minus_one = {-1, -1, -1, -1, -1, -1, -1, -1};
    if (nearest) {
        i8 i = wrap_index_lanes(__builtin_convertvector(f8_floor(x), i8), w, wrap);
        i8 j = wrap_index_lanes(__builtin_convertvector(f8_floor(y), i8), h, wrap);
        i8 outside = (i < 0) | (j < 0);
        taps->texel[0] = (i8)f8_select(outside, (f8)minus_one, (f8)(offset + j * w + i));
        for (int k = 1; k < 4; k++) taps->texel[k] = taps->texel[0];
        taps->fx = taps->fy = f8_set(0.0f);
        return;
    }
    x = x - f8_set(0.5f);
    y = y - f8_set(0.5f);
    f8 x0 = f8_floor(x), y0 = f8_floor(y);
    taps->fx = x - x0;
    taps->fy = y - y0;
    i8 i0 = __builtin_convertvector(x0, i8), j0 = __builtin_convertvector(y0, i8);
    i8 ia = wrap_index_lanes(i0, w, wrap), ib = wrap_index_lanes(i0 + 1, w, wrap);
    i8 ja = wrap_index_lanes(j0, h, wrap), jb = wrap_index_lanes(j0 + 1, h, wrap);
    const i8 i_of[4] = {ia, ib, ia, ib}, j_of[4] = {ja, ja, jb, jb};
    for (int k = 0; k < 4; k++) {
        i8 outside = (i_of[k] < 0) | (j_of[k] < 0);
        taps->texel[k] = (i8)f8_select(outside, (f8)minus_one, (f8)(offset + j_of[k] * w + i_of[k]));
    }
}

/* Lane i's bilinear texel, as lerps: a + f (b - a) returns a texel exactly
 * when the taps agree (a 1 x 1 texture, a flat region). */
LANE_INLINE f4 bilinear_of_lane(const Textures *tx, const Taps *taps, int i)
{
    f4 t[4];
    for (int k = 0; k < 4; k++) {
        int32_t at = taps->texel[k][i];
        if (at < 0) t[k] = (f4){0, 0, 0, 0};
        else __builtin_memcpy(&t[k], tx->texels + 4 * (int64_t)at, sizeof t[k]);
    }
    float fx = taps->fx[i], fy = taps->fy[i];
    f4 top = t[0] + (t[1] - t[0]) * fx, bottom = t[2] + (t[3] - t[2]) * fx;
    return top + (bottom - top) * fy;
}

LANE_INLINE void sample_texture_lanes(const Textures *tx, int texture, int filter, int wrap, f8 u, f8 v,
                                      const f8 duv[4], float lod_bias, unsigned active, f8 rgb[3])
{
    const int first = tx->texture_table[2 * texture], count = tx->texture_table[2 * texture + 1];
    const i8 first8 = (i8){0} + first;
    f4 texel[LANES];
    for (int i = 0; i < LANES; i++) texel[i] = (f4){0, 0, 0, 0};
    active &= i8_bits((u - u == f8_set(0.0f)) & (v - v == f8_set(0.0f)));   /* a non-finite uv samples black */
    Taps taps;
    if (filter != FILTER_TRILINEAR) {
        taps_lanes(tx, first8, u, v, wrap, filter == FILTER_NEAREST, &taps);
        for (int i = 0; i < LANES; i++)
            if ((active >> i) & 1) texel[i] = bilinear_of_lane(tx, &taps, i);
    } else {
        /* D = log2 L, L the longer footprint axis in level-0 texels (texture.c's mip_level) */
        const int32_t *lv0 = tx->level_table + 4 * first;
        f8 w0 = f8_set((float)lv0[1]), h0 = f8_set((float)lv0[2]);
        f8 ux = duv[0] * w0, vx = duv[1] * h0, uy = duv[2] * w0, vy = duv[3] * h0;
        f8 l2 = f8_max(ux * ux + vx * vx, uy * uy + vy * vy);
        f8 top = f8_set((float)(count - 1));
        f8 lod = f8_set(0.5f * 1.44269504f) * f8_log(l2) + f8_set(lod_bias);
        lod = f8_select((l2 != l2) | (l2 > f8_set(3.0e38f)), top, lod);   /* no footprint: the smallest level */
        lod = f8_select(lod > f8_set(0.0f), lod, f8_set(0.0f));           /* also NaN */
        lod = f8_min(lod, top);
        f8 l0 = f8_floor(lod), frac = lod - l0;
        i8 level0 = __builtin_convertvector(l0, i8);
        i8 level1 = level0 + 1;
        level1 = (i8)f8_select(level1 > count - 1, (f8)((i8){0} + (count - 1)), (f8)level1);
        taps_lanes(tx, first8 + level0, u, v, wrap, 0, &taps);
        for (int i = 0; i < LANES; i++)
            if ((active >> i) & 1) texel[i] = bilinear_of_lane(tx, &taps, i);
        unsigned blend = active & i8_bits(frac != f8_set(0.0f));
        if (blend) {
            taps_lanes(tx, first8 + level1, u, v, wrap, 0, &taps);
            for (int i = 0; i < LANES; i++)
                if ((blend >> i) & 1) {
                    f4 b = bilinear_of_lane(tx, &taps, i);
                    texel[i] = texel[i] + (b - texel[i]) * frac[i];
                }
        }
    }
    for (int i = 0; i < LANES; i++)
        for (int c = 0; c < 3; c++) rgb[c][i] = texel[i][c];
}
