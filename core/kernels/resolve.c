/* Shading from the visibility buffer, and the resolve.
 *
 * Rasterization leaves each sample with a triangle id. Here every pixel groups
 * its samples by triangle and shades each triangle once: at the pixel centre
 * if the triangle covers every sample (as D3D's centroid rule has it; the 16x
 * pattern's own centroid is 1/32 px off the centre, which shifted every mip
 * footprint), else at the centroid of the samples it covers (always inside
 * the triangle, so attributes never extrapolate). The pixel is the
 * coverage-weighted mean (box resolve).
 * Without anti-aliasing there is one sample at the pixel centre and this is
 * plain per-pixel shading.
 * The data passes (depth, normal, uv, ids) of an anti-aliased edge pixel show
 * the surface through the pixel centre, as a ray tracer's first hit does: the
 * nearest of the pixel's triangles whose area holds the centre, evaluated
 * there. A centroid is off the centre by up to half a pixel, and the depth
 * of a steep surface there differs from the centre ray's by as much as the
 * surface moves in half a pixel. When none of them holds the centre (it lies
 * in a triangle no sample hit, or off a silhouette), the triangle covering
 * most samples gives its point nearest the centre. */
#include <math.h>
#include <stddef.h>
#include <string.h>
#include "resolve.h"
#include "texture.h"

/* Everything of a point's shading but per-pixel (Phong) lighting, which, when
 * the point needs it, is left to a LightBatch: its position, normal and
 * material go into row `slot` of `lb`. */
