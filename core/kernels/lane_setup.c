/* The LaneTriangle of a screen triangle: its barycentric planes, its
 * attributes per screen vertex and its material, in float32, set up once per
 * tile that shows it (see shade_lanes.h). */
#include <math.h>
#include <stdlib.h>
#include "shade_lanes.h"
#include "shade.h"

/* weights[k][j]: original corner j's share of screen vertex k (records.h's
 * PIECE_* markers: the identity, vertices 1 and 2 swapped, or a clipped
 * piece's barycentrics). */
static void screen_vertex_weights(const KernelFrame *f, int32_t piece, double weights[3][3])
{
    for (int k = 0; k < 3; k++)
        for (int j = 0; j < 3; j++) weights[k][j] = 0;
    if (piece >= 0) {
        const double *bary = f->tri.piece_bary + 9 * (int64_t)piece;
        for (int k = 0; k < 3; k++)
            for (int j = 0; j < 3; j++) weights[k][j] = bary[3 * k + j];
        return;
    }
    const int swap = piece == PIECE_SWAPPED;
    for (int j = 0; j < 3; j++) weights[swap && j ? 3 - j : j][j] = 1;
}

/* out[k * n + c] = attribute c of screen vertex k, from the original corners'
 * values corner[j * stride + c] (in double: a piece's corner is a blend). */
static void per_screen_vertex(const double weights[3][3], const float *corner, int stride, int n, float *out)
{
    for (int k = 0; k < 3; k++)
        for (int c = 0; c < n; c++)
            out[k * n + c] = (float)(weights[k][0] * corner[c] + weights[k][1] * corner[stride + c]
                                     + weights[k][2] * corner[2 * stride + c]);
}

/* Take whole periods out of a triangle's uvs: REPEAT repeats every 1, MIRROR
 * every 2, so u - shift samples the same texels and float32 keeps u's
 * fraction. The uv pass adds the shift back. */
static void take_out_periods(LaneTriangle *r)
{
    for (int c = 0; c < 2; c++) {
        double lo = r->uv[0][c];
        for (int k = 1; k < 3; k++) lo = r->uv[k][c] < lo ? r->uv[k][c] : lo;
        double shift = 0;
        if (r->wrap == WRAP_REPEAT) shift = floor(lo);
        else if (r->wrap == WRAP_MIRROR) shift = 2.0 * floor(lo * 0.5);
        if (!isfinite(shift)) shift = 0;
        r->uv_shift[c] = (float)shift;
        for (int k = 0; k < 3; k++) r->uv[k][c] = (float)(r->uv[k][c] - shift);
    }
}

/* Whether float32 positions keep what this triangle's lighting needs: the
 * interpolated point moves by about 2^-23 of the largest camera-relative
 * corner, which must stay small against the triangle's distance from the
 * camera (a plane seen edge-on, or a floor kilometres long, fails this) and
 * against its distance from every point and spot light (a light touching the
 * surface: 1/r^2 there is exact only in double). */
static int positions_keep_precision(const KernelFrame *f, const float position[3][3])
{
    double e1[3], e2[3], n[3], largest = 0;
    for (int c = 0; c < 3; c++) {
        e1[c] = (double)position[1][c] - position[0][c];
        e2[c] = (double)position[2][c] - position[0][c];
    }
    n[0] = e1[1] * e2[2] - e1[2] * e2[1];
    n[1] = e1[2] * e2[0] - e1[0] * e2[2];
    n[2] = e1[0] * e2[1] - e1[1] * e2[0];
    double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (!(len > 0) || !isfinite(len)) return 0;
    for (int k = 0; k < 3; k++)
        for (int c = 0; c < 3; c++) largest = fabs(position[k][c]) > largest ? fabs(position[k][c]) : largest;
    const double slack = largest * LANE_POSITION_RATIO;
    double to_camera = 0;   /* positions are relative to the camera */
    if (f->ip[P_ORTHOGRAPHIC]) {
        for (int c = 0; c < 3; c++) to_camera += f->fp[F_FORWARD + c] * position[0][c];
        to_camera = fabs(to_camera);
        for (int k = 0; k < 3; k++) {   /* an orthographic camera sees along forward: its depth */
            double d = 0;
            for (int c = 0; c < 3; c++) d += f->fp[F_FORWARD + c] * position[k][c];
            to_camera = fabs(d) < to_camera ? fabs(d) : to_camera;
        }
    } else {
        for (int c = 0; c < 3; c++) to_camera += n[c] * position[0][c];
        to_camera = fabs(to_camera) / len;
    }
    if (!(to_camera > slack)) return 0;
    if (f->ip[P_LIGHTING] != LIGHTING_BLINN_PHONG || f->ip[P_SHADING] != SHADING_PHONG) return 1;
    for (int li = 0; li < f->ip[P_N_LIGHTS]; li++) {
        const float *L = f->lights + (int64_t)LIGHT_STRIDE * li;
        if ((int)L[LIGHT_TYPE] == LIGHT_SUN) continue;
        double d = 0;
        for (int c = 0; c < 3; c++) d += n[c] * ((double)L[LIGHT_POSITION + c] - position[0][c]);
        if (!(fabs(d) / len > slack)) return 0;
    }
    return 1;
}

