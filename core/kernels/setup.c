/* Triangle setup for the triangles that need no clipping (nearly all of them).
 *
 * The same steps as core/raster.py's setup_triangles, in one pass per triangle
 * instead of a dozen NumPy passes over the whole mesh: perspective divide and
 * the notes' viewport transform, snapping to SUBPIXEL_BITS fixed point, the
 * exact int64 area, orientation, culling, the bounding box, reversed-Z keys.
 * A triangle that crosses a clip plane is only flagged; clip.c clips those in
 * homogeneous space and sets the pieces up. */
#include <math.h>
#include <string.h>
#include "setup.h"
#include "records.h"

/* int64 arithmetic that wraps around as NumPy's does, so that even a
 * garbage vertex (a NaN snapped to INT64_MIN) gives NumPy's records, not
 * undefined behaviour. Inside the guard band nothing wraps. */
static inline int64_t wrap_sub(int64_t a, int64_t b) { return (int64_t)((uint64_t)a - (uint64_t)b); }
static inline int64_t wrap_add(int64_t a, int64_t b) { return (int64_t)((uint64_t)a + (uint64_t)b); }
static inline int64_t wrap_mul(int64_t a, int64_t b) { return (int64_t)((uint64_t)a * (uint64_t)b); }
static inline int64_t floor_shift(int64_t v) { return v >> SUBPIXEL_BITS; }   /* arithmetic: floors */
static inline int64_t min64(int64_t a, int64_t b) { return a < b ? a : b; }
static inline int64_t max64(int64_t a, int64_t b) { return a > b ? a : b; }

static inline int outside_planes(const double v[4], double guard_x, double guard_y)
{
    double x = v[0], y = v[1], z = v[2], w = v[3];
    return (z + w < 0) | (w - z < 0) << 1 | (guard_x * w - x < 0) << 2 | (x + guard_x * w < 0) << 3
         | (guard_y * w - y < 0) << 4 | (y + guard_y * w < 0) << 5;
}

static inline Placement place_triangle(const int64_t fx[3], const int64_t fy[3], const int region[4], int culling,
                                       int32_t bbox[4])
{
    int64_t area2 = wrap_sub(wrap_mul(wrap_sub(fx[1], fx[0]), wrap_sub(fy[2], fy[0])),
                             wrap_mul(wrap_sub(fy[1], fy[0]), wrap_sub(fx[2], fx[0])));
    if (area2 == 0) return PLACE_DEGENERATE;
    int back = area2 < 0;
    if (back && culling) return PLACE_CULLED;
    int64_t lo_x = min64(min64(fx[0], fx[1]), fx[2]), hi_x = max64(max64(fx[0], fx[1]), fx[2]);
    int64_t lo_y = min64(min64(fy[0], fy[1]), fy[2]), hi_y = max64(max64(fy[0], fy[1]), fy[2]);
    /* samples of pixel i lie in [i, i+1] * ONE: ceil(lo / ONE) - 1 .. floor(hi / ONE) */
    int64_t b[4] = {wrap_sub(wrap_sub(0, floor_shift(wrap_sub(0, lo_x))), 1),
                    wrap_sub(wrap_sub(0, floor_shift(wrap_sub(0, lo_y))), 1),
                    wrap_add(floor_shift(hi_x), 1), wrap_add(floor_shift(hi_y), 1)};
    for (int c = 0; c < 4; c++)   /* np.clip: min(max(b, lo), hi) */
        bbox[c] = (int32_t)min64(max64(b[c], region[c & 1]), region[2 + (c & 1)]);
    if (bbox[2] <= bbox[0] || bbox[3] <= bbox[1]) return PLACE_OFFSCREEN;
    return back ? PLACE_BACK : PLACE_FRONT;
}

static void setup_vertices_range(void *ctx, int thread, int64_t begin, int64_t end)
{
    SetupJob *j = ctx;
    const double half_w = j->width * 0.5, half_h = j->height * 0.5;
    (void)thread;
    for (int64_t i = begin; i < end; i++) {
        const double *v = j->clip_vertices + 4 * i;
        double x = v[0], y = v[1], z = v[2], w = v[3];
        ScreenVertex *o = j->screen_vertices + i;
        o->outside = outside_planes(v, j->guard_x, j->guard_y);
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
    int planes = 0;
    for (int64_t t = begin; t < end; t++) {
        const ScreenVertex *v[3];
        int outside = 0;
        for (int c = 0; c < 3; c++) {
            v[c] = j->screen_vertices + j->corner_vertex[3 * t + c];
            outside |= v[c]->outside;
        }
        j->needs_clip[t] = (uint8_t)(outside != 0);
        planes |= outside;
        if (outside) { clipped++; continue; }
        int64_t fx[3] = {v[0]->fx, v[1]->fx, v[2]->fx}, fy[3] = {v[0]->fy, v[1]->fy, v[2]->fy};
        int32_t b[4];
        Placement place = place_triangle(fx, fy, j->region, j->backface_culling, b);
        if (place == PLACE_DEGENERATE) { degenerate++; continue; }
        if (place == PLACE_CULLED) { culled++; continue; }
        if (place == PLACE_OFFSCREEN) { offscreen++; continue; }
        int back = place == PLACE_BACK;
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
        for (int c = 0; c < 4; c++) j->bbox[4 * k + c] = b[c];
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
    j->chunk[thread].planes = planes;
}

static void move_records(int32_t *xy, double *screen, int32_t *bbox, float *depth, float *inv_w, int32_t *piece,
                         int32_t *orig, int64_t to, int64_t from, int64_t rows)
{
    if (to == from || rows <= 0) return;
    memmove(xy + 6 * to, xy + 6 * from, (size_t)rows * 6 * sizeof(int32_t));
    memmove(screen + 6 * to, screen + 6 * from, (size_t)rows * 6 * sizeof(double));
    memmove(bbox + 4 * to, bbox + 4 * from, (size_t)rows * 4 * sizeof(int32_t));
    memmove(depth + 3 * to, depth + 3 * from, (size_t)rows * 3 * sizeof(float));
    memmove(inv_w + 3 * to, inv_w + 3 * from, (size_t)rows * 3 * sizeof(float));
    memmove(piece + to, piece + from, (size_t)rows * sizeof(int32_t));
    memmove(orig + to, orig + from, (size_t)rows * sizeof(int32_t));
}

/* Close the gaps between the chunks' kept rows (the first chunk is in place). */
static int64_t setup_compact(SetupJob *j, int chunks)
{
    int64_t at = j->chunk[0].kept;
    for (int i = 1; i < chunks; i++) {
        MOVE_RECORDS(j, at, j->chunk[i].begin, j->chunk[i].kept);
        at += j->chunk[i].kept;
    }
    return at;
}