static void shade_point(const KernelFrame *f, const TriangleSetup *ts, double sx, double sy, ShadedPoint *out,
                        LightBatch *lb, int slot)
{
    const int32_t t = ts->t;
    const Corners *c = &f->corners;
    const int64_t orig = f->tri.orig[t];
    const float *mat = f->materials + (int64_t)MATERIAL_STRIDE * c->material[orig];
    const int texture = f->ip[P_HAS_TEXTURES] ? (int)mat[MAT_TEXTURE] : -1;
    const int filter = (int)mat[MAT_FILTER];
    const int want_derivatives = texture >= 0 && (filter >= FILTER_TRILINEAR || !f->ip[P_SKIP_UNUSED]);
    const int lit = f->ip[P_LIGHTING] == LIGHTING_BLINN_PHONG;
    const int shading = f->ip[P_SHADING];
    const double facing = f->ip[P_TWO_SIDED] ? c->facing[orig] : 1.0;

    Barycentrics b;
    perspective_barycentrics(f, ts, sx, sy, want_derivatives, &b);

    double kd[3] = {mat[MAT_KD], mat[MAT_KD + 1], mat[MAT_KD + 2]};
    if (f->ip[P_HAS_COLORS]) {
        double col[3];
        interpolate(c->color + 9 * orig, 3, b.w, 3, col);
        for (int k = 0; k < 3; k++) kd[k] *= col[k];
    }
    double uv[2] = {0, 0};
    if (texture >= 0 || f->ip[P_PASS_UV]) interpolate(c->uv + 6 * orig, 2, b.w, 2, uv);
    if (texture >= 0) {
        double duv[4] = {0, 0, 0, 0};   /* du/dx, dv/dx, du/dy, dv/dy */
        if (want_derivatives) {
            const float *cuv = c->uv + 6 * orig;
            for (int j = 0; j < 3; j++) {
                duv[0] += b.dwdx[j] * cuv[2 * j];
                duv[1] += b.dwdx[j] * cuv[2 * j + 1];
                duv[2] += b.dwdy[j] * cuv[2 * j];
                duv[3] += b.dwdy[j] * cuv[2 * j + 1];
            }
        }
        Texel tx = sample_texture(&f->textures, texture, filter, (int)mat[MAT_WRAP], uv[0], uv[1], duv,
                                  f->fp[F_LOD_BIAS]);
        kd[0] *= tx.r; kd[1] *= tx.g; kd[2] *= tx.b;
    }

    double P[3] = {0, 0, 0};
    const int need_position = (lit && shading == SHADING_PHONG) || f->ip[P_PASS_DEPTH];
    if (need_position) interpolate(c->position + 9 * orig, 3, b.w, 3, P);
    Vec3 n = v3(0, 0, 0);
    const int need_normal = (lit && shading == SHADING_PHONG) || f->ip[P_PASS_NORMAL];
    if (need_normal) {
        double nn[3];
        if (shading == SHADING_FLAT) {
            const float *fn = c->face_normal + 3 * orig;
            nn[0] = fn[0]; nn[1] = fn[1]; nn[2] = fn[2];
        } else {
            interpolate(c->normal + 9 * orig, 3, b.w, 3, nn);
        }
        const float *fn = c->face_normal + 3 * orig;
        n = v3_scale(v3_normalize_or(v3(nn[0], nn[1], nn[2]), v3_load(fn)), facing);
    }

    out->batched = 0;
    if (!lit) {
        for (int k = 0; k < 3; k++) out->color[k] = kd[k] + mat[MAT_EMISSION + k];
    } else {
        double diffuse[3] = {0, 0, 0}, specular[3] = {0, 0, 0};
        const int want_specular = mat[MAT_HAS_SPECULAR] != 0 || !f->ip[P_SKIP_UNUSED];
        if (shading == SHADING_PHONG) {
            if (f->ip[P_N_LIGHTS] > 0) {
                out->batched = 1;
                lb->px[slot] = P[0]; lb->py[slot] = P[1]; lb->pz[slot] = P[2];
                lb->nx[slot] = n.x; lb->ny[slot] = n.y; lb->nz[slot] = n.z;
                lb->shininess[slot] = mat[MAT_SHININESS];
                lb->want_specular[slot] = want_specular ? 1.0 : 0.0;
            }
        } else if (f->ip[P_N_LIGHTS] == 0) {
            /* no light loop ran in setup either: nothing to interpolate */
        } else if (shading == SHADING_GOURAUD) {
            double terms[6];
            interpolate(c->light + 18 * orig, 6, b.w, 6, terms);
            for (int k = 0; k < 3; k++) { diffuse[k] = terms[k]; specular[k] = terms[3 + k]; }
        } else {
            const float *fl = c->face_light + 6 * orig;
            for (int k = 0; k < 3; k++) { diffuse[k] = fl[k]; specular[k] = fl[3 + k]; }
        }
        const int ka_follows = mat[MAT_KA_FOLLOWS_KD] != 0;
        for (int k = 0; k < 3; k++) {
            double ka = ka_follows ? kd[k] : mat[MAT_KA + k];
            out->base[k] = ka * f->fp[F_AMBIENT + k] + mat[MAT_EMISSION + k];
            out->kd[k] = kd[k];
            out->ks[k] = mat[MAT_KS + k];
            out->color[k] = out->base[k] + kd[k] * diffuse[k] + mat[MAT_KS + k] * specular[k];
        }
    }
    out->normal[0] = n.x; out->normal[1] = n.y; out->normal[2] = n.z;
    out->uv[0] = uv[0]; out->uv[1] = uv[1];
    out->alpha = mat[MAT_HOLDOUT] != 0 ? 0.0 : 1.0;
    out->depth = 0;
    if (f->ip[P_PASS_DEPTH]) {
        const float *rz = f->fp + F_VIEW_ROW_Z;
        out->depth = -(rz[0] * P[0] + rz[1] * P[1] + rz[2] * P[2] + rz[3]);
    }
}

static inline int wants_data_passes(const KernelFrame *f)
{
    return f->ip[P_PASS_DEPTH] || f->ip[P_PASS_NORMAL] || f->ip[P_PASS_UV] || f->ip[P_PASS_MESH_INDEX];
}

/* The depth, normal and uv of triangle t's surface point seen through the
 * pixel centre (cx, cy); 0 when `inside` asks for the centre to lie in the
 * triangle and it does not (else the triangle's point nearest the centre, as
 * for any sample outside the exact triangle: no attribute extrapolates).
 * Two-sided facing flips the normal as shading does. */
