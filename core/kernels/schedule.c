/* The schedulers: parallel loops over triangles (setup, transform, binning)
 * and the tile workers of render_tiles (raster, shade, resolve per tile). */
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

/* This thread's CPU time: the raster and shade counters (raster_cpu_ms,
 * shade_cpu_ms) leave out the time the thread waited for a core. */
static int64_t now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

/* ---- parallel loops over triangles --------------------------------------- */

/* One parallel loop's shared state, on the heap: a thread the OS starts only
 * after the loop is over still reads it (finds no chunk left, and leaves). */
typedef struct {
    RangeFn fn;
    void *ctx;
    int64_t n;
    int chunks;
    atomic_int next, done, refs;
    pthread_mutex_t lock;
    pthread_cond_t finished;
} ParallelLoop;

static void loop_release(ParallelLoop *p)
{
    if (atomic_fetch_sub(&p->refs, 1) != 1) return;
    pthread_mutex_destroy(&p->lock);
    pthread_cond_destroy(&p->finished);
    free(p);
}

/* Chunks claimed one at a time until none is left. */
static void loop_run(ParallelLoop *p)
{
    for (;;) {
        int c = atomic_fetch_add(&p->next, 1);
        if (c >= p->chunks) return;
        p->fn(p->ctx, c, p->n * c / p->chunks, p->n * (c + 1) / p->chunks);
        if (atomic_fetch_add(&p->done, 1) + 1 == p->chunks) {
            pthread_mutex_lock(&p->lock);
            pthread_cond_signal(&p->finished);
            pthread_mutex_unlock(&p->lock);
        }
    }
}

