/* Shading in eight float32 lanes: interpolation, Blinn-Phong and the resolve
 * of fully covered pixels, one compiled variant per kind of scene.
 *
 * The formulas are those of interpolate.c and shade.c, in float32: the
 * perspective-correct weights lambda'_k = (lambda_k / w_k) / sum_j (lambda_j / w_j),
 * and L = k_a I_a + sum [ k_d (I/r^2) max(0, n.l) + k_s (I/r^2) max(0, n.h)^p ].
 * Positions are camera-relative (core/transform.py), so float32 is precise
 * where the image is; the general path keeps what float32 cannot (see
 * LANE_MIN_HEIGHT, LANE_MAX_UV). Texels are sampled by texture.c per lane. */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include "shade_lanes.h"
#include "lanes.h"
#include "shade.h"
#include "texture.h"
#include "texture_lanes.h"

enum { LIGHT_KIND_UNLIT, LIGHT_KIND_PRELIT, LIGHT_KIND_PHONG };

/* What every group of a frame shares. */
typedef struct {
    float ambient[3], eye[3], back[3], view_row_z[4], lod_bias;
    int ortho, flat, n_lights, colors, pass_depth, pass_normal, pass_uv, pass_mesh, W, H;
} LaneFrame;

typedef struct {
    const LaneTriangle *rec[LANES];
} LaneRecords;

/* Field `off` of each lane's record; broadcast when every lane shows the
 * same triangle (`uniform`, a constant in each compiled copy of the group). */
LANE_INLINE f8 lane_field(const LaneRecords *lr, size_t off, const int uniform)
{
    if (uniform) return f8_set(*(const float *)((const char *)lr->rec[0] + off));
    f8 r;
    for (int i = 0; i < LANES; i++) r[i] = *(const float *)((const char *)lr->rec[i] + off);
    return r;
}
#define LANE_FIELD(name) lane_field(lr, offsetof(LaneTriangle, name), uniform)
/* sum_k w_k field[k][c] */
#define INTERPOLATE(w, field, c) \
    f8_fma((w)[2], LANE_FIELD(field[2][c]), f8_fma((w)[1], LANE_FIELD(field[1][c]), (w)[0] * LANE_FIELD(field[0][c])))
/* a . b of three-vectors */
#define DOT3(a, b) f8_fma((a)[2], (b)[2], f8_fma((a)[1], (b)[1], (a)[0] * (b)[0]))

LANE_INLINE void normalize_or(f8 v[3], const f8 fallback[3])
{
    f8 len2 = DOT3(v, v);
    i8 ok = (len2 > f8_set(0.0f)) & (len2 <= f8_set(3.0e38f));
    f8 inv = f8_set(1.0f) / f8_sqrt(f8_select(ok, len2, f8_set(1.0f)));
    for (int c = 0; c < 3; c++) v[c] = f8_select(ok, v[c] * inv, fallback[c]);
}

/* One group between the stages: stage 1 (surface_lanes) reads the records
 * and leaves what the lights need, stage 2 (light_lanes) adds one light's
 * terms, stage 3 (finish_lanes) combines and writes. A queue's groups go
 * through each stage in turn, so a stage's long chains of divisions and
 * square roots in one group overlap with those of the next (one group's
 * chain from interpolation to (n.h)^p is a few hundred cycles of latency). */
typedef struct {
    f8 P[3], N[3], v[3];                   /* position, unit normal, unit view vector */
    f8 kd[3], base[3], ks[3];              /* base: ambient and emission */
    f8 shininess, want_specular, alpha, depth, uv[2];
    f8 diffuse[3], specular[3];            /* the lights' sums */
    f8 color[3];                           /* unlit: the final colour */
    unsigned outside;                      /* lanes left to the general path */
    int n, skip;                           /* queued lanes; skip: every lane left */
} LaneSurface;

