/* Perspective-correct barycentric interpolation.
 *
 * Screen-space barycentrics lambda_k are affine in (x, y); attributes are
 * affine in 3D, i.e. in lambda_k / w_k. So the 3D weights are
 *     lambda'_k = (lambda_k / w_k) / sum_j (lambda_j / w_j)
 * (the notes' warning: interpolate in 3D, not in the projected triangle).
 * A clipped triangle's vertices carry their own barycentrics in the original
 * triangle, so the weights are finally mapped back to the original corners,
 * whose attributes are what gets interpolated. */
#include <math.h>
#include "interpolate.h"

/* Affine screen barycentrics of (x, y): edge k (opposite vertex k) has
 * E_k = ea_k (x - x_a) + eb_k (y - y_a), from its first vertex a. */
static inline void screen_barycentrics(const double *xy, const double *ea, const double *eb, double inv_area2,
                                       double x, double y, double lam[3])
{
    for (int k = 0; k < 3; k++) {
        int i = (k + 1) % 3;
        lam[k] = (ea[k] * (x - xy[2 * i]) + eb[k] * (y - xy[2 * i + 1])) * inv_area2;
    }
}

static void triangle_setup(const KernelFrame *f, int32_t t, TriangleSetup *ts)
{
    const double *xy = f->tri.screen + 6 * (int64_t)t;
    const float *inv_w = f->tri.inv_w + 3 * (int64_t)t;
    ts->t = t;
    ts->piece = f->tri.piece[t];
    for (int k = 0; k < 6; k++) ts->xy[k] = xy[k];
    double area2 = (xy[2] - xy[0]) * (xy[5] - xy[1]) - (xy[3] - xy[1]) * (xy[4] - xy[0]);
    if (!(area2 != 0)) {
        /* Exactly collinear before snapping but not after (setup drops triangles
         * whose snapped area is 0, so this one covers samples): the exact
         * triangle has no barycentrics, so interpolate on the snapped one. */
        const int32_t *q = f->tri.xy + 6 * (int64_t)t;
        for (int k = 0; k < 6; k++) ts->xy[k] = q[k] / (double)SUBPIXEL_ONE;
        xy = ts->xy;
        area2 = (xy[2] - xy[0]) * (xy[5] - xy[1]) - (xy[3] - xy[1]) * (xy[4] - xy[0]);
    }
    ts->inv_area2 = 1.0 / area2;
    ts->den_x = ts->den_y = 0;
    for (int k = 0; k < 3; k++) {
        int i = (k + 1) % 3, j = (k + 2) % 3;
        ts->ea[k] = -(ts->xy[2 * j + 1] - ts->xy[2 * i + 1]);
        ts->eb[k] = ts->xy[2 * j] - ts->xy[2 * i];
        ts->inv_w[k] = inv_w[k];
        ts->dsx[k] = ts->ea[k] / area2 * inv_w[k];
        ts->dsy[k] = ts->eb[k] / area2 * inv_w[k];
        ts->den_x += ts->dsx[k];
        ts->den_y += ts->dsy[k];
    }
}

/* The perspective-correct weights of the original corners for screen
 * barycentrics lam of screen triangle ts. */
