/* Texture sampling for eight lanes: the conventions of texture.c (row 0 is
 * v = 0, texel (i, j) centred at ((i + .5) / w, (j + .5) / h), D = log2 L
 * for trilinear, anisotropic probes along the footprint's major axis) with
 * addressing and filtering in lanes.
 *
 * Texels are read for all eight lanes with plain loads and transposed into
 * R, G and B vectors in registers: where every lane's two taps of a row are
 * neighbours (no wrap between them), one 32-byte load per lane and row,
 * else one 16-byte load per tap. On the RGBA layout that is fewer loads than
 * a gather per channel, and the baseline build does the same loads. The
 * blends are lane-wide lerps, the operations of one lane in the same order,
 * so both builds, and every grouping of pixels, give the same bits.
 *
 * The uvs arrive with whole periods taken out (lane_setup.c), so float32
 * keeps their fraction and u - floor(u) is exact. */
#include <math.h>
#include "texture.h"
#include "texture_lanes.h"

typedef float f4 __attribute__((vector_size(16)));
/* unaligned loads of texels, one or two at a time */
typedef float f4_unaligned __attribute__((vector_size(16), aligned(4)));
typedef float f8_unaligned __attribute__((vector_size(32), aligned(4)));

/* x in every lane (as f8_set: one broadcast, not seven inserts) */
LANE_INLINE i8 i8_set(int32_t x) { return __builtin_shuffle((i8){x}, (i8){0}); }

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

/* A bilinear footprint in every lane: tap k is texel[k] (0 1 / 2 3: left
 * right, row a row b). Outside the texture (CLIP) a tap's index is that of
 * a texel inside, and its `inside` mask, clear, makes it black. */
typedef struct {
    i8 texel[4];
    i8 inside[4];    /* all bits set where the tap is a texel (CLIP only) */
    int neighbours;  /* in every lane tap 1 follows tap 0 (and 3 follows 2) in memory */
    f8 fx, fy;       /* the bilinear fractions (nearest: tap 0 alone) */
} Taps;

/* Each lane's level: its first texel and size, read once when the lanes agree (most groups). */
typedef struct { i8 offset, width, height; } Level;

LANE_INLINE Level level_lanes(const Textures *tx, i8 level)
{
    Level r;
    if (i8_bits(level == level[0]) == 0xff) {
        const int32_t *lv = tx->level_table + 4 * level[0];
        r.offset = i8_set(lv[0]); r.width = i8_set(lv[1]); r.height = i8_set(lv[2]);
        return r;
    }
    int32_t offset[LANES], width[LANES], height[LANES];   /* filled as arrays: per-lane vector writes compile to a mess */
    for (int i = 0; i < LANES; i++) {
        const int32_t *lv = tx->level_table + 4 * level[i];
        offset[i] = lv[0]; width[i] = lv[1]; height[i] = lv[2];
    }
    __builtin_memcpy(&r.offset, offset, sizeof offset);
    __builtin_memcpy(&r.width, width, sizeof width);
    __builtin_memcpy(&r.height, height, sizeof height);
    return r;
}