/* Stage 2: light li's diffuse and specular terms added at the group's points. */
LANE_INLINE void light_lanes(const KernelFrame *f, int li, LaneSurface *s, const int with_specular)
{
    const f8 zero = f8_set(0.0f), one = f8_set(1.0f);
    const float r2_min = LIGHT_MIN_DISTANCE * LIGHT_MIN_DISTANCE;
    const float *L = f->lights + (int64_t)LIGHT_STRIDE * li;
    const int type = (int)L[LIGHT_TYPE];
    const f8 *n = s->N;
    f8 l[3], scale;
    if (type == LIGHT_SUN) {
        for (int c = 0; c < 3; c++) l[c] = f8_set(-L[LIGHT_DIRECTION + c]);
        scale = one;
    } else {
        for (int c = 0; c < 3; c++) l[c] = f8_set(L[LIGHT_POSITION + c]) - s->P[c];
        f8 r2 = DOT3(l, l);
        i8 ok = (r2 > zero) & (r2 <= f8_set(3.0e38f));
        f8 inv_r = one / f8_sqrt(f8_select(ok, r2, one));
        for (int c = 0; c < 3; c++) l[c] = f8_select(ok, l[c] * inv_r, n[c]);   /* a light on the surface shines head-on */
        /* I / r^2 from the same 1 / r: one division, not two */
        scale = f8_select(r2 > f8_set(r2_min), f8_select(ok, inv_r * inv_r, zero), f8_set(1.0f / r2_min));
        if (type == LIGHT_SPOT) {
            const float outer = L[LIGHT_COS_OUTER], inner = L[LIGHT_COS_INNER];
            f8 cos_angle = -(l[0] * L[LIGHT_DIRECTION] + l[1] * L[LIGHT_DIRECTION + 1] + l[2] * L[LIGHT_DIRECTION + 2]);
            const int soft = inner > outer;
            scale = spot_cone(scale, cos_angle, outer, soft ? 1.0f / (inner - outer) : 0.0f, soft);
        }
    }
    f8 ndl = DOT3(n, l);
    f8 kd_factor = f8_select(ndl > zero, ndl * scale, zero);
    for (int c = 0; c < 3; c++) s->diffuse[c] = f8_fma(f8_set(L[LIGHT_INTENSITY + c]), kd_factor, s->diffuse[c]);
    if (!with_specular) return;
    f8 h[3] = {l[0] + s->v[0], l[1] + s->v[1], l[2] + s->v[2]};
    /* (n.h)^p = exp(p/2 ln((n.h)^2 / h.h)): h is never normalized, which
     * takes a square root off the longest chain of the group */
    f8 h2 = DOT3(h, h), nh = DOT3(n, h);
    i8 hok = (h2 > zero) & (h2 <= f8_set(3.0e38f));
    i8 lit = f8_select(hok, nh, one) > zero;   /* h falls back to n */
    f8 cos2 = f8_min(f8_select(hok, nh * nh / f8_select(hok, h2, one), one), one);
    f8 power = f8_exp(f8_set(0.5f) * s->shininess * f8_log(f8_select(lit, cos2, one)));
    power = f8_select(lit, power, f8_select(s->shininess == zero, one, zero));
    f8 ks_factor = power * scale * s->want_specular;
    for (int c = 0; c < 3; c++) s->specular[c] = f8_fma(f8_set(L[LIGHT_INTENSITY + c]), ks_factor, s->specular[c]);
}