/* The screen vertex the record starts from: the lowest (then leftmost) in
 * fixed point. Rotating a triangle's corners rotates its screen vertices, so
 * every rotation gives the same record, bit for bit. */
static int canonical_first_vertex(const int32_t *q)
{
    int first = 0;
    for (int k = 1; k < 3; k++)
        if (q[2 * k + 1] < q[2 * first + 1] || (q[2 * k + 1] == q[2 * first + 1] && q[2 * k] < q[2 * first])) first = k;
    return first;
}

static void lane_triangle_setup(const KernelFrame *f, int32_t t, LaneTriangle *r)
{
    const double *xy0 = f->tri.screen + 6 * (int64_t)t;
    const float *inv_w0 = f->tri.inv_w + 3 * (int64_t)t;
    const Corners *c = &f->corners;
    const int64_t orig = f->tri.orig[t];
    const float *mat = f->materials + (int64_t)MATERIAL_STRIDE * c->material[orig];
    r->t = t;
    r->queued = 0;
    r->usable = 1;
    const int32_t *box = f->tri.bbox + 4 * (int64_t)t;
    if ((int64_t)(box[2] - box[0]) * (box[3] - box[1]) <= LANE_MIN_BOX_PIXELS) { r->usable = 0; return; }
    const int first = canonical_first_vertex(f->tri.xy + 6 * (int64_t)t);
    double xy[6];
    float inv_w[3];
    for (int k = 0; k < 3; k++) {
        int v = (first + k) % 3;
        xy[2 * k] = xy0[2 * v];
        xy[2 * k + 1] = xy0[2 * v + 1];
        inv_w[k] = inv_w0[v];
    }

    /* Edge k is opposite vertex k, from vertex i = k + 1 to j = k + 2, as in interpolate.c. */
    double area2 = (xy[2] - xy[0]) * (xy[5] - xy[1]) - (xy[3] - xy[1]) * (xy[4] - xy[0]);
    double longest2 = 0;
    for (int k = 0; k < 3; k++) {
        int i = (k + 1) % 3, j = (k + 2) % 3;
        double ex = xy[2 * j] - xy[2 * i], ey = xy[2 * j + 1] - xy[2 * i + 1];
        longest2 = ex * ex + ey * ey > longest2 ? ex * ex + ey * ey : longest2;
    }
    /* height over the longest edge = 2 area / its length */
    if (!(area2 != 0) || !(fabs(area2) >= LANE_MIN_HEIGHT * sqrt(longest2))) { r->usable = 0; return; }
    const double inv_area2 = 1.0 / area2;
    r->rx = (float)xy[0];
    r->ry = (float)xy[1];
    r->den_x = r->den_y = 0;
    for (int k = 0; k < 3; k++) {
        int i = (k + 1) % 3, j = (k + 2) % 3;
        double ea = -(xy[2 * j + 1] - xy[2 * i + 1]), eb = xy[2 * j] - xy[2 * i];
        r->l0[k] = (float)((ea * ((double)r->rx - xy[2 * i]) + eb * ((double)r->ry - xy[2 * i + 1])) * inv_area2);
        r->lx[k] = (float)(ea * inv_area2);
        r->ly[k] = (float)(eb * inv_area2);
        r->inv_w[k] = inv_w[k];
        r->dsx[k] = (float)(ea / area2 * inv_w[k]);
        r->dsy[k] = (float)(eb / area2 * inv_w[k]);
        r->den_x += r->dsx[k];
        r->den_y += r->dsy[k];
    }

    double weights0[3][3], weights[3][3];
    screen_vertex_weights(f, f->tri.piece[t], weights0);
    for (int k = 0; k < 3; k++)
        for (int j = 0; j < 3; j++) weights[k][j] = weights0[(first + k) % 3][j];
    const float facing = f->ip[P_TWO_SIDED] ? c->facing[orig] : 1.0f;
    per_screen_vertex(weights, c->position + 9 * orig, 3, 3, &r->position[0][0]);
    if (!positions_keep_precision(f, r->position)) { r->usable = 0; return; }
    for (int k = 0; k < 3; k++) r->face_normal[k] = c->face_normal[3 * orig + k] * facing;
    if (f->ip[P_SHADING] == SHADING_FLAT) {
        /* the normal pass of flat shading shows the face normal */
        for (int k = 0; k < 3; k++)
            for (int m = 0; m < 3; m++) r->normal[k][m] = r->face_normal[m];
    } else {
        per_screen_vertex(weights, c->normal + 9 * orig, 3, 3, &r->normal[0][0]);
        for (int k = 0; k < 9; k++) (&r->normal[0][0])[k] *= facing;
    }
    if (f->ip[P_HAS_COLORS]) per_screen_vertex(weights, c->color + 9 * orig, 3, 3, &r->color[0][0]);
    /* Each light buffer is read only under the condition render_buffers.c sized it for:
     * Phong lights per pixel and is handed a one-row stand-in, far short of orig. */
    const int lit = f->ip[P_LIGHTING] == LIGHTING_BLINN_PHONG && f->ip[P_N_LIGHTS] > 0;
    if (lit && f->ip[P_SHADING] == SHADING_GOURAUD) {
        per_screen_vertex(weights, c->light + 18 * orig, 6, 6, &r->light[0][0]);
    } else if (lit && f->ip[P_SHADING] == SHADING_FLAT) {
        for (int k = 0; k < 3; k++)
            for (int m = 0; m < 6; m++) r->light[k][m] = c->face_light[6 * orig + m];
    } else {
        for (int k = 0; k < 18; k++) (&r->light[0][0])[k] = 0;
    }

    r->texture = f->ip[P_HAS_TEXTURES] ? (int)mat[MAT_TEXTURE] : -1;
    r->filter = (int)mat[MAT_FILTER];
    r->wrap = (int)mat[MAT_WRAP];
    r->mesh = f->ip[P_PASS_MESH_INDEX] ? c->mesh[orig] : MESH_NONE;
    r->uv_shift[0] = r->uv_shift[1] = 0;
    if (r->texture >= 0 || f->ip[P_PASS_UV]) {
        per_screen_vertex(weights, c->uv + 6 * orig, 2, 2, &r->uv[0][0]);
        if (r->texture >= 0) {
            take_out_periods(r);
            const int32_t *level0 = f->textures.level_table + 4 * f->textures.texture_table[2 * r->texture];
            for (int a = 0; a < 2; a++) {   /* the triangle's span in level-0 texels */
                float lo = r->uv[0][a], hi = lo;
                for (int k = 1; k < 3; k++) { lo = fminf(lo, r->uv[k][a]); hi = fmaxf(hi, r->uv[k][a]); }
                if (!((hi - lo) * level0[1 + a] <= LANE_MAX_TEXEL_SPAN)) r->usable = 0;
            }
        }
        for (int k = 0; k < 6; k++)
            if (!(fabsf((&r->uv[0][0])[k]) <= LANE_MAX_UV)) r->usable = 0;
    }
    for (int k = 0; k < 3; k++) {
        r->kd[k] = mat[MAT_KD + k];
        r->ka_ambient[k] = mat[MAT_KA + k] * f->fp[F_AMBIENT + k];
        r->ks[k] = mat[MAT_KS + k];
        r->emission[k] = mat[MAT_EMISSION + k];
    }
    r->ka_follows_kd = mat[MAT_KA_FOLLOWS_KD] != 0 ? 1.0f : 0.0f;
    r->shininess = mat[MAT_SHININESS];
    r->alpha = mat[MAT_HOLDOUT] != 0 ? 0.0f : 1.0f;
    r->want_specular = mat[MAT_HAS_SPECULAR] != 0 || !f->ip[P_SKIP_UNUSED] ? 1.0f : 0.0f;
}