/* Bilinear taps (nearest: tap 0) on each lane's level. */
LANE_INLINE void taps_lanes(const Textures *tx, i8 level, f8 u, f8 v, int wrap, int nearest, Taps *taps)
{
    const Level lv = level_lanes(tx, level);
    const i8 offset = lv.offset, w = lv.width, h = lv.height;
    f8 wf = __builtin_convertvector(w, f8), hf = __builtin_convertvector(h, f8);
    f8 x = wrap_scaled(u, wf, wrap), y = wrap_scaled(v, hf, wrap);
    const i8 zero = {0};
    if (nearest) {
        i8 i = wrap_index_lanes(__builtin_convertvector(f8_floor(x), i8), w, wrap);
        i8 j = wrap_index_lanes(__builtin_convertvector(f8_floor(y), i8), h, wrap);
        taps->inside[0] = (i >= zero) & (j >= zero);
        i = (i8)f8_select(i >= zero, (f8)i, (f8)zero);
        j = (i8)f8_select(j >= zero, (f8)j, (f8)zero);
        taps->texel[0] = offset + j * w + i;
        taps->neighbours = 0;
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
    for (int k = 0; k < 4; k++) taps->inside[k] = (i_of[k] >= zero) & (j_of[k] >= zero);
    ia = (i8)f8_select(ia >= zero, (f8)ia, (f8)zero);
    ib = (i8)f8_select(ib >= zero, (f8)ib, (f8)zero);
    i8 row_a = offset + (i8)f8_select(ja >= zero, (f8)ja, (f8)zero) * w;
    i8 row_b = offset + (i8)f8_select(jb >= zero, (f8)jb, (f8)zero) * w;
    taps->texel[0] = row_a + ia; taps->texel[1] = row_a + ib;
    taps->texel[2] = row_b + ia; taps->texel[3] = row_b + ib;
    taps->neighbours = i8_bits(ib == ia + 1) == 0xff;
}

/* The 4 x 4 transposes within the halves of four registers that each hold
 * lane i's RGBA in their low half and lane i + 4's in their high half. */
LANE_INLINE void transpose_rgb(const f8 quad[4], f8 rgb[3])
{
    const i8 lo = {0, 8, 1, 9, 4, 12, 5, 13}, hi = {2, 10, 3, 11, 6, 14, 7, 15};
    const i8 first = {0, 1, 8, 9, 4, 5, 12, 13}, second = {2, 3, 10, 11, 6, 7, 14, 15};
    f8 rg01 = __builtin_shuffle(quad[0], quad[1], lo), ba01 = __builtin_shuffle(quad[0], quad[1], hi);
    f8 rg23 = __builtin_shuffle(quad[2], quad[3], lo), ba23 = __builtin_shuffle(quad[2], quad[3], hi);
    rgb[0] = __builtin_shuffle(rg01, rg23, first);
    rgb[1] = __builtin_shuffle(rg01, rg23, second);
    rgb[2] = __builtin_shuffle(ba01, ba23, first);
}

/* The texel of each lane's index. The indices are >= 0: read as unsigned
 * they need no sign extension. */
LANE_INLINE const float *texel_at(const float *texels, i8 at, int i)
{
    return texels + 4 * (uint64_t)(uint32_t)at[i];
}

/* R, G and B of texel at[i] in lane i. */
LANE_INLINE void read_rgb_lanes(const float *texels, i8 at, f8 rgb[3])
{
    f8 quad[4];
    for (int i = 0; i < 4; i++) {
        f4 low = *(const f4_unaligned *)texel_at(texels, at, i), high = *(const f4_unaligned *)texel_at(texels, at, i + 4);
        quad[i] = __builtin_shufflevector(low, high, 0, 1, 2, 3, 4, 5, 6, 7);
    }
    transpose_rgb(quad, rgb);
}

/* R, G and B of texels at[i] (left) and at[i] + 1 (right) in lane i: one load of both. */
LANE_INLINE void read_neighbours_lanes(const float *texels, i8 at, f8 left[3], f8 right[3])
{
    f8 pair[8], quad[4];
    for (int i = 0; i < 8; i++) pair[i] = *(const f8_unaligned *)texel_at(texels, at, i);
    for (int i = 0; i < 4; i++) quad[i] = __builtin_shuffle(pair[i], pair[i + 4], (i8){0, 1, 2, 3, 8, 9, 10, 11});
    transpose_rgb(quad, left);
    for (int i = 0; i < 4; i++) quad[i] = __builtin_shuffle(pair[i], pair[i + 4], (i8){4, 5, 6, 7, 12, 13, 14, 15});
    transpose_rgb(quad, right);
}

/* The bilinear texel as lerps, a + f (b - a): a texel exactly when the taps
 * agree (a 1 x 1 texture, a flat region); nearest is tap 0 as it is. */
LANE_INLINE void filter_lanes(const Textures *tx, const Taps *taps, int wrap, int nearest, f8 rgb[3])
{
    const int clip = wrap == WRAP_CLIP;   /* only CLIP has taps outside the texture */
    const int n_taps = nearest ? 1 : 4;
    f8 t[4][3];
    if (taps->neighbours) {
        read_neighbours_lanes(tx->texels, taps->texel[0], t[0], t[1]);
        read_neighbours_lanes(tx->texels, taps->texel[2], t[2], t[3]);
    } else {
        for (int k = 0; k < n_taps; k++) read_rgb_lanes(tx->texels, taps->texel[k], t[k]);
    }
    if (clip)
        for (int k = 0; k < n_taps; k++)
            for (int c = 0; c < 3; c++) t[k][c] = (f8)((i8)t[k][c] & taps->inside[k]);
    if (nearest) {
        for (int c = 0; c < 3; c++) rgb[c] = t[0][c];
        return;
    }
    for (int c = 0; c < 3; c++) {
        f8 top = t[0][c] + (t[1][c] - t[0][c]) * taps->fx, bottom = t[2][c] + (t[3][c] - t[2][c]) * taps->fx;
        rgb[c] = top + (bottom - top) * taps->fy;
    }
}

/* texture.c's sample_trilinear at each lane's lod. */
LANE_INLINE void trilinear_lanes(const Textures *tx, int first, int count, f8 u, f8 v, f8 lod, int wrap, f8 rgb[3])
{
    const i8 first8 = i8_set(first), last = i8_set(count - 1);
    f8 frac;
    i8 level0 = __builtin_convertvector(mip_level(lod, (float)(count - 1), &frac), i8);
    i8 level1 = level0 + 1;
    level1 = (i8)f8_select(level1 > last, (f8)last, (f8)level1);
    Taps taps;
    taps_lanes(tx, first8 + level0, u, v, wrap, 0, &taps);
    filter_lanes(tx, &taps, wrap, 0, rgb);
    i8 blend = frac != f8_set(0.0f);
    if (!i8_bits(blend)) return;   /* integer lods (magnified, or the top level): one level */
    f8 b[3];
    taps_lanes(tx, first8 + level1, u, v, wrap, 0, &taps);
    filter_lanes(tx, &taps, wrap, 0, b);
    for (int c = 0; c < 3; c++) rgb[c] = f8_select(blend, rgb[c] + (b[c] - rgb[c]) * frac, rgb[c]);
}

/* texture.c's sample_anisotropic: per lane, n = min(ceil(major / minor),
 * MAX_ANISOTROPY) trilinear probes at (i + .5) / n - .5 of the major axis,
 * each at the level of major / n, averaged. A group runs as many probes as
 * its largest n; a lane takes part in the first n of them. */
LANE_INLINE void anisotropic_lanes(const Textures *tx, int first, int count, f8 u, f8 v, const f8 duv[4],
                                   float lod_bias, int wrap, f8 rgb[3])
{
    const int32_t *lv0 = tx->level_table + 4 * first;
    const f8 zero = f8_set(0.0f), one = f8_set(1.0f);
    f8 major, minor, au, av;
    f8 n = anisotropic_probes(duv, (float)lv0[1], (float)lv0[2], &major, &minor, &au, &av);
    /* float32 overflows where double does not, but past 2^127 texels the lod is the top level either way */
    i8 no_footprint = ~((major <= f8_set(3.0e38f)) & (minor <= f8_set(3.0e38f)));
    n = f8_select(no_footprint, one, n);
    const f8 scale = f8_set((float)exp2((double)lod_bias));   /* a bias scales the footprint, the probes' span with it */
    au = au * scale;
    av = av * scale;
    f8 lod = f8_log2(major / n) + f8_set(lod_bias);
    lod = f8_select(major > zero, lod, zero);   /* no extent: level 0, as -inf clamps to it */
    lod = f8_select(no_footprint, f8_set(3.0e38f), lod);
    const i8 n_lanes = __builtin_convertvector(n, i8);
    int probes = 1;
    for (int i = 0; i < LANES; i++) probes = n_lanes[i] > probes ? n_lanes[i] : probes;
    if (probes == 1) {
        trilinear_lanes(tx, first, count, u, v, lod, wrap, rgb);
        return;
    }
    f8 sum[3] = {zero, zero, zero};
    const i8 one_probe = n_lanes == 1;
    for (int p = 0; p < probes; p++) {
        f8 t = probe_offset(n, p);
        f8 pu = f8_select(one_probe, u, u + t * au), pv = f8_select(one_probe, v, v + t * av);
        /* a probe past float32's range has no texel (double keeps it; such a footprint is all one texel) */
        i8 probing = (n_lanes > p) & (pu - pu == zero) & (pv - pv == zero);
        pu = f8_select(probing, pu, u);
        pv = f8_select(probing, pv, v);
        f8 texel[3];
        trilinear_lanes(tx, first, count, pu, pv, lod, wrap, texel);
        for (int c = 0; c < 3; c++) sum[c] = sum[c] + f8_select(probing, texel[c], zero);
    }
    for (int c = 0; c < 3; c++) rgb[c] = sum[c] / n;
}

LANE_INLINE void sample_lanes(const Textures *tx, int texture, int filter, int wrap, f8 u, f8 v,
                              const f8 duv[4], float lod_bias, unsigned active, f8 rgb[3])
{
    const int first = tx->texture_table[2 * texture], count = tx->texture_table[2 * texture + 1];
    const i8 zero = {0}, bit = {1, 2, 4, 8, 16, 32, 64, 128};
    i8 live = ((i8_set((int32_t)active) & bit) != zero) & (u - u == f8_set(0.0f)) & (v - v == f8_set(0.0f));
    const unsigned live_bits = i8_bits(live);
    for (int c = 0; c < 3; c++) rgb[c] = f8_set(0.0f);
    if (!live_bits) return;   /* a non-finite uv samples black */
    /* the other lanes sample where a live one does: every index is a texel's, and the lanes agree more often */
    f8 d[4] = {duv[0], duv[1], duv[2], duv[3]};
    if (live_bits != 0xff) {
        const int some = __builtin_ctz(live_bits);
        u = f8_select(live, u, f8_set(u[some]));
        v = f8_select(live, v, f8_set(v[some]));
        for (int k = 0; k < 4; k++) d[k] = f8_select(live, d[k], f8_set(d[k][some]));
    }
    if (filter == FILTER_NEAREST || filter == FILTER_BILINEAR) {
        const int nearest = filter == FILTER_NEAREST;
        Taps taps;
        taps_lanes(tx, i8_set(first), u, v, wrap, nearest, &taps);
        filter_lanes(tx, &taps, wrap, nearest, rgb);
    } else if (filter == FILTER_ANISOTROPIC) {
        anisotropic_lanes(tx, first, count, u, v, d, lod_bias, wrap, rgb);
    } else {
        const int32_t *lv0 = tx->level_table + 4 * first;
        trilinear_lanes(tx, first, count, u, v, mip_lod(d, (float)lv0[1], (float)lv0[2], lod_bias), wrap, rgb);
    }
    for (int c = 0; c < 3; c++) rgb[c] = (f8)((i8)rgb[c] & live);
}
