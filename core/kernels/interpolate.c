/* Perspective-correct barycentric interpolation.
 *
 * Screen-space barycentrics lambda_k are affine in (x, y); attributes are
 * affine in 3D, i.e. in lambda_k / w_k. So the 3D weights are
 *     lambda'_k = (lambda_k / w_k) / sum_j (lambda_j / w_j)
 * (the notes' warning: interpolate in 3D, not in the projected triangle).
 * A clipped triangle's vertices carry their own barycentrics in the original
 * triangle, so the weights are finally mapped back to the original corners,
 * whose attributes are what gets interpolated. */
#include "limits.h"

typedef struct {
    double w[3];            /* weights of the original triangle's corners */
    double dwdx[3], dwdy[3];/* their screen derivatives (per pixel) */
} Barycentrics;

/* Weights at screen point (sx, sy) in pixels. Derivatives only when asked:
 * they are needed for mip selection alone. */
static void perspective_barycentrics(const Frame *f, int32_t t, double sx, double sy,
                                     int want_derivatives, Barycentrics *out)
{
    const double *xy = f->tri.screen + 6 * (int64_t)t;
    const float *inv_w = f->tri.inv_w + 3 * (int64_t)t;
    const float *bary = f->tri.bary + 9 * (int64_t)t;
    double lam[3], s[3], dsx[3], dsy[3], den = 0, den_x = 0, den_y = 0;
    double area2 = (xy[2] - xy[0]) * (xy[5] - xy[1]) - (xy[3] - xy[1]) * (xy[4] - xy[0]);
    for (int k = 0; k < 3; k++) {
        int i = (k + 1) % 3, j = (k + 2) % 3;
        double xa = xy[2 * i], ya = xy[2 * i + 1], xb = xy[2 * j], yb = xy[2 * j + 1];
        double a = -(yb - ya), b = xb - xa;
        lam[k] = (a * (sx - xa) + b * (sy - ya)) / area2;
        s[k] = lam[k] * inv_w[k];
        den += s[k];
        dsx[k] = a / area2 * inv_w[k];
        dsy[k] = b / area2 * inv_w[k];
        den_x += dsx[k];
        den_y += dsy[k];
    }
    double lp[3], lpx[3], lpy[3];
    for (int k = 0; k < 3; k++) {
        lp[k] = s[k] / den;
        lpx[k] = (dsx[k] - lp[k] * den_x) / den;
        lpy[k] = (dsy[k] - lp[k] * den_y) / den;
    }
    for (int j = 0; j < 3; j++) {
        out->w[j] = lp[0] * bary[j] + lp[1] * bary[3 + j] + lp[2] * bary[6 + j];
        if (want_derivatives) {
            out->dwdx[j] = lpx[0] * bary[j] + lpx[1] * bary[3 + j] + lpx[2] * bary[6 + j];
            out->dwdy[j] = lpy[0] * bary[j] + lpy[1] * bary[3 + j] + lpy[2] * bary[6 + j];
        }
    }
}

static inline void interpolate(const float *corner, int stride, const double *w, int n, double *out)
{
    for (int c = 0; c < n; c++)
        out[c] = w[0] * corner[c] + w[1] * corner[stride + c] + w[2] * corner[2 * stride + c];
}
