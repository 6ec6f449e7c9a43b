/* Binning (bin.c): what the tile scheduler calls. */
#ifndef TESSERA_BIN_H
#define TESSERA_BIN_H

#include <stdint.h>

/* The triangles are split into the same chunks for counting and filling;
 * chunk c's triangles go into each tile after those of chunks before it. */
typedef struct {
    const int32_t *bbox; int tiles_x, tiles_y;
    int32_t *chunk_counts;      /* chunks x tiles */
    int32_t *cursors;           /* chunks x tiles: where chunk c writes next in each tile */
    int32_t *tile_triangles;
} BinJob;

/* parallel_for ranges over triangles: count, then fill (module.c sets the cursors). */
static void bin_count_range(void *ctx, int chunk, int64_t begin, int64_t end);
static void bin_fill_range(void *ctx, int chunk, int64_t begin, int64_t end);

#endif
