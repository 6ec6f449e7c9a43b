/* Perspective-correct barycentrics (interpolate.c): what shading uses. */
#ifndef TESSERA_INTERPOLATE_H
#define TESSERA_INTERPOLATE_H

#include <stdint.h>
#include "kernel_frame.h"

typedef struct {
    double w[3];            /* weights of the original triangle's corners */
    double dwdx[3], dwdy[3];/* their screen derivatives (per pixel) */
} Barycentrics;

/* What the weights of every point of one screen triangle share: its edge
 * coefficients and the screen derivatives of lambda_k / w_k, which are
 * constant over the triangle. A pixel's neighbours mostly show the same
 * triangle, so resolve.c keeps a few of these. */
typedef struct {
    int32_t t;              /* -1: empty */
    int32_t piece;
    double xy[6], ea[3], eb[3], inv_area2;
    double inv_w[3], dsx[3], dsy[3], den_x, den_y;
} TriangleSetup;

static void triangle_setup(const KernelFrame *f, int32_t t, TriangleSetup *ts);

/* Weights at (sx, sy) if it lies in the exact triangle; 0 when it does not. */
static int weights_inside(const KernelFrame *f, const TriangleSetup *ts, double sx, double sy, Barycentrics *out);

/* Weights at screen point (sx, sy) in pixels; derivatives only when asked. */
static void perspective_barycentrics(const KernelFrame *f, const TriangleSetup *ts, double sx, double sy,
                                     int want_derivatives, Barycentrics *out);

/* out[c] = sum_k w[k] corner[k * stride + c], c < n */
static inline void interpolate(const float *corner, int stride, const double *w, int n, double *out)
{
    for (int c = 0; c < n; c++)
        out[c] = w[0] * corner[c] + w[1] * corner[stride + c] + w[2] * corner[2 * stride + c];
}

#endif