static void screen_to_weights(const KernelFrame *f, const TriangleSetup *ts, const double lam[3],
                              int want_derivatives, Barycentrics *out)
{
    const int32_t piece = ts->piece;
    double s[3], den = 0;
    for (int k = 0; k < 3; k++) {
        s[k] = lam[k] * ts->inv_w[k];
        den += s[k];
    }
    double lp[3], lpx[3], lpy[3], inv_den = 1.0 / den;
    for (int k = 0; k < 3; k++) {
        lp[k] = s[k] * inv_den;
        if (want_derivatives) {
            lpx[k] = (ts->dsx[k] - lp[k] * ts->den_x) * inv_den;
            lpy[k] = (ts->dsy[k] - lp[k] * ts->den_y) * inv_den;
        }
    }
    if (piece < 0) {
        const int swap = piece == PIECE_SWAPPED;
        for (int j = 0; j < 3; j++) {
            int v = swap && j ? 3 - j : j;   /* corner j is screen vertex v */
            out->w[j] = lp[v];
            if (want_derivatives) { out->dwdx[j] = lpx[v]; out->dwdy[j] = lpy[v]; }
        }
        return;
    }
    const double *bary = f->tri.piece_bary + 9 * (int64_t)piece;
    for (int j = 0; j < 3; j++) {
        out->w[j] = lp[0] * bary[j] + lp[1] * bary[3 + j] + lp[2] * bary[6 + j];
        if (want_derivatives) {
            out->dwdx[j] = lpx[0] * bary[j] + lpx[1] * bary[3 + j] + lpx[2] * bary[6 + j];
            out->dwdy[j] = lpy[0] * bary[j] + lpy[1] * bary[3 + j] + lpy[2] * bary[6 + j];
        }
    }
}

/* Weights at screen point (sx, sy) in pixels. Derivatives only when asked:
 * they are needed for mip selection alone. */
static void perspective_barycentrics(const KernelFrame *f, const TriangleSetup *ts, double sx, double sy,
                                     int want_derivatives, Barycentrics *out)
{
    const double *xy = ts->xy, *ea = ts->ea, *eb = ts->eb, inv_area2 = ts->inv_area2;
    double lam[3];
    screen_barycentrics(xy, ea, eb, inv_area2, sx, sy, lam);
    /* Coverage is decided on the snapped triangle, so a covered sample can lie
     * just outside the exact one (by at most the snap, 1/512 px per axis); for
     * a sliver thinner than that (a face seen edge-on) its barycentrics there
     * are far outside [0, 1] and the attributes would extrapolate far beyond
     * the corners (depths behind the camera, uvs of other texels). Such a
     * sample is moved to the nearest point of the exact triangle (on an edge,
     * no further than the snap moved it) and interpolated there. Samples
     * inside the exact triangle are untouched. */
    if (lam[0] < 0 || lam[1] < 0 || lam[2] < 0) {
        double best = INFINITY, px = sx, py = sy;
        for (int k = 0; k < 3; k++) {
            double ax = xy[2 * k], ay = xy[2 * k + 1];
            double ex = xy[2 * ((k + 1) % 3)] - ax, ey = xy[2 * ((k + 1) % 3) + 1] - ay;
            double len2 = ex * ex + ey * ey;
            double u = len2 > 0 ? ((sx - ax) * ex + (sy - ay) * ey) / len2 : 0;
            u = u < 0 ? 0 : (u > 1 ? 1 : u);
            double qx = ax + u * ex, qy = ay + u * ey;
            double d2 = (qx - sx) * (qx - sx) + (qy - sy) * (qy - sy);
            if (d2 < best) { best = d2; px = qx; py = qy; }
        }
        screen_barycentrics(xy, ea, eb, inv_area2, px, py, lam);
        double sum = 0;   /* on an edge: one weight is 0 up to rounding */
        for (int k = 0; k < 3; k++) { lam[k] = lam[k] > 0 ? lam[k] : 0; sum += lam[k]; }
        for (int k = 0; k < 3; k++) lam[k] /= sum;
    }
    screen_to_weights(f, ts, lam, want_derivatives, out);
}

/* Weights at (sx, sy) when the point lies in the exact triangle (its edges
 * included); 0, and no weights, when it does not. */
static int weights_inside(const KernelFrame *f, const TriangleSetup *ts, double sx, double sy, Barycentrics *out)
{
    double lam[3];
    screen_barycentrics(ts->xy, ts->ea, ts->eb, ts->inv_area2, sx, sy, lam);
    if (lam[0] < 0 || lam[1] < 0 || lam[2] < 0) return 0;
    screen_to_weights(f, ts, lam, 0, out);
    return 1;
}
