/* Triangle setup for the triangles that need no clipping (nearly all of them).
 *
 * The same steps as core/raster.py's setup_triangles, in one pass per triangle
 * instead of a dozen NumPy passes over the whole mesh: perspective divide and
 * the notes' viewport transform, snapping to SUBPIXEL_BITS fixed point, the
 * exact int64 area, orientation, culling, the bounding box, reversed-Z keys.
 * A triangle that crosses a clip plane is only flagged; core/clip.py clips
 * those in homogeneous space and raster.py sets the pieces up. */
#include <math.h>
#include <string.h>
#include "setup.h"
#include "records.h"

static inline int64_t floor_shift(int64_t v) { return v >> SUBPIXEL_BITS; }   /* arithmetic: floors */

static void setup_vertices_range(void *ctx, int thread, int64_t begin, int64_t end)
{
    SetupJob *j = ctx;
    const double half_w = j->width * 0.5, half_h = j->height * 0.5;
    (void)thread;
    for (int64_t i = begin; i < end; i++) {
        const double *v = j->clip_vertices + 4 * i;
        double x = v[0], y = v[1], z = v[2], w = v[3];
        ScreenVertex *o = j->screen_vertices + i;
        o->outside = (z + w < 0) | (w - z < 0) << 1 | (j->guard_x * w - x < 0) << 2 | (x + j->guard_x * w < 0) << 3
                   | (j->guard_y * w - y < 0) << 4 | (y + j->guard_y * w < 0) << 5;
        if (o->outside) continue;     /* its triangles are clipped: nothing else is read */
        o->sx = (x / w + 1.0) * half_w;
        o->sy = (y / w + 1.0) * half_h;
        /* nearbyint under the default rounding mode: ties to even, as np.rint;
         * inside the guard band the fixed-point values fit 32 bits */
        o->fx = (int32_t)nearbyint(o->sx * SUBPIXEL_ONE);
        o->fy = (int32_t)nearbyint(o->sy * SUBPIXEL_ONE);
        o->depth = (float)((w - z) / w);
        o->inv_w = (float)(1.0 / w);
    }
}

static void setup_range(void *ctx, int thread, int64_t begin, int64_t end)
{
    SetupJob *j = ctx;
    int64_t k = begin, degenerate = 0, culled = 0, offscreen = 0, clipped = 0;
    for (int64_t t = begin; t < end; t++) {
        const ScreenVertex *v[3];
        int outside = 0;
        for (int c = 0; c < 3; c++) {
            v[c] = j->screen_vertices + j->corner_vertex[3 * t + c];
            outside |= v[c]->outside;
        }
        j->needs_clip[t] = (uint8_t)(outside != 0);
        if (outside) { clipped++; continue; }
        int64_t fx[3] = {v[0]->fx, v[1]->fx, v[2]->fx}, fy[3] = {v[0]->fy, v[1]->fy, v[2]->fy};
        int64_t area2 = (fx[1] - fx[0]) * (fy[2] - fy[0]) - (fy[1] - fy[0]) * (fx[2] - fx[0]);
        if (area2 == 0) { degenerate++; continue; }
        int back = area2 < 0;
        if (back && j->backface_culling) { culled++; continue; }
        int64_t lo_x = fx[0] < fx[1] ? fx[0] : fx[1], hi_x = fx[0] > fx[1] ? fx[0] : fx[1];
        int64_t lo_y = fy[0] < fy[1] ? fy[0] : fy[1], hi_y = fy[0] > fy[1] ? fy[0] : fy[1];
        lo_x = lo_x < fx[2] ? lo_x : fx[2]; hi_x = hi_x > fx[2] ? hi_x : fx[2];
        lo_y = lo_y < fy[2] ? lo_y : fy[2]; hi_y = hi_y > fy[2] ? hi_y : fy[2];
        /* samples of pixel i lie in [i, i+1] * ONE: ceil(lo / ONE) - 1 .. floor(hi / ONE) */
        int64_t b[4] = {-floor_shift(-lo_x) - 1, -floor_shift(-lo_y) - 1, floor_shift(hi_x) + 1, floor_shift(hi_y) + 1};
        for (int c = 0; c < 4; c++) {
            int64_t lo = j->region[c & 1], hi = j->region[2 + (c & 1)];
            b[c] = b[c] < lo ? lo : (b[c] > hi ? hi : b[c]);
        }
        if (b[2] <= b[0] || b[3] <= b[1]) { offscreen++; continue; }
        /* clockwise: swap vertices 1 and 2 so the rasterizer sees one winding */
        int order[3] = {0, back ? 2 : 1, back ? 1 : 2};
        for (int c = 0; c < 3; c++) {
            const ScreenVertex *sv = v[order[c]];
            j->xy[6 * k + 2 * c] = sv->fx;
            j->xy[6 * k + 2 * c + 1] = sv->fy;
            j->screen[6 * k + 2 * c] = sv->sx;
            j->screen[6 * k + 2 * c + 1] = sv->sy;
            j->depth[3 * k + c] = sv->depth;
            j->inv_w[3 * k + c] = sv->inv_w;
        }
        for (int c = 0; c < 4; c++) j->bbox[4 * k + c] = (int32_t)b[c];
        j->piece[k] = back ? PIECE_SWAPPED : PIECE_WHOLE;
        j->orig[k] = (int32_t)t;
        k++;
    }
    j->chunk[thread].begin = begin;
    j->chunk[thread].kept = k - begin;
    j->chunk[thread].degenerate = degenerate;
    j->chunk[thread].culled = culled;
    j->chunk[thread].offscreen = offscreen;
    j->chunk[thread].clipped = clipped;
}

/* Close the gaps between the chunks' kept rows (the first chunk is in place). */
static int64_t setup_compact(SetupJob *j, int chunks)
{
    int64_t at = j->chunk[0].kept;
    for (int i = 1; i < chunks; i++) {
        int64_t from = j->chunk[i].begin, n = j->chunk[i].kept;
        if (from != at && n > 0) {
            memmove(j->xy + 6 * at, j->xy + 6 * from, (size_t)n * 6 * sizeof(int32_t));
            memmove(j->screen + 6 * at, j->screen + 6 * from, (size_t)n * 6 * sizeof(double));
            memmove(j->bbox + 4 * at, j->bbox + 4 * from, (size_t)n * 4 * sizeof(int32_t));
            memmove(j->depth + 3 * at, j->depth + 3 * from, (size_t)n * 3 * sizeof(float));
            memmove(j->inv_w + 3 * at, j->inv_w + 3 * from, (size_t)n * 3 * sizeof(float));
            memmove(j->piece + at, j->piece + from, (size_t)n * sizeof(int32_t));
            memmove(j->orig + at, j->orig + from, (size_t)n * sizeof(int32_t));
        }
        at += n;
    }
    return at;
}
