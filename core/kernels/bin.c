/* Binning: each screen triangle's index is appended to the list of every tile
 * its bounding box touches. Triangle order is kept inside a tile, so the depth
 * test's tie-break (first submitted wins) does not depend on threads.
 * Two passes over the bounding boxes (count, then fill into offsets computed
 * by the caller) so no list ever grows, each on all threads. */
#include "bin.h"
#include "limits.h"

static void bin_tile_range(const int32_t *bbox, int tiles_x, int tiles_y,
                           int *tx0, int *ty0, int *tx1, int *ty1)
{
    *tx0 = bbox[0] / TILE_SIZE;
    *ty0 = bbox[1] / TILE_SIZE;
    *tx1 = (bbox[2] - 1) / TILE_SIZE + 1;
    *ty1 = (bbox[3] - 1) / TILE_SIZE + 1;
    if (*tx1 > tiles_x) *tx1 = tiles_x;
    if (*ty1 > tiles_y) *ty1 = tiles_y;
}

static void bin_count_range(void *ctx, int chunk, int64_t begin, int64_t end)
{
    BinJob *j = ctx;
    int32_t *counts = j->chunk_counts + (int64_t)chunk * j->tiles_x * j->tiles_y;
    for (int64_t t = begin; t < end; t++) {
        int tx0, ty0, tx1, ty1;
        bin_tile_range(j->bbox + 4 * t, j->tiles_x, j->tiles_y, &tx0, &ty0, &tx1, &ty1);
        for (int ty = ty0; ty < ty1; ty++)
            for (int tx = tx0; tx < tx1; tx++)
                counts[ty * j->tiles_x + tx]++;
    }
}

static void bin_fill_range(void *ctx, int chunk, int64_t begin, int64_t end)
{
    BinJob *j = ctx;
    int32_t *cursor = j->cursors + (int64_t)chunk * j->tiles_x * j->tiles_y;
    for (int64_t t = begin; t < end; t++) {
        int tx0, ty0, tx1, ty1;
        bin_tile_range(j->bbox + 4 * t, j->tiles_x, j->tiles_y, &tx0, &ty0, &tx1, &ty1);
        for (int ty = ty0; ty < ty1; ty++)
            for (int tx = tx0; tx < tx1; tx++)
                j->tile_triangles[cursor[ty * j->tiles_x + tx]++] = (int32_t)t;
    }
}