static int centre_values(const KernelFrame *f, PixelBatch *pb, int32_t t, double cx, double cy, int inside,
                         ShadedPoint *out)
{
    TriangleSetup own, *ts = &pb->cache[t & (TRIANGLE_CACHE - 1)];
    if (ts->t != t) { triangle_setup(f, t, &own); ts = &own; }
    Barycentrics b;
    if (inside) {
        if (!weights_inside(f, ts, cx, cy, &b)) return 0;
    } else {
        perspective_barycentrics(f, ts, cx, cy, 0, &b);
    }
    const Corners *c = &f->corners;
    const int64_t orig = f->tri.orig[t];
    double P[3];
    interpolate(c->position + 9 * orig, 3, b.w, 3, P);
    const float *rz = f->fp + F_VIEW_ROW_Z;
    out->depth = -(rz[0] * P[0] + rz[1] * P[1] + rz[2] * P[2] + rz[3]);
    const float *fn = c->face_normal + 3 * orig;
    double nn[3] = {fn[0], fn[1], fn[2]};
    if (f->ip[P_SHADING] != SHADING_FLAT) interpolate(c->normal + 9 * orig, 3, b.w, 3, nn);
    const double facing = f->ip[P_TWO_SIDED] ? c->facing[orig] : 1.0;
    Vec3 n = v3_scale(v3_normalize_or(v3(nn[0], nn[1], nn[2]), v3_load(fn)), facing);
    out->normal[0] = n.x; out->normal[1] = n.y; out->normal[2] = n.z;
    out->uv[0] = out->uv[1] = 0;
    if (f->ip[P_PASS_UV]) interpolate(c->uv + 6 * orig, 2, b.w, 2, out->uv);
    return 1;
}

/* The point of pixel p whose data passes the pixel shows (see the top of the
 * file), and in *centre its values at the centre. */
static int data_point(const KernelFrame *f, PixelBatch *pb, int p, int main_index, ShadedPoint *centre)
{
    const double cx = pb->px[p] + 0.5, cy = pb->py[p] + 0.5;
    int chosen = -1;
    ShadedPoint candidate;
    for (int i = pb->first[p]; i < pb->first[p + 1]; i++) {
        if (!centre_values(f, pb, pb->tri[i], cx, cy, 1, &candidate)) continue;
        if (chosen < 0 || candidate.depth < centre->depth) { chosen = i; *centre = candidate; }
    }
    if (chosen >= 0) return chosen;
    centre_values(f, pb, pb->tri[main_index], cx, cy, 0, centre);
    return main_index;
}

/* Shade the batch's points, light them, then resolve its pixels into the
 * frame's outputs. On a dense mesh every point has its own triangle, whose
 * records are far apart in memory: they are all asked for first (prefetch),
 * so the misses overlap instead of coming one after another. */