/* Stage 1 for one group: n <= LANES queued pixels, lanes past n repeat the last one. */
LANE_INLINE void surface_lanes(const KernelFrame *f, const LaneFrame *lf, const LaneRecords *lr,
                               const LaneQueue *q, int g, int n, uint8_t *general, LaneSurface *s, const int uniform,
                               const int lighting, const int textured)
{
    const f8 zero = f8_set(0.0f), one = f8_set(1.0f);
    s->n = n;
    f8 x, y;   /* the queue is padded to whole groups: lanes past n repeat a valid pixel */
    __builtin_memcpy(&x, q->cx + g, sizeof x);
    __builtin_memcpy(&y, q->cy + g, sizeof y);
    f8 dx = x - LANE_FIELD(rx), dy = y - LANE_FIELD(ry);
    f8 lam[3];
    for (int k = 0; k < 3; k++) lam[k] = f8_fma(LANE_FIELD(ly[k]), dy, f8_fma(LANE_FIELD(lx[k]), dx, LANE_FIELD(l0[k])));
    /* Coverage is decided on the snapped triangle: a centre just outside the
     * exact one is left to the general path, which moves it onto the edge. */
    const f8 margin = f8_set(-1e-6f);
    unsigned outside = i8_bits((lam[0] < margin) | (lam[1] < margin) | (lam[2] < margin)) & ((1u << n) - 1);
    if (q->accumulate) outside = 0;   /* resolve.c checked these centroids with this same float expression */
    if (outside)
        for (int i = 0; i < n; i++) general[i] = (outside >> i) & 1;
    s->outside = outside;
    s->skip = outside == (1u << n) - 1;
    if (s->skip) return;

    f8 sw[3], w[3];
    for (int k = 0; k < 3; k++) sw[k] = lam[k] * LANE_FIELD(inv_w[k]);
    f8 inv_den = one / (sw[0] + sw[1] + sw[2]);
    for (int k = 0; k < 3; k++) w[k] = sw[k] * inv_den;

    const int need_position = lighting == LIGHT_KIND_PHONG || lf->pass_depth;
    const int need_normal = lighting == LIGHT_KIND_PHONG || lf->pass_normal;
    const int need_uv = textured || lf->pass_uv;
    for (int c = 0; c < 3; c++) s->P[c] = s->N[c] = zero;
    s->uv[0] = s->uv[1] = zero;
    if (need_position)
        for (int c = 0; c < 3; c++) s->P[c] = INTERPOLATE(w, position, c);
    if (need_normal) {
        f8 face[3];
        for (int c = 0; c < 3; c++) { s->N[c] = INTERPOLATE(w, normal, c); face[c] = LANE_FIELD(face_normal[c]); }
        normalize_or(s->N, face);
    }
    if (need_uv)
        for (int c = 0; c < 2; c++) s->uv[c] = INTERPOLATE(w, uv, c);

    f8 *kd = s->kd;
    for (int c = 0; c < 3; c++) kd[c] = LANE_FIELD(kd[c]);
    if (lf->colors)
        for (int c = 0; c < 3; c++) kd[c] = kd[c] * INTERPOLATE(w, color, c);
    if (textured) {
        /* screen derivatives of the weights, then of the uvs: the mip footprint */
        f8 dwdx[3], dwdy[3], duv[4];
        f8 den_x = LANE_FIELD(den_x), den_y = LANE_FIELD(den_y);
        for (int k = 0; k < 3; k++) {
            dwdx[k] = (LANE_FIELD(dsx[k]) - w[k] * den_x) * inv_den;
            dwdy[k] = (LANE_FIELD(dsy[k]) - w[k] * den_y) * inv_den;
        }
        for (int c = 0; c < 2; c++) {
            duv[c] = INTERPOLATE(dwdx, uv, c);
            duv[2 + c] = INTERPOLATE(dwdy, uv, c);
        }
        const f8 *uv = s->uv;
        f8 texel[3] = {one, one, one};
        const unsigned active = ((1u << n) - 1) & ~outside;
        int shared = 1;   /* one texture, filter and wrap in every active lane */
        const LaneTriangle *r0 = lr->rec[__builtin_ctz(active)];
        for (int i = 0; i < n && shared && !uniform; i++) {
            const LaneTriangle *r = lr->rec[i];
            shared = !((active >> i) & 1) || (r->texture == r0->texture && r->filter == r0->filter && r->wrap == r0->wrap);
        }
        if (shared && r0->texture >= 0) {
            sample_texture_lanes(&f->textures, r0->texture, r0->filter, r0->wrap, uv[0], uv[1], duv, lf->lod_bias,
                                 active, texel);
        } else {
            for (int i = 0; i < n; i++) {
                const LaneTriangle *r = lr->rec[i];
                if (!((active >> i) & 1) || r->texture < 0) continue;
                const double d[4] = {duv[0][i], duv[1][i], duv[2][i], duv[3][i]};
                Texel t = sample_texture(&f->textures, r->texture, r->filter, r->wrap, uv[0][i], uv[1][i], d, lf->lod_bias);
                texel[0][i] = t.r; texel[1][i] = t.g; texel[2][i] = t.b;
            }
        }
        for (int c = 0; c < 3; c++) kd[c] = kd[c] * texel[c];
    }

    if (lighting == LIGHT_KIND_UNLIT) {
        for (int c = 0; c < 3; c++) s->color[c] = kd[c] + LANE_FIELD(emission[c]);
    } else {
        i8 follows = LANE_FIELD(ka_follows_kd) != zero;
        for (int c = 0; c < 3; c++) {
            s->base[c] = f8_select(follows, kd[c] * f8_set(lf->ambient[c]), LANE_FIELD(ka_ambient[c])) + LANE_FIELD(emission[c]);
            s->ks[c] = LANE_FIELD(ks[c]);
        }
        if (lighting == LIGHT_KIND_PHONG) {
            s->shininess = LANE_FIELD(shininess);
            s->want_specular = LANE_FIELD(want_specular);
            for (int c = 0; c < 3; c++) s->diffuse[c] = s->specular[c] = zero;
            if (lf->ortho) {
                for (int c = 0; c < 3; c++) s->v[c] = f8_set(lf->back[c]);
            } else {
                const f8 back[3] = {f8_set(lf->back[0]), f8_set(lf->back[1]), f8_set(lf->back[2])};
                for (int c = 0; c < 3; c++) s->v[c] = f8_set(lf->eye[c]) - s->P[c];
                normalize_or(s->v, back);   /* the view axis where the eye is on the point */
            }
        } else {
            for (int c = 0; c < 3; c++) {
                /* flat: the face's one colour; Gouraud: the corners' light, interpolated */
                s->diffuse[c] = lf->flat ? LANE_FIELD(light[0][c]) : INTERPOLATE(w, light, c);
                s->specular[c] = lf->flat ? LANE_FIELD(light[0][3 + c]) : INTERPOLATE(w, light, 3 + c);
            }
        }
    }
    s->alpha = LANE_FIELD(alpha);
    s->depth = zero;
    if (lf->pass_depth) {
        const float *rz = lf->view_row_z;
        s->depth = -(f8_set(rz[0]) * s->P[0] + f8_set(rz[1]) * s->P[1] + f8_set(rz[2]) * s->P[2] + f8_set(rz[3]));
    }
}