static void *loop_worker(void *arg)
{
    loop_run(arg);
    loop_release(arg);
    return NULL;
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
 * thread claims chunks as the started ones do, so the loop never waits for a
 * thread the OS has not run yet (on a loaded machine that wait was a time
 * slice, milliseconds, per loop: 8 ms for the two of setup_triangles on the
 * 9.8k sphere, 0.3 ms on one thread); threads are detached, and one starting
 * late finds every chunk taken. Small jobs stay on one thread (a spawn costs
 * tens of microseconds). */
static void parallel_for(int threads, int64_t n, RangeFn fn, void *ctx)
{
    int chunks = parallel_chunks(threads, n);
    ParallelLoop *p = chunks > 1 ? malloc(sizeof(ParallelLoop)) : NULL;
    if (!p || pthread_mutex_init(&p->lock, NULL) != 0) {
        free(p);
        for (int c = 0; c < chunks; c++) fn(ctx, c, n * c / chunks, n * (c + 1) / chunks);
        return;
    }
    pthread_cond_init(&p->finished, NULL);
    p->fn = fn; p->ctx = ctx; p->n = n; p->chunks = chunks;
    atomic_init(&p->next, 0);
    atomic_init(&p->done, 0);
    atomic_init(&p->refs, 1);
    pthread_attr_t attr;
    int detached = pthread_attr_init(&attr) == 0;
    if (detached) pthread_attr_setdetachstate(&attr, PTHREAD_CREATE_DETACHED);
    for (int i = 0; i < chunks - 1 && detached; i++) {
        pthread_t handle;
        atomic_fetch_add(&p->refs, 1);
        if (pthread_create(&handle, &attr, loop_worker, p) != 0) {
            atomic_fetch_sub(&p->refs, 1);   /* this thread takes its chunks */
            break;
        }
    }
    if (detached) pthread_attr_destroy(&attr);
    loop_run(p);
    pthread_mutex_lock(&p->lock);
    while (atomic_load(&p->done) < chunks) pthread_cond_wait(&p->finished, &p->lock);
    pthread_mutex_unlock(&p->lock);
    loop_release(p);
}

/* ---- tile workers ------------------------------------------------------- */

typedef struct {
    const KernelFrame *frame;
    atomic_int next_tile;
    int tile_end;
    int64_t stats[MAX_THREADS][STATS_COUNT];
    int failed;
} TileJob;

typedef struct { TileJob *job; int index; } Worker;

static void *tile_worker(void *arg)
{
    Worker *w = (Worker *)arg;
    TileJob *job = w->job;
    const KernelFrame *f = job->frame;
    const int samples = f->ip[P_SAMPLES];
    const int W = f->ip[P_WIDTH], H = f->ip[P_HEIGHT], tiles_x = f->ip[P_TILES_X];
    const size_t n = (size_t)TILE_SIZE * TILE_SIZE * samples;
    TileScratch *scratch = scratch_take(n);
    /* the lanes' sample layout (a few hundred bytes, made per frame: it depends on the samples) */
    RasterLanes *lanes = scratch ? raster_lanes_new(f) : NULL;
    if (!scratch || !lanes) {
        job->failed = 1;
        if (scratch) scratch_give(scratch);
        return NULL;
    }
    float *depth = scratch->depth;
    int32_t *ids = scratch->ids;
    int32_t *coverage = f->ip[P_PASS_COVERAGE] ? scratch->coverage : NULL;
    PixelBatch *batch = scratch->batch;
    /* counted on this thread's stack and added once at the end: the job's
     * per-thread rows share cache lines, and every triangle updates them */
    int64_t stats[STATS_COUNT] = {0};
    const int variant = lane_variant(f);
    for (;;) {
        int tile = atomic_fetch_add(&job->next_tile, 1);
        if (tile >= job->tile_end) break;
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
        for (size_t i = 0; i < n; i++) { depth[i] = -INFINITY; ids[i] = -1; }
        if (coverage) memset(coverage, 0, n * sizeof(int32_t));
        for (int32_t i = f->tile_offsets[tile]; i < f->tile_offsets[tile + 1]; i++)
            rasterize_triangle(f, lanes, f->tile_triangles[i], tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
        if (coverage)
            for (int py = ty0; py < ty1; py++)
                memcpy(f->out_coverage + ((int64_t)(H - 1 - py) * W + tx0) * samples,
                       coverage + (size_t)(py - ty0) * TILE_SIZE * samples,
                       (size_t)(tx1 - tx0) * samples * sizeof(int32_t));
        int64_t t1 = now_ns();
        shade_tile(f, tx0, ty0, tx1, ty1, ids, stats, batch, variant);
        int64_t t2 = now_ns();
        stats[S_TRIANGLES_BINNED] += f->tile_offsets[tile + 1] - f->tile_offsets[tile];
        stats[S_RASTER_NS] += t1 - t0;
        stats[S_SHADE_NS] += t2 - t1;
        stats[S_TILES]++;
    }
    for (int i = 0; i < STATS_COUNT; i++) job->stats[w->index][i] = stats[i];
    scratch_give(scratch);
    free(lanes);
    return NULL;
}

/* Tiles [tile_begin, tile_end) of f on f->ip[P_THREADS] threads, the calling
 * one among them, their statistics added to f->stats; -1 when out of memory.
 * Runs without the GIL. */
static int run_tiles(const KernelFrame *f, int tile_begin, int tile_end)
{
    int threads = f->ip[P_THREADS];
    if (threads < 1) threads = 1;
    if (threads > MAX_THREADS) threads = MAX_THREADS;
    TileJob *job = calloc(1, sizeof(TileJob));
    Worker workers[MAX_THREADS];
    pthread_t handles[MAX_THREADS];
    if (!job) return -1;
    job->frame = f;
    atomic_init(&job->next_tile, tile_begin);
    job->tile_end = tile_end;

    int started = 0;
    for (int i = 0; i < threads; i++) {
        workers[i].job = job;
        workers[i].index = i;
        if (i == threads - 1 || pthread_create(&handles[i], NULL, tile_worker, &workers[i]) != 0) {
            tile_worker(&workers[i]);  /* last worker (or a failed spawn) runs on this thread */
            break;
        }
        started++;
    }
    for (int i = 0; i < started; i++) pthread_join(handles[i], NULL);

    for (int i = 0; i < threads; i++)
        for (int s = 0; s < STATS_COUNT; s++) f->stats[s] += job->stats[i][s];
    int failed = job->failed;
    free(job);
    return failed ? -1 : 0;
}