static void resolve_batch(const KernelFrame *f, PixelBatch *pb)
{
    const int samples = f->ip[P_SAMPLES];
    const int W = f->ip[P_WIDTH], H = f->ip[P_HEIGHT];
    const float *bg = f->fp + F_BACKGROUND;
    const Corners *c = &f->corners;
    for (int i = 0; i < pb->points; i++) {
        int32_t t = pb->tri[i];
        __builtin_prefetch(f->tri.screen + 6 * (int64_t)t);
        __builtin_prefetch(f->tri.inv_w + 3 * (int64_t)t);
        __builtin_prefetch(f->tri.orig + t);
    }
    for (int i = 0; i < pb->points; i++) {
        int64_t orig = f->tri.orig[pb->tri[i]];
        __builtin_prefetch(c->position + 9 * orig);
        __builtin_prefetch(c->normal + 9 * orig);
        __builtin_prefetch(c->normal + 9 * orig + 8);
    }
    for (int i = 0; i < pb->points; i++) {
        TriangleSetup *ts = &pb->cache[pb->tri[i] & (TRIANGLE_CACHE - 1)];
        if (ts->t != pb->tri[i]) triangle_setup(f, pb->tri[i], ts);
        shade_point(f, ts, pb->sx[i], pb->sy[i], &pb->point[i], &pb->light, i);
    }
    int any = 0;
    for (int i = 0; i < pb->points && !any; i++) any = pb->point[i].batched;
    if (any) {
        pb->light.n = pb->points;
        light_terms_batch(f, &pb->light);
        for (int i = 0; i < pb->points; i++) {
            ShadedPoint *sp = &pb->point[i];
            if (!sp->batched) continue;
            for (int k = 0; k < 3; k++)
                sp->color[k] = sp->base[k] + sp->kd[k] * pb->light.diffuse[k][i] + sp->ks[k] * pb->light.specular[k][i];
        }
    }
    const int wants_data = wants_data_passes(f);
    for (int p = 0; p < pb->pixels; p++) {
        double rgba[4] = {0, 0, 0, 0};
        const ShadedPoint *main_point = NULL;
        int main_count = 0, main_index = -1;
        for (int i = pb->first[p]; i < pb->first[p + 1]; i++) {
            double weight = (double)pb->count[i] / samples;
            /* A holdout point's colour and alpha are both zero: premultiplied, it is a hole. */
            weight *= pb->point[i].alpha;
            for (int k = 0; k < 3; k++) rgba[k] += weight * pb->point[i].color[k];
            rgba[3] += weight;
            if (pb->count[i] > main_count) { main_count = pb->count[i]; main_point = &pb->point[i]; main_index = i; }
        }
        double empty = (double)(samples - pb->covered[p]) / samples;
        for (int k = 0; k < 4; k++) rgba[k] += empty * bg[k];
        int64_t o = (int64_t)(H - 1 - pb->py[p]) * W + pb->px[p];
        float *oc = f->out_color + 4 * o;
        for (int k = 0; k < 4; k++) oc[k] = clamp_color(rgba[k]);
        ShadedPoint centre;
        if (main_point && main_count != samples && wants_data) {
            main_index = data_point(f, pb, p, main_index, &centre);
            main_point = &centre;
        }
        if (f->ip[P_PASS_DEPTH]) f->out_depth[o] = main_point ? (float)main_point->depth : INFINITY;
        if (f->ip[P_PASS_NORMAL])
            for (int k = 0; k < 3; k++) f->out_normal[3 * o + k] = main_point ? (float)main_point->normal[k] : 0.0f;
        if (f->ip[P_PASS_UV])
            for (int k = 0; k < 2; k++) f->out_uv[2 * o + k] = main_point ? (float)main_point->uv[k] : 0.0f;
        if (f->ip[P_PASS_MESH_INDEX])
            f->out_mesh_index[o] = main_point ? c->mesh[f->tri.orig[pb->tri[main_index]]] : MESH_NONE;
    }
    pb->pixels = pb->points = 0;
    pb->first[0] = 0;
}

/* Pixels [px0, px1) of row py, which no triangle covers: the background, and
 * the passes' empty values (a quarter of a typical frame or more: one colour
 * clamped once and copied, not a pixel at a time through the clamp). */
static void write_background(const KernelFrame *f, int px0, int px1, int py)
{
    const int W = f->ip[P_WIDTH], H = f->ip[P_HEIGHT];
    const int64_t o = (int64_t)(H - 1 - py) * W + px0;
    const int n = px1 - px0;
    float bg[4];
    for (int k = 0; k < 4; k++) bg[k] = clamp_color(f->fp[F_BACKGROUND + k]);
    float *color = f->out_color + 4 * o;
    for (int i = 0; i < n; i++) __builtin_memcpy(color + 4 * i, bg, sizeof bg);
    if (f->ip[P_PASS_DEPTH])
        for (int i = 0; i < n; i++) f->out_depth[o + i] = INFINITY;
    if (f->ip[P_PASS_NORMAL]) memset(f->out_normal + 3 * o, 0, (size_t)n * 3 * sizeof(float));
    if (f->ip[P_PASS_UV]) memset(f->out_uv + 2 * o, 0, (size_t)n * 2 * sizeof(float));
    if (f->ip[P_PASS_MESH_INDEX])
        for (int i = 0; i < n; i++) f->out_mesh_index[o + i] = MESH_NONE;
}