/* Stage 3: the group's colour from its terms, and its writes. */
LANE_INLINE void finish_lanes(const KernelFrame *f, const LaneFrame *lf, const LaneRecords *lr, const LaneQueue *q,
                              int g, const LaneSurface *s, const int lighting, const int with_specular)
{
    const int n = s->n;
    const unsigned outside = s->outside;
    const int32_t *px = q->px + g, *py = q->py + g;
    f8 color[3];
    for (int c = 0; c < 3; c++) {
        if (lighting == LIGHT_KIND_UNLIT) {
            color[c] = s->color[c];
            continue;
        }
        color[c] = f8_fma(s->kd[c], s->diffuse[c], s->base[c]);
        if (lighting == LIGHT_KIND_PRELIT || with_specular) color[c] = f8_fma(s->ks[c], s->specular[c], color[c]);
    }
    f8 rgba[4];
    if (q->accumulate) {
        /* an edge pixel's share: premultiplied colour times its coverage; clamped once the pixel is whole */
        for (int i = 0; i < n; i++) {
            float *cell = q->accumulate + 4 * q->cell[g + i];
            float share = q->weight[g + i] * s->alpha[i];
            for (int c = 0; c < 3; c++) cell[c] += share * color[c][i];
            cell[3] += share;
        }
    } else {
        /* a fully covered pixel: its colour times the material's alpha (0 for a holdout) */
        for (int c = 0; c < 3; c++) rgba[c] = f8_clamp_color(color[c] * s->alpha, COLOR_MAX);
        rgba[3] = f8_clamp_color(s->alpha, COLOR_MAX);
    }
    float quads[4 * LANES];
    const int64_t row0 = (int64_t)(lf->H - 1 - py[0]) * lf->W;
    /* a run of eight pixels of one row (most of a frame): one block store */
    int run = n == LANES && !outside && !q->accumulate;
    for (int i = 1; i < LANES && run; i++) run = py[i] == py[0] && px[i] == px[0] + i;
    if (!q->accumulate) f8_store_rgba(rgba, run ? f->out_color + 4 * (row0 + px[0]) : quads);
    if (run && !(lf->pass_depth | lf->pass_normal | lf->pass_uv | lf->pass_mesh)) return;   /* nothing more to write */
    for (int i = 0; i < n; i++) {
        if ((outside >> i) & 1) continue;
        int64_t o = (int64_t)(lf->H - 1 - py[i]) * lf->W + px[i];
        if (q->accumulate) {
            if (!q->main[g + i]) continue;
        } else if (!run) {
            __builtin_memcpy(f->out_color + 4 * o, quads + 4 * i, 4 * sizeof(float));
        }
        if (lf->pass_depth) f->out_depth[o] = s->depth[i];
        if (lf->pass_normal)
            for (int c = 0; c < 3; c++) f->out_normal[3 * o + c] = s->N[c][i];
        if (lf->pass_uv)
            for (int c = 0; c < 2; c++) f->out_uv[2 * o + c] = s->uv[c][i] + lr->rec[i]->uv_shift[c];
        if (lf->pass_mesh) f->out_mesh_index[o] = lr->rec[i]->mesh;
    }
}

