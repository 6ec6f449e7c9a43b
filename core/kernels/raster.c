/* Rasterization and the depth test: edge functions over the bounding box.
 *
 * The inside test is the notes' cross product, E(p) = (b - a) x (p - a) for each
 * edge a -> b of a counter-clockwise triangle, evaluated exactly in 64-bit
 * fixed point. The top-left rule (an edge owns its samples when it is a left
 * edge, going down, or a top edge, going left) gives a sample on an edge shared
 * by two triangles to exactly one of them: the shared edge runs in opposite
 * directions in the two, and the rule is antisymmetric. */
#include "raster.h"

/* Bounding boxes of at most this many pixels are tested without row spans
 * (a triangle inside one pixel has a box of 2 x 2 to 3 x 3: setup widens it
 * by a pixel each way for samples on pixel edges). */
#define SMALL_BOX_PIXELS 16

static inline int64_t floor_div(int64_t n, int64_t d)   /* d > 0 */
{
    int64_t q = n / d;
    return (n % d != 0 && n < 0) ? q - 1 : q;
}

static inline int edge_is_top_left(int64_t dx, int64_t dy)
{
    return dy < 0 || (dy == 0 && dx < 0);
}

/* Edge k is opposite vertex k, so E_k / (2 area) is vertex k's barycentric. */
static void edge_setup(const int32_t *xy, EdgeSetup *e)
{
    for (int k = 0; k < 3; k++) {
        int i = (k + 1) % 3, j = (k + 2) % 3;
        int64_t xa = xy[2 * i], ya = xy[2 * i + 1], xb = xy[2 * j], yb = xy[2 * j + 1];
        e->a[k] = -(yb - ya);
        e->b[k] = xb - xa;
        e->c[k] = -(e->a[k] * xa + e->b[k] * ya);
        e->bias[k] = edge_is_top_left(xb - xa, yb - ya) ? 0 : -1;
    }
    int64_t area2 = e->c[0] + e->a[0] * xy[0] + e->b[0] * xy[1];
    e->inv_area2 = 1.0 / (double)area2;
}

/* Rasterize screen triangle t into one tile's sample buffers (depth keys and
 * triangle ids, SAMPLES interleaved per pixel), one sample at a time, in
 * exact 64-bit arithmetic: TESSERA_RASTER=scalar, and the block rasterizer's
 * path for triangles too large for its 32-bit lanes (raster_blocks.c).
 * Reversed Z: larger is nearer; strict '>' lets the earlier triangle keep a
 * tie. `coverage`, when asked for, counts every triangle that covers a sample
 * (the overdraw pass, and the watertightness tests' additive buffer). */
__attribute__((optimize("fp-contract=off")))
static void rasterize_triangle_scalar(const KernelFrame *f, int32_t t, int tx0, int ty0, int tx1, int ty1,
                               float *depth, int32_t *ids, int32_t *coverage, int64_t *stats)
{
    const int32_t *xy = f->tri.xy + 6 * (int64_t)t;
    const int32_t *bb = f->tri.bbox + 4 * (int64_t)t;
    const float *dz = f->tri.depth + 3 * (int64_t)t;
    const int samples = f->ip[P_SAMPLES];
    int x0 = bb[0] > tx0 ? bb[0] : tx0, x1 = bb[2] < tx1 ? bb[2] : tx1;
    int y0 = bb[1] > ty0 ? bb[1] : ty0, y1 = bb[3] < ty1 ? bb[3] : ty1;
    if (x0 >= x1 || y0 >= y1) return;

    EdgeSetup e;
    edge_setup(xy, &e);
    /* Depth as a plane in fixed-point screen coordinates: exact barycentric
     * weights in double, so the key is as precise as its float32 storage. */
    const double d[3] = {dz[0], dz[1], dz[2]};
    int64_t sample_e[MAX_SAMPLES][3];
    for (int s = 0; s < samples; s++)
        for (int k = 0; k < 3; k++)
            sample_e[s][k] = e.a[k] * f->sample_xy[2 * s] + e.b[k] * f->sample_xy[2 * s + 1] + e.bias[k];

    /* Each row is walked only over the span of pixels that can hold a covered
     * sample. An edge function is linear in the pixel index px: "some sample
     * of the pixel is inside edge k" needs A px + C + reach_k >= 0, reach_k
     * being the largest of that edge's per-sample offsets (with one sample,
     * exactly the test at the pixel centre). Long thin triangles (wires)
     * otherwise test every sample of a mostly empty bounding box. The exact
     * per-sample tests below decide coverage either way. */
    int64_t reach[3];
    for (int k = 0; k < 3; k++) {
        reach[k] = INT64_MIN;       /* samples >= 1: the largest offset replaces it */
        for (int s = 0; s < samples; s++) reach[k] = sample_e[s][k] > reach[k] ? sample_e[s][k] : reach[k];
    }

    const int tile_w = TILE_SIZE;
    /* A box of a few pixels is cheaper to test whole than to bound row by row
     * (three 64-bit divisions a row); most triangles of a dense mesh are that small. */
    const int small = (x1 - x0) * (y1 - y0) <= SMALL_BOX_PIXELS;
    int64_t tested = 0, written = 0;
    for (int py = y0; py < y1; py++) {
        int64_t lo = x0, hi = x1 - 1;
        for (int k = 0; k < 3 && lo <= hi && !small; k++) {
            int64_t A = e.a[k] << SUBPIXEL_BITS;
            int64_t C = e.b[k] * ((int64_t)py << SUBPIXEL_BITS) + e.c[k] + reach[k];
            if (A > 0) {
                int64_t bound = floor_div(-C + A - 1, A);   /* ceil(-C / A) */
                if (bound > lo) lo = bound;
            } else if (A < 0) {
                int64_t bound = floor_div(C, -A);
                if (bound < hi) hi = bound;
            } else if (C < 0) {
                hi = lo - 1;
            }
        }
        if (lo > hi) continue;
        int64_t row[3];
        for (int k = 0; k < 3; k++)
            row[k] = e.a[k] * (lo << SUBPIXEL_BITS) + e.b[k] * ((int64_t)py << SUBPIXEL_BITS) + e.c[k];
        for (int px = (int)lo; px <= hi; px++) {
            int base = ((py - ty0) * tile_w + (px - tx0)) * samples;
            /* without spans, a pixel no sample of which can be inside is passed
             * over with one test per edge (its largest value over the pixel) */
            int may_cover = !small || ((row[0] + reach[0]) | (row[1] + reach[1]) | (row[2] + reach[2])) >= 0;
            for (int s = 0; s < samples && may_cover; s++) {
                int64_t e0 = row[0] + sample_e[s][0];
                int64_t e1 = row[1] + sample_e[s][1];
                int64_t e2 = row[2] + sample_e[s][2];
                tested++;
                if (!edges_inside(e0, e1, e2)) continue;
                if (coverage) coverage[base + s]++;
                /* undo the bias so the weights are the true barycentrics */
                const double w[3] = {(double)(e0 - e.bias[0]), (double)(e1 - e.bias[1]), (double)(e2 - e.bias[2])};
                float key = (float)depth_plane(w, d, e.inv_area2);
                if (key > depth[base + s]) {
                    depth[base + s] = key;
                    ids[base + s] = t;
                    written++;
                }
            }
            for (int k = 0; k < 3; k++) row[k] += e.a[k] << SUBPIXEL_BITS;
        }
    }
    stats[S_SAMPLES_TESTED] += tested;
    stats[S_SAMPLES_WRITTEN] += written;
}