/* Queue pixel (px, py) on the general path: its n_uniq triangles, each shaded
 * at the pixel centre when it covers every sample, else at the centroid of
 * the samples it covers. */
static void push_general(const KernelFrame *f, PixelBatch *pb, int px, int py, int n_uniq, const int32_t *uniq,
                         const int *count, const int *sum_x, const int *sum_y, int covered)
{
    const int samples = f->ip[P_SAMPLES];
    if (pb->points + n_uniq > LIGHT_BATCH || pb->pixels == LIGHT_BATCH) resolve_batch(f, pb);
    for (int u = 0; u < n_uniq; u++) {
        double sx = px + 0.5, sy = py + 0.5;
        if (count[u] != samples) {
            sx = px + (double)sum_x[u] / (count[u] * (double)SUBPIXEL_ONE);
            sy = py + (double)sum_y[u] / (count[u] * (double)SUBPIXEL_ONE);
        }
        int slot = pb->points++;
        pb->count[slot] = count[u];
        pb->tri[slot] = uniq[u];
        pb->sx[slot] = sx;
        pb->sy[slot] = sy;
    }
    int p = pb->pixels++;
    pb->px[p] = px; pb->py[p] = py; pb->covered[p] = covered;
    pb->first[p + 1] = pb->points;
}

/* Shade lane queue q; the pixels the lanes leave go to the general path. */
static void shade_queue(const KernelFrame *f, PixelBatch *pb, LaneQueue *q, int variant, int64_t *lane_pixels)
{
    if (!q->n) return;
    shade_lane_queue(f, variant, pb->lane_cache, q);
    if (!memchr(q->general, 1, (size_t)q->n)) {   /* the usual case: the lanes shaded every pixel */
        *lane_pixels += q->n;
        q->n = 0;
        return;
    }
    const int samples = f->ip[P_SAMPLES];
    const int zero[1] = {0};
    for (int i = 0; i < q->n; i++) {
        LaneTriangle *rec = &pb->lane_cache[q->slot[i]];
        if (q->general[i]) push_general(f, pb, q->px[i], q->py[i], 1, &rec->t, &samples, zero, zero, samples);
        else ++*lane_pixels;
    }
    q->n = 0;
}

static void pixel_batch_init(PixelBatch *pb)
{
    memset(pb->edge_accumulate, 0, sizeof pb->edge_accumulate);
    pb->n_edges = 0;
    pb->lanes.accumulate = pb->uniform_group.accumulate = NULL;
    pb->edge_points.accumulate = pb->edge_accumulate;
    pb->lanes.n = pb->uniform_group.n = pb->edge_points.n = 0;
}

/* The queues that point at cached records: whole groups of one triangle, the
 * mixed one (each lane its own triangle) and the edge points. */
static void flush_mixed(const KernelFrame *f, PixelBatch *pb, int variant, int64_t *lane_pixels)
{
    for (int i = 0; i < pb->lanes.n; i++) pb->lane_cache[pb->lanes.slot[i]].queued = 0;
    for (int i = 0; i < pb->edge_points.n; i++) pb->lane_cache[pb->edge_points.slot[i]].queued = 0;
    for (int i = 0; i < pb->uniform_group.n; i += LANES) pb->lane_cache[pb->uniform_group.slot[i]].queued = 0;
    shade_queue(f, pb, &pb->uniform_group, variant, lane_pixels);
    shade_queue(f, pb, &pb->lanes, variant, lane_pixels);
    if (pb->edge_points.n) {
        shade_lane_queue(f, variant, pb->lane_cache, &pb->edge_points);
        pb->edge_points.n = 0;
    }
}

static void push_lane(LaneQueue *q, int slot, int px, int py)
{
    q->slot[q->n] = slot; q->px[q->n] = px; q->py[q->n] = py;
    q->cx[q->n] = px + 0.5f; q->cy[q->n] = py + 0.5f;
    q->general[q->n] = 0;
    q->n++;
}

/* Eight pixels of one triangle as one group of the uniform queue, shaded
 * once the queue is full (one call for eight groups, not one a group). */
