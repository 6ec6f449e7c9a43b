/* FXAA 3.11, quality preset 12 (Timothy Lottes' algorithm, written from its
 * description): find the local edge by luma contrast, walk along it in both
 * directions until the luma gradient changes, then blend across the edge by
 * the distance to the nearer end, plus a sub-pixel blend for isolated pixels.
 * It runs on the display-referred (sRGB-encoded) image, where luma differences
 * are perceptual; the caller decodes the result back to linear. */
#include <math.h>
#include "post.h"

#define FXAA_EDGE_THRESHOLD 0.166f
#define FXAA_EDGE_THRESHOLD_MIN 0.0833f
#define FXAA_SUBPIX 0.75f

/* preset 12: five search steps along the edge */
static const float fxaa_steps[] = {1.0f, 1.5f, 2.0f, 4.0f, 12.0f};
#define FXAA_STEPS ((int)(sizeof fxaa_steps / sizeof fxaa_steps[0]))

typedef struct { const float *rgba; int w, h; } Image;

static inline float luma_of(const float *p)
{
    return 0.299f * p[0] + 0.587f * p[1] + 0.114f * p[2];
}

static inline const float *pixel_at(const Image *im, int x, int y)
{
    x = x < 0 ? 0 : (x >= im->w ? im->w - 1 : x);
    y = y < 0 ? 0 : (y >= im->h ? im->h - 1 : y);
    return im->rgba + 4 * ((int64_t)y * im->w + x);
}

static inline float luma_at(const Image *im, int x, int y) { return luma_of(pixel_at(im, x, y)); }

/* Bilinear sample at continuous coordinates (pixel centres at +0.5), edges clamped. */
static void sample_bilinear_rgba(const Image *im, float fx, float fy, float out[4])
{
    float x = fx - 0.5f, y = fy - 0.5f;
    int x0 = (int)floorf(x), y0 = (int)floorf(y);
    float ax = x - x0, ay = y - y0;
    const float *a = pixel_at(im, x0, y0), *b = pixel_at(im, x0 + 1, y0);
    const float *c = pixel_at(im, x0, y0 + 1), *d = pixel_at(im, x0 + 1, y0 + 1);
    for (int k = 0; k < 4; k++)
        out[k] = (1 - ax) * (1 - ay) * a[k] + ax * (1 - ay) * b[k] + (1 - ax) * ay * c[k] + ax * ay * d[k];
}

static inline float sample_luma(const Image *im, float fx, float fy)
{
    float s[4];
    sample_bilinear_rgba(im, fx, fy, s);
    return luma_of(s);
}

/* One pixel (x, y) in image coordinates (row 0 at the top). Returns 1 if changed. */
static int fxaa_pixel(const Image *im, int x, int y, float out[4])
{
    float lm = luma_at(im, x, y);
    float ln = luma_at(im, x, y - 1), ls = luma_at(im, x, y + 1);
    float le = luma_at(im, x + 1, y), lw = luma_at(im, x - 1, y);
    float max4 = fmaxf(fmaxf(ln, ls), fmaxf(le, lw)), min4 = fminf(fminf(ln, ls), fminf(le, lw));
    float range_max = fmaxf(max4, lm), range_min = fminf(min4, lm);
    float range = range_max - range_min;
    if (range < fmaxf(FXAA_EDGE_THRESHOLD_MIN, range_max * FXAA_EDGE_THRESHOLD)) return 0;

    float lnw = luma_at(im, x - 1, y - 1), lne = luma_at(im, x + 1, y - 1);
    float lsw = luma_at(im, x - 1, y + 1), lse = luma_at(im, x + 1, y + 1);
    /* sub-pixel aliasing: contrast of the centre against its low-passed neighbourhood */
    float lowpass = (2.0f * (ln + ls + le + lw) + (lnw + lne + lsw + lse)) / 12.0f;
    float subpix = fminf(fabsf(lowpass - lm) / range, 1.0f);
    subpix = (-2.0f * subpix + 3.0f) * subpix * subpix;
    float subpix_blend = subpix * subpix * FXAA_SUBPIX;

    /* edge orientation: horizontal if the vertical luma second derivative dominates */
    float edge_horz = fabsf(-2.0f * lw + lnw + lsw) + 2.0f * fabsf(-2.0f * lm + ln + ls) + fabsf(-2.0f * le + lne + lse);
    float edge_vert = fabsf(-2.0f * ln + lnw + lne) + 2.0f * fabsf(-2.0f * lm + lw + le) + fabsf(-2.0f * ls + lsw + lse);
    int horizontal = edge_horz >= edge_vert;

    float l_neg = horizontal ? ln : lw, l_pos = horizontal ? ls : le;
    float grad_neg = fabsf(l_neg - lm), grad_pos = fabsf(l_pos - lm);
    int neg_side = grad_neg >= grad_pos;            /* the edge lies on the steeper side */
    float gradient = fmaxf(grad_neg, grad_pos);
    float step = neg_side ? -1.0f : 1.0f;           /* across the edge, in pixels */
    float l_pair = 0.5f * (lm + (neg_side ? l_neg : l_pos));

    /* start half a pixel across, on the edge itself; walk along it */
    float px = x + 0.5f, py = y + 0.5f;
    if (horizontal) py += 0.5f * step; else px += 0.5f * step;
    float dx = horizontal ? 1.0f : 0.0f, dy = horizontal ? 0.0f : 1.0f;
    float nx = px - dx, ny = py - dy, qx = px + dx, qy = py + dy;
    float end_n = sample_luma(im, nx, ny) - l_pair, end_p = sample_luma(im, qx, qy) - l_pair;
    float threshold = 0.25f * gradient;
    int done_n = fabsf(end_n) >= threshold, done_p = fabsf(end_p) >= threshold;
    for (int i = 1; i < FXAA_STEPS && !(done_n && done_p); i++) {
        if (!done_n) {
            nx -= dx * fxaa_steps[i]; ny -= dy * fxaa_steps[i];
            end_n = sample_luma(im, nx, ny) - l_pair;
            done_n = fabsf(end_n) >= threshold;
        }
        if (!done_p) {
            qx += dx * fxaa_steps[i]; qy += dy * fxaa_steps[i];
            end_p = sample_luma(im, qx, qy) - l_pair;
            done_p = fabsf(end_p) >= threshold;
        }
    }
    float cx = x + 0.5f, cy = y + 0.5f;
    float dist_n = horizontal ? cx - nx : cy - ny;
    float dist_p = horizontal ? qx - cx : qy - cy;
    int nearer_n = dist_n < dist_p;
    float dist = fminf(dist_n, dist_p);
    /* blend only if the nearer end's luma moves away from the centre's side of the edge */
    int centre_below = lm - l_pair < 0;
    int good = ((nearer_n ? end_n : end_p) < 0) != centre_below;
    float edge_blend = good ? 0.5f - dist / (dist_n + dist_p) : 0.0f;
    float offset = fmaxf(edge_blend, subpix_blend);
    if (horizontal) cy += offset * step; else cx += offset * step;
    sample_bilinear_rgba(im, cx, cy, out);
    return 1;
}

static void fxaa_rows(const float *in, float *out, uint8_t *changed, int w, int h, int y0, int y1)
{
    Image im = {in, w, h};
    for (int y = y0; y < y1; y++)
        for (int x = 0; x < w; x++) {
            int64_t o = (int64_t)y * w + x;
            if (fxaa_pixel(&im, x, y, out + 4 * o)) {
                changed[o] = 1;
            } else {
                for (int k = 0; k < 4; k++) out[4 * o + k] = in[4 * o + k];
                changed[o] = 0;
            }
        }
}
