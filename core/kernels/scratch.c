/* Tile workers' scratch buffers, kept between frames: a frame allocates
 * nothing once the first has run (a worker's PixelBatch alone is a few
 * hundred kilobytes, which malloc maps and the kernel zeroes anew each time).
 * A free list under a lock serves any number of concurrent render_tiles
 * calls; it holds at most as many sets as workers ever ran at once. */
#include <pthread.h>
#include <stdlib.h>
#include "scratch.h"

static pthread_mutex_t scratch_lock = PTHREAD_MUTEX_INITIALIZER;
static TileScratch *scratch_free = NULL;

/* A fork while another thread holds the lock would leave it locked in the
 * child, whose only thread is the forking one; held across the fork, it is
 * free on both sides (the sets other threads had are lost to the child). */
static void scratch_lock_for_fork(void) { pthread_mutex_lock(&scratch_lock); }
static void scratch_unlock_after_fork(void) { pthread_mutex_unlock(&scratch_lock); }
static void scratch_register_fork_handlers(void)
{
    pthread_atfork(scratch_lock_for_fork, scratch_unlock_after_fork, scratch_unlock_after_fork);
}

static TileScratch *scratch_take(size_t samples)
{
    static pthread_once_t once = PTHREAD_ONCE_INIT;
    pthread_once(&once, scratch_register_fork_handlers);
    pthread_mutex_lock(&scratch_lock);
    TileScratch *s = scratch_free;
    if (s) scratch_free = s->next;
    pthread_mutex_unlock(&scratch_lock);
    if (!s) {
        s = calloc(1, sizeof *s);
        if (!s) return NULL;
        s->batch = malloc(sizeof(PixelBatch));
        if (!s->batch) { free(s); return NULL; }
        pixel_batch_init(s->batch);
    }
    if (s->capacity < samples) {
        free(s->depth); free(s->ids); free(s->coverage);
        s->depth = malloc(samples * sizeof(float));
        s->ids = malloc(samples * sizeof(int32_t));
        s->coverage = malloc(samples * sizeof(int32_t));
        s->capacity = samples;
        if (!s->depth || !s->ids || !s->coverage) {
            s->capacity = 0;
            scratch_give(s);
            return NULL;
        }
    }
    return s;
}

static void scratch_give(TileScratch *s)
{
    pthread_mutex_lock(&scratch_lock);
    s->next = scratch_free;
    scratch_free = s;
    pthread_mutex_unlock(&scratch_lock);
}