static inline void push_uniform_group(const KernelFrame *f, PixelBatch *pb, int slot, const int32_t *px,
                                      const int32_t *py, int variant, int64_t *lane_pixels)
{
    LaneQueue *q = &pb->uniform_group;
    for (int i = 0; i < LANES; i++) push_lane(q, slot, px[i], py[i]);
    pb->lane_cache[slot].queued += LANES;
    if (q->n == LANE_QUEUE) {
        for (int i = 0; i < q->n; i += LANES) pb->lane_cache[q->slot[i]].queued -= LANES;
        shade_queue(f, pb, q, variant, lane_pixels);
    }
}

/* Slot `slot`'s waiting pixels into the mixed queue. */
static void pending_to_mixed(const KernelFrame *f, PixelBatch *pb, int slot, int variant, int64_t *lane_pixels)
{
    LanePending *pend = &pb->lane_pending[slot];
    for (int i = 0; i < pend->n; i++) {
        push_lane(&pb->lanes, slot, pend->px[i], pend->py[i]);
        pb->lane_cache[slot].queued++;
        if (pb->lanes.n == LANE_QUEUE) flush_mixed(f, pb, variant, lane_pixels);
    }
    pend->n = 0;
}

/* The record of screen triangle t, set up if it is not cached (a record it
 * replaces is first shaded out of every queue). */
static LaneTriangle *lane_record(const KernelFrame *f, PixelBatch *pb, int variant, int32_t t, int64_t *lane_pixels)
{
    int slot = t & (LANE_CACHE - 1);
    LaneTriangle *rec = &pb->lane_cache[slot];
    if (rec->t != t) {
        pending_to_mixed(f, pb, slot, variant, lane_pixels);
        if (rec->queued) flush_mixed(f, pb, variant, lane_pixels);
        lane_triangle_setup(f, t, rec);
    }
    return rec;
}

/* Queue an anti-aliased edge pixel's shares (one per triangle, at the centroid
 * of its samples) for the lanes; 0 (nothing queued) when a triangle's record
 * leaves its pixels to the general path or a centroid lies outside the exact
 * triangle (the lanes' own test, in the same float32 expression). */
static int queue_edge_pixel(const KernelFrame *f, PixelBatch *pb, int variant, int px, int py, int tx0, int ty0,
                            int n_uniq, const int32_t *uniq, const int *count, const int *sum_x, const int *sum_y,
                            int covered, int64_t *lane_pixels)
{
    const int samples = f->ip[P_SAMPLES];
    LaneQueue *q = &pb->edge_points;
    if (q->n + n_uniq > LANE_QUEUE) flush_mixed(f, pb, variant, lane_pixels);
    int slots[MAX_SAMPLES], main = 0;
    float cx[MAX_SAMPLES], cy[MAX_SAMPLES];
    for (int u = 0; u < n_uniq; u++) {
        LaneTriangle *rec = lane_record(f, pb, variant, uniq[u], lane_pixels);
        if (!rec->usable) return 0;
        slots[u] = uniq[u] & (LANE_CACHE - 1);
        for (int v = 0; v < u; v++)
            if (slots[v] == slots[u]) return 0;   /* two of its triangles share a slot */
        cx[u] = (float)(px + (double)sum_x[u] / (count[u] * (double)SUBPIXEL_ONE));
        cy[u] = (float)(py + (double)sum_y[u] / (count[u] * (double)SUBPIXEL_ONE));
        float dx = cx[u] - rec->rx, dy = cy[u] - rec->ry;
        for (int k = 0; k < 3; k++)
            if (rec->l0[k] + rec->lx[k] * dx + rec->ly[k] * dy < -1e-6f) return 0;
        if (count[u] > count[main]) main = u;
    }
    for (int u = 0; u < n_uniq; u++) {
        int i = q->n++;
        q->slot[i] = slots[u]; q->px[i] = px; q->py[i] = py; q->cx[i] = cx[u]; q->cy[i] = cy[u];
        q->general[i] = 0;
        q->weight[i] = (float)((double)count[u] / samples);
        q->cell[i] = (py - ty0) * TILE_SIZE + (px - tx0);
        q->main[i] = u == main;
        pb->lane_cache[slots[u]].queued++;
    }
    pb->edge_cell[pb->n_edges] = (py - ty0) * TILE_SIZE + (px - tx0);
    pb->edge_covered[pb->n_edges++] = covered;
    ++*lane_pixels;
    return 1;
}