LANE_INLINE void shade_queue_body(const KernelFrame *f, const LaneTriangle *cache, LaneQueue *q,
                                  const int lighting, const int textured, const int with_specular)
{
    LaneFrame lf;
    for (int c = 0; c < 3; c++) {
        lf.ambient[c] = f->fp[F_AMBIENT + c];
        lf.eye[c] = f->fp[F_EYE + c];
        lf.back[c] = -f->fp[F_FORWARD + c];
    }
    for (int c = 0; c < 4; c++) lf.view_row_z[c] = f->fp[F_VIEW_ROW_Z + c];
    lf.lod_bias = f->fp[F_LOD_BIAS];
    lf.ortho = f->ip[P_ORTHOGRAPHIC];
    lf.flat = f->ip[P_SHADING] == SHADING_FLAT;
    lf.n_lights = f->ip[P_N_LIGHTS];
    lf.colors = f->ip[P_HAS_COLORS];
    lf.pass_depth = f->ip[P_PASS_DEPTH];
    lf.pass_normal = f->ip[P_PASS_NORMAL];
    lf.pass_uv = f->ip[P_PASS_UV];
    lf.pass_mesh = f->ip[P_PASS_MESH_INDEX];
    lf.W = f->ip[P_WIDTH];
    lf.H = f->ip[P_HEIGHT];
    for (int i = q->n; i % LANES; i++) {   /* pad the last group with its last pixel */
        q->slot[i] = q->slot[q->n - 1];
        q->weight[i] = q->weight[q->n - 1]; q->cell[i] = q->cell[q->n - 1]; q->main[i] = 0;
        q->px[i] = q->px[q->n - 1]; q->py[i] = q->py[q->n - 1];
        q->cx[i] = q->cx[q->n - 1]; q->cy[i] = q->cy[q->n - 1];
    }
    LaneSurface surface[LANE_QUEUE / LANES];
    LaneRecords records[LANE_QUEUE / LANES];
    const int groups = (q->n + LANES - 1) / LANES;
    for (int j = 0; j < groups; j++) {
        const int g = j * LANES, n = q->n - g < LANES ? q->n - g : LANES;
        LaneRecords *lr = &records[j];
        int uniform = 1;
        for (int i = 0; i < LANES; i++) {
            lr->rec[i] = cache + q->slot[g + i];
            uniform &= lr->rec[i] == lr->rec[0];
        }
        if (uniform) surface_lanes(f, &lf, lr, q, g, n, q->general + g, &surface[j], 1, lighting, textured);
        else surface_lanes(f, &lf, lr, q, g, n, q->general + g, &surface[j], 0, lighting, textured);
    }
    if (lighting == LIGHT_KIND_PHONG)
        for (int li = 0; li < lf.n_lights; li++)
            for (int j = 0; j < groups; j++)
                if (!surface[j].skip) light_lanes(f, li, &surface[j], with_specular);
    for (int j = 0; j < groups; j++)
        if (!surface[j].skip) finish_lanes(f, &lf, &records[j], q, j * LANES, &surface[j], lighting, with_specular);
}
