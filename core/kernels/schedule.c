/* The schedulers: parallel loops over triangles (setup, transform, binning)
 * and the tile workers of render_tiles (raster, shade, resolve per tile),
 * both run as jobs of the thread pool (pool.c). */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L   /* clock_gettime under -std=c11 (Python.h sets it in module.c) */
#endif
#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "schedule.h"
#include "raster.h"
#include "resolve.h"
#include "scratch.h"
#include "pool.h"

/* This thread's CPU time: the raster and shade counters (raster_cpu_ms,
 * shade_cpu_ms) leave out the time the thread waited for a core. */
static int64_t now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

/* ---- parallel loops over triangles --------------------------------------- */

typedef struct {
    RangeFn fn;
    void *ctx;
    int64_t n;
    int chunks;
} ParallelLoop;

static void loop_task(PoolJob *job, void *ctx, int seat, int64_t chunk)
{
    const ParallelLoop *p = ctx;
    int64_t done = 0;
    for (; chunk >= 0; chunk = pool_claim(job), done++)
        p->fn(p->ctx, (int)chunk, p->n * chunk / p->chunks, p->n * (chunk + 1) / p->chunks);
    pool_finish(job, done);
}

/* How many chunks parallel_for splits n items into. */
static int parallel_chunks(int threads, int64_t n)
{
    if (threads > MAX_THREADS) threads = MAX_THREADS;
    if (threads < 1 || n < 4096) threads = 1;
    return threads;
}

/* fn over [0, n) in parallel_chunks(threads, n) contiguous chunks, chunk c
 * as fn(ctx, c, ...), each exactly once, all done on return. The calling
 * thread claims chunks as the pool's do (pool.h), so the loop never waits
 * for a thread the OS has not run yet (on a loaded machine that wait was a
 * time slice, milliseconds, per loop: 8 ms for the two of setup_triangles on
 * the 9.8k sphere, 0.3 ms on one thread). Small jobs stay on one thread
 * (waking a worker costs microseconds). */
static void parallel_for(int threads, int64_t n, RangeFn fn, void *ctx)
{
    ParallelLoop loop = {fn, ctx, n, parallel_chunks(threads, n)};
    pool_run(loop.chunks, loop.chunks, loop_task, &loop, SPAWN_DETACHED);
}

/* ---- tile workers ------------------------------------------------------- */

typedef struct {
    const KernelFrame *frame;
    int tile_begin;
    int64_t stats[MAX_THREADS][STATS_COUNT];   /* a row per seat */
    atomic_int failed;
} TileJob;

/* Every remaining tile claimed and reported undone: the render fails, and
 * the job must still end. */
static int64_t drain_tiles(PoolJob *pool_job)
{
    int64_t claimed = 0;
    while (pool_claim(pool_job) >= 0) claimed++;
    return claimed;
}

/* The tile's per-sample visible triangles into out_sample_triangle, as their
 * original indices (screen triangles are clipped pieces, which Cryptomatte
 * must count as the triangle they came from); ids NULL: an empty tile. */
static void write_sample_triangles(const KernelFrame *f, const int32_t *ids, int tx0, int ty0, int tx1, int ty1)
{
    const int samples = f->ip[P_SAMPLES], W = f->ip[P_WIDTH], H = f->ip[P_HEIGHT];
    const size_t n = (size_t)(tx1 - tx0) * samples;
    for (int py = ty0; py < ty1; py++) {
        int32_t *out = f->out_sample_triangle + ((int64_t)(H - 1 - py) * W + tx0) * samples;
        const int32_t *row = ids ? ids + ((size_t)(py - ty0) * TILE_SIZE) * samples : NULL;
        for (size_t i = 0; i < n; i++)
            out[i] = row && row[i] >= 0 ? f->tri.orig[row[i]] : TRIANGLE_NONE;
    }
}