/* The edge pixels of a tile, once all their shares are in: the background
 * behind their uncovered samples, the colour clamp, the write. */
static void finish_edge_pixels(const KernelFrame *f, PixelBatch *pb, int tx0, int ty0)
{
    const int samples = f->ip[P_SAMPLES], W = f->ip[P_WIDTH], H = f->ip[P_HEIGHT];
    const float *bg = f->fp + F_BACKGROUND;
    for (int e = 0; e < pb->n_edges; e++) {
        int cell = pb->edge_cell[e];
        int px = tx0 + cell % TILE_SIZE, py = ty0 + cell / TILE_SIZE;
        float *acc = pb->edge_accumulate + 4 * cell;
        double empty = (double)(samples - pb->edge_covered[e]) / samples;
        int64_t o = (int64_t)(H - 1 - py) * W + px;
        for (int k = 0; k < 4; k++) {
            f->out_color[4 * o + k] = clamp_color(acc[k] + empty * bg[k]);
            acc[k] = 0;
        }
    }
    pb->n_edges = 0;
}

/* Queue pixels [px0, px1) of row py, all fully covered by screen triangle t,
 * for the lanes: whole groups of eight at once, the rest waiting for more of
 * t's pixels. 0 when t's record leaves its pixels to the general path. */
static inline int queue_run_for_lanes(const KernelFrame *f, PixelBatch *pb, int variant, int32_t t,
                                      int px0, int px1, int py, int64_t *lane_pixels)
{
    int slot = t & (LANE_CACHE - 1);
    LaneTriangle *rec = lane_record(f, pb, variant, t, lane_pixels);
    if (!rec->usable) return 0;
    int px = px0;
    int32_t run_x[LANES], run_y[LANES];
    for (int i = 0; i < LANES; i++) run_y[i] = py;
    for (; px + LANES <= px1; px += LANES) {
        for (int i = 0; i < LANES; i++) run_x[i] = px + i;
        push_uniform_group(f, pb, slot, run_x, run_y, variant, lane_pixels);
    }
    LanePending *pend = &pb->lane_pending[slot];
    for (; px < px1; px++) {
        pend->px[pend->n] = px;
        pend->py[pend->n] = py;
        if (++pend->n == LANES) {
            pend->n = 0;
            push_uniform_group(f, pb, slot, pend->px, pend->py, variant, lane_pixels);
        }
    }
    return 1;
}

/* At the end of a tile: every waiting pixel. */
static void flush_lanes(const KernelFrame *f, PixelBatch *pb, int variant, int64_t *lane_pixels)
{
    for (int slot = 0; slot < LANE_CACHE; slot++)
        if (pb->lane_pending[slot].n) pending_to_mixed(f, pb, slot, variant, lane_pixels);
    flush_mixed(f, pb, variant, lane_pixels);
}

/* The end (at most end_max) of the run of pixels from px whose every sample
 * shows triangle t (-1: no triangle); pid is px's first sample. */
static inline int run_of(const int32_t *pid, int px, int end_max, int samples, int32_t t)
{
    int end = px;
    for (const int32_t *q = pid; end < end_max; end++, q += samples) {
        int same = 1;
        for (int s = 0; s < samples; s++) same &= q[s] == t;
        if (!same) break;
    }
    return end;
}

