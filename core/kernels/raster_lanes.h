/* The block rasterizer's lane loops (raster_blocks.c), included once per
 * build: LANES_NAME(name) names this build's copy, LANES_INLINE carries its
 * target, LANES_TO_F64 and LANES_SPLAT_* are its int32 -> double conversion
 * of 4 lanes, its broadcasts and its select by mask (GCC's generic vector
 * code does each in several instructions where AVX2 has one). */

/* The depth keys of 8 lanes: the scalar path's expression, 4 doubles at a
 * time. The weights are E_k = v_k - bias_k (exact in int32: |v_k| <= 2^30),
 * plus o_k when the block has offsets (`offsets`, a constant in each copy). */
LANES_INLINE f32x8 LANES_NAME(lane_keys)(const BlockTriangle *r, const i32x8 v[3], const f64x4 base[3], const int offsets)
{
    f64x4 lo[3], hi[3];
    for (int k = 0; k < 3; k++) {
        i32x8 e = offsets ? v[k] : v[k] - r->bias[k];
        lo[k] = LANES_TO_F64(low_half(e));
        hi[k] = LANES_TO_F64(high_half(e));
        if (offsets) { lo[k] += base[k]; hi[k] += base[k]; }
    }
    f32x4 a = __builtin_convertvector(depth_plane(lo, r->d, r->inv_area2), f32x4);
    f32x4 b = __builtin_convertvector(depth_plane(hi, r->d, r->inv_area2), f32x4);
    return __builtin_shufflevector(a, b, 0, 1, 2, 3, 4, 5, 6, 7);
}

/* Rows [y0, y1) of the block whose pixel columns start at X0 and span `w`
 * (a multiple of group_px), only pixels in [x0, x1) written. */
LANES_INLINE void LANES_NAME(run_block_vectors)(const RasterLanes *l, const BlockTriangle *r, int64_t X0, int w, int y0, int y1,
                                     int x0, int x1, const int64_t o[3], int partial, int tx0, int ty0,
                                     float *depth, int32_t *ids, int32_t *coverage, LaneCounts *n, const int vectors,
                                     const int offsets)
{
    f64x4 base[3];
    int64_t corner[3];
    for (int k = 0; k < 3; k++) {
        base[k] = splat_f64((double)(o[k] - r->e.bias[k]));
        corner[k] = r->e.a[k] * (X0 << SUBPIXEL_BITS) + r->e.b[k] * ((int64_t)y0 << SUBPIXEL_BITS) + r->e.c[k] - o[k];
    }
    const int groups = w >> l->group_shift, S = l->samples;
    const i32x8 before = LANES_SPLAT_I32(x0 - 1), after = LANES_SPLAT_I32(x1);
    if (partial) {
        int c0 = x0 > X0 ? x0 : (int)X0, c1 = x1 < X0 + w ? x1 : (int)X0 + w;
        n->tested += (int64_t)(y1 - y0) * (c1 - c0) * S;
    }
    for (int py = y0; py < y1; py++) {
        u32x8 row[2][3];
        for (int k = 0; k < 3; k++) {
            for (int h = 0; h < vectors; h++) row[h][k] = LANES_SPLAT_U32((uint32_t)corner[k]) + r->offset[h][k];
            corner[k] += r->e.b[k] << SUBPIXEL_BITS;
        }
        int64_t at = ((int64_t)(py - ty0) * TILE_SIZE + (X0 - tx0)) * S;
        for (int g = 0; g < groups; g++) {
            i32x8 px = LANES_SPLAT_I32((int32_t)X0 + g * l->group_px) + l->lane_px;
            i32x8 columns = (px > before) & (after > px);
            for (int h = 0; h < vectors; h++, at += LANES) {
                i32x8 v[3] = {(i32x8)row[h][0], (i32x8)row[h][1], (i32x8)row[h][2]};
                for (int k = 0; k < 3; k++) row[h][k] += r->group_step[k];
                i32x8 inside = edges_inside(v[0], v[1], v[2]) & columns;
                if (SKIP_EMPTY_VECTORS && !any_lane(inside)) continue;
                f32x8 key = LANES_NAME(lane_keys)(r, v, base, offsets);
                f32x8 old;
                i32x8 old_id, cov;
                memcpy(&old, depth + at, sizeof old);
                memcpy(&old_id, ids + at, sizeof old_id);
                i32x8 nearer = (key > old) & inside;
                i32x8 new_depth = LANES_SELECT(nearer, (i32x8)key, (i32x8)old);
                i32x8 new_id = LANES_SELECT(nearer, r->id, old_id);
                memcpy(depth + at, &new_depth, sizeof new_depth);
                memcpy(ids + at, &new_id, sizeof new_id);
                n->written += nearer;
                if (coverage) {
                    memcpy(&cov, coverage + at, sizeof cov);
                    cov -= inside;
                    memcpy(coverage + at, &cov, sizeof cov);
                }
            }
        }
    }
}

/* run_block_vectors with the vectors per group a constant in each copy. */
LANES_INLINE void LANES_NAME(run_block)(const RasterLanes *l, const BlockTriangle *r, int64_t X0, int w, int y0, int y1,
                             int x0, int x1, const int64_t o[3], int partial, int tx0, int ty0,
                             float *depth, int32_t *ids, int32_t *coverage, LaneCounts *n)
{
    const int offsets = (o[0] | o[1] | o[2]) != 0;
#define RUN(vectors, offsets) \
    LANES_NAME(run_block_vectors)(l, r, X0, w, y0, y1, x0, x1, o, partial, tx0, ty0, depth, ids, coverage, n, vectors, offsets)
    if (l->group_vectors == 1) { if (offsets) RUN(1, 1); else RUN(1, 0); }
    else { if (offsets) RUN(2, 1); else RUN(2, 0); }
#undef RUN
}


