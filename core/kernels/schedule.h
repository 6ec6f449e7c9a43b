/* The schedulers (schedule.c): parallel loops over triangles and the tile
 * workers of render_tiles. */
#ifndef TESSERA_SCHEDULE_H
#define TESSERA_SCHEDULE_H

#include <stdint.h>
#include "kernel_frame.h"

/* One chunk [begin, end) of a parallel loop, on thread `thread`. */
typedef void (*RangeFn)(void *ctx, int thread, int64_t begin, int64_t end);

/* How many chunks parallel_for splits n items into. */
static int parallel_chunks(int threads, int64_t n);
/* fn over [0, n) in parallel_chunks(threads, n) contiguous chunks, chunk c as fn(ctx, c, ...). */
static void parallel_for(int threads, int64_t n, RangeFn fn, void *ctx);
/* Tiles [tile_begin, tile_end) of f on its threads; -1 when out of memory. */
static int run_tiles(const KernelFrame *f, int tile_begin, int tile_end);

#endif