/* Shade and resolve one tile's pixels into the frame's outputs. */
static void shade_tile(const KernelFrame *f, int tx0, int ty0, int tx1, int ty1,
                       const int32_t *ids, int64_t *stats, PixelBatch *pb, int variant)
{
    const int samples = f->ip[P_SAMPLES];
    const int data_passes = wants_data_passes(f);
    int64_t shades = 0, pixels = 0, lane_pixels = 0;
    for (int i = 0; i < TRIANGLE_CACHE; i++) pb->cache[i].t = -1;
    for (int i = 0; i < LANE_CACHE; i++) { pb->lane_cache[i].t = -1; pb->lane_cache[i].queued = 0; pb->lane_pending[i].n = 0; }
    pb->pixels = pb->points = 0;
    pb->first[0] = 0;
    pb->lanes.n = pb->uniform_group.n = pb->edge_points.n = 0;
    pb->n_edges = 0;
    for (int py = ty0; py < ty1; py++) {
        if (samples == 1) {
            /* one sample: each run of pixels showing one triangle at once */
            const int32_t *row = ids + (py - ty0) * TILE_SIZE - tx0;
            for (int px = tx0; px < tx1;) {
                int32_t t = row[px];
                int end = px + 1;
                while (end < tx1 && row[end] == t) end++;
                if (t < 0) {
                    write_background(f, px, end, py);
                    px = end;
                    continue;
                }
                shades += end - px;
                pixels += end - px;
                if (variant == LANES_OFF || !queue_run_for_lanes(f, pb, variant, t, px, end, py, &lane_pixels)) {
                    const int one = 1, centre = SUBPIXEL_ONE / 2;
                    for (; px < end; px++) push_general(f, pb, px, py, 1, &t, &one, &centre, &centre, 1);
                }
                px = end;
            }
            continue;
        }
        int general_until = tx0;   /* the rest of a run whose triangle the lanes do not take */
        for (int px = tx0; px < tx1; px++) {
            const int32_t *pid = ids + ((py - ty0) * TILE_SIZE + (px - tx0)) * samples;
            if (pid[0] < 0) {
                /* the run of pixels from here that no sample of which is covered */
                int end = run_of(pid, px, tx1, samples, -1);
                if (end > px) {
                    write_background(f, px, end, py);
                    px = end - 1;
                    continue;
                }
            }
            if (variant != LANES_OFF && pid[0] >= 0 && px >= general_until) {
                /* the run of pixels from here whose every sample shows pid[0]'s triangle */
                const int32_t t = pid[0];
                int end = run_of(pid, px, tx1, samples, t);
                if (end > px && queue_run_for_lanes(f, pb, variant, t, px, end, py, &lane_pixels)) {
                    shades += end - px;
                    pixels += end - px;
                    px = end - 1;
                    continue;
                }
                general_until = end;
            }
            int32_t uniq[MAX_SAMPLES];
            int count[MAX_SAMPLES], sum_x[MAX_SAMPLES], sum_y[MAX_SAMPLES], n_uniq = 0, covered = 0;
            for (int s = 0; s < samples; s++) {
                int32_t t = pid[s];
                if (t < 0) continue;
                covered++;
                int u = 0;
                while (u < n_uniq && uniq[u] != t) u++;
                if (u == n_uniq) { uniq[u] = t; count[u] = 0; sum_x[u] = 0; sum_y[u] = 0; n_uniq++; }
                count[u]++;
                sum_x[u] += f->sample_xy[2 * s];
                sum_y[u] += f->sample_xy[2 * s + 1];
            }
            if (!covered) { write_background(f, px, px + 1, py); continue; }
            shades += n_uniq;
            pixels++;
            /* the lanes resolve an edge pixel's passes from its centroids: the centre's are on the general path */
            if (variant != LANES_OFF && !data_passes && queue_edge_pixel(f, pb, variant, px, py, tx0, ty0, n_uniq,
                                                                         uniq, count, sum_x, sum_y, covered, &lane_pixels))
                continue;
            push_general(f, pb, px, py, n_uniq, uniq, count, sum_x, sum_y, covered);
        }
    }
    if (variant != LANES_OFF) {
        flush_lanes(f, pb, variant, &lane_pixels);
        finish_edge_pixels(f, pb, tx0, ty0);
    }
    resolve_batch(f, pb);
    stats[S_SHADES] += shades;
    stats[S_PIXELS_SHADED] += pixels;
    stats[S_LANE_PIXELS] += lane_pixels;
}