LANES_INLINE void LANES_NAME(rasterize_triangle_blocks_body)(const KernelFrame *f, const RasterLanes *l, int32_t t,
                                                  int tx0, int ty0, int tx1, int ty1,
                                                  float *depth, int32_t *ids, int32_t *coverage, int64_t *stats)
{
    const int32_t *xy = f->tri.xy + 6 * (int64_t)t;
    const int32_t *bb = f->tri.bbox + 4 * (int64_t)t;
    const float *dz = f->tri.depth + 3 * (int64_t)t;
    int x0 = bb[0] > tx0 ? bb[0] : tx0, x1 = bb[2] < tx1 ? bb[2] : tx1;
    int y0 = bb[1] > ty0 ? bb[1] : ty0, y1 = bb[3] < ty1 ? bb[3] : ty1;
    if (x0 >= x1 || y0 >= y1) return;

    BlockTriangle r;
    edge_setup(xy, &r.e);
    for (int k = 0; k < 3; k++) {
        int64_t a = r.e.a[k] < 0 ? -r.e.a[k] : r.e.a[k], b = r.e.b[k] < 0 ? -r.e.b[k] : r.e.b[k];
        if (a + b > LANE_EDGE_MAX) {
            rasterize_triangle_scalar(f, t, tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
            return;
        }
    }
    const int S = l->samples, gp = l->group_px;
    const int32_t *sxy = f->sample_xy;
    for (int k = 0; k < 3; k++) {
        /* |a_k|, |b_k| <= 2^18 and sample offsets <= 2^8: these fit 32 bits */
        const int32_t a = (int32_t)r.e.a[k], b = (int32_t)r.e.b[k], bias = (int32_t)r.e.bias[k];
        int32_t lo = a * sxy[0] + b * sxy[1], hi = lo;
        for (int s = 1; s < S; s++) {
            int32_t v = a * sxy[2 * s] + b * sxy[2 * s + 1];
            lo = v < lo ? v : lo;
            hi = v > hi ? v : hi;
        }
        r.sample_lo[k] = lo + bias;
        r.sample_hi[k] = hi + bias;
        for (int h = 0; h < l->group_vectors; h++)
            r.offset[h][k] = (u32x8)(LANES_SPLAT_I32(a) * l->lane_x[h] + LANES_SPLAT_I32(b) * l->lane_y[h] + LANES_SPLAT_I32(bias));
        r.group_step[k] = LANES_SPLAT_U32((uint32_t)(a * (gp << SUBPIXEL_BITS)));
        r.d[k] = splat_f64(dz[k]);
        r.bias[k] = LANES_SPLAT_I32(bias);
    }
    r.inv_area2 = splat_f64(r.e.inv_area2);
    r.id = LANES_SPLAT_I32(t);

    LaneCounts n = {0, LANES_SPLAT_I32(0)};
    int64_t o[3];
    /* columns of whole groups, counted from the tile buffer's first column */
    const int gx0 = tx0 + ((x0 - tx0) & -gp);
    const int gx1 = tx0 + ((x1 - tx0 + gp - 1) & -gp);
    if (gx1 - gx0 <= COARSE_BLOCK && y1 - y0 <= COARSE_BLOCK) {
        /* a small box is one block: most triangles of a dense mesh */
        int c = classify_block(&r, gx0, y0, gx1 - gx0, y1 - y0, o);
        if (c) LANES_NAME(run_block)(l, &r, gx0, gx1 - gx0, y0, y1, x0, x1, o, c == 2, tx0, ty0, depth, ids, coverage, &n);
    } else {
        const int fw = l->fine_w;
        for (int cy = ty0 + ((y0 - ty0) & -COARSE_BLOCK); cy < y1; cy += COARSE_BLOCK)
            for (int cx = tx0 + ((x0 - tx0) & -COARSE_BLOCK); cx < x1; cx += COARSE_BLOCK) {
                int rows0 = cy > y0 ? cy : y0, rows1 = cy + COARSE_BLOCK < y1 ? cy + COARSE_BLOCK : y1;
                int c = classify_block(&r, cx, cy, COARSE_BLOCK, COARSE_BLOCK, o);
                if (c == 1)
                    LANES_NAME(run_block)(l, &r, cx, COARSE_BLOCK, rows0, rows1, x0, x1, o, 0, tx0, ty0, depth, ids, coverage, &n);
                if (c != 2) continue;
                for (int fy = cy; fy < rows1; fy += FINE_BLOCK_H) {
                    if (fy + FINE_BLOCK_H <= rows0) continue;
                    int f0 = fy > rows0 ? fy : rows0, f1 = fy + FINE_BLOCK_H < rows1 ? fy + FINE_BLOCK_H : rows1;
                    for (int fx = cx; fx < cx + COARSE_BLOCK && fx < x1; fx += fw) {
                        if (fx + fw <= x0) continue;
                        int fc = classify_block(&r, fx, fy, fw, FINE_BLOCK_H, o);
                        if (fc) LANES_NAME(run_block)(l, &r, fx, fw, f0, f1, x0, x1, o, fc == 2, tx0, ty0, depth, ids, coverage, &n);
                    }
                }
            }
    }
    stats[S_SAMPLES_TESTED] += n.tested;
    stats[S_SAMPLES_WRITTEN] -= lane_sum(n.written);
}