static void tile_task(PoolJob *pool_job, void *ctx, int seat, int64_t first)
{
    TileJob *job = ctx;
    const KernelFrame *f = job->frame;
    const int samples = f->ip[P_SAMPLES];
    const int W = f->ip[P_WIDTH], H = f->ip[P_HEIGHT], tiles_x = f->ip[P_TILES_X];
    const size_t n = (size_t)TILE_SIZE * TILE_SIZE * samples;
    TileScratch *scratch = scratch_take(n);
    /* the lanes' sample layout (a few hundred bytes, made per frame: it depends on the samples) */
    RasterLanes *lanes = scratch ? raster_lanes_new(f) : NULL;
    if (!scratch || !lanes) {
        atomic_store(&job->failed, 1);
        if (scratch) scratch_give(scratch);
        pool_finish(pool_job, 1 + drain_tiles(pool_job));
        return;
    }
    float *depth = scratch->depth;
    int32_t *ids = scratch->ids;
    int32_t *coverage = f->ip[P_PASS_COVERAGE] ? scratch->coverage : NULL;
    PixelBatch *batch = scratch->batch;
    /* counted on this thread's stack and added once at the end: the job's
     * per-seat rows share cache lines, and every triangle updates them */
    int64_t stats[STATS_COUNT] = {0};
    const int variant = lane_variant(f);
    int64_t done = 0;
    for (int64_t item = first; item >= 0; item = pool_claim(pool_job), done++) {
        int tile = job->tile_begin + (int)item;
        int tx0 = (tile % tiles_x) * TILE_SIZE, ty0 = (tile / tiles_x) * TILE_SIZE;
        int tx1 = tx0 + TILE_SIZE < W ? tx0 + TILE_SIZE : W;
        int ty1 = ty0 + TILE_SIZE < H ? ty0 + TILE_SIZE : H;
        /* render region: only its pixels are computed and written */
        if (tx0 < f->ip[P_REGION_X0]) tx0 = f->ip[P_REGION_X0];
        if (ty0 < f->ip[P_REGION_Y0]) ty0 = f->ip[P_REGION_Y0];
        if (tx1 > f->ip[P_REGION_X1]) tx1 = f->ip[P_REGION_X1];
        if (ty1 > f->ip[P_REGION_Y1]) ty1 = f->ip[P_REGION_Y1];
        if (tx0 >= tx1 || ty0 >= ty1) continue;
        int64_t t0 = now_ns();
        if (f->tile_offsets[tile] == f->tile_offsets[tile + 1]) {
            /* no triangle touches the tile (sky, the frame around an object):
             * its background, without clearing and scanning its samples */
            for (int py = ty0; py < ty1; py++) {
                write_background(f, tx0, tx1, py);
                if (coverage)
                    memset(f->out_coverage + ((int64_t)(H - 1 - py) * W + tx0) * samples, 0,
                           (size_t)(tx1 - tx0) * samples * sizeof(int32_t));
            }
            if (f->ip[P_PASS_SAMPLE_TRIANGLE]) write_sample_triangles(f, NULL, tx0, ty0, tx1, ty1);
            stats[S_SHADE_NS] += now_ns() - t0;
            stats[S_TILES]++;
            continue;
        }
        for (size_t i = 0; i < n; i++) { depth[i] = -INFINITY; ids[i] = -1; }
        if (coverage) memset(coverage, 0, n * sizeof(int32_t));
        for (int32_t i = f->tile_offsets[tile]; i < f->tile_offsets[tile + 1]; i++)
            rasterize_triangle(f, lanes, f->tile_triangles[i], tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
        if (coverage)
            for (int py = ty0; py < ty1; py++)
                memcpy(f->out_coverage + ((int64_t)(H - 1 - py) * W + tx0) * samples,
                       coverage + (size_t)(py - ty0) * TILE_SIZE * samples,
                       (size_t)(tx1 - tx0) * samples * sizeof(int32_t));
        if (f->ip[P_PASS_SAMPLE_TRIANGLE]) write_sample_triangles(f, ids, tx0, ty0, tx1, ty1);
        int64_t t1 = now_ns();
        shade_tile(f, tx0, ty0, tx1, ty1, ids, stats, batch, variant);
        int64_t t2 = now_ns();
        stats[S_TRIANGLES_BINNED] += f->tile_offsets[tile + 1] - f->tile_offsets[tile];
        stats[S_RASTER_NS] += t1 - t0;
        stats[S_SHADE_NS] += t2 - t1;
        stats[S_TILES]++;
    }
    for (int i = 0; i < STATS_COUNT; i++) job->stats[seat][i] = stats[i];
    pool_finish(pool_job, done);      /* the last touch of the job: the caller may return now */
    scratch_give(scratch);
    free(lanes);
}

/* Tiles [tile_begin, tile_end) of f on f->ip[P_THREADS] threads, the calling
 * one among them, their statistics added to f->stats; -1 when out of memory.
 * Runs without the GIL. */
static int run_tiles(const KernelFrame *f, int tile_begin, int tile_end)
{
    int threads = f->ip[P_THREADS];
    if (threads < 1) threads = 1;
    TileJob *job = calloc(1, sizeof(TileJob));
    if (!job) return -1;
    job->frame = f;
    job->tile_begin = tile_begin;
    atomic_init(&job->failed, 0);
    pool_run(threads, tile_end - tile_begin, tile_task, job, SPAWN_JOINED);
    for (int i = 0; i < MAX_THREADS; i++)
        for (int s = 0; s < STATS_COUNT; s++) f->stats[s] += job->stats[i][s];
    int failed = atomic_load(&job->failed);
    free(job);
    return failed ? -1 : 0;
}
