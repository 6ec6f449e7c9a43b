/* Tile workers' scratch buffers, kept between frames (scratch.c). */
#ifndef TESSERA_SCRATCH_H
#define TESSERA_SCRATCH_H

#include <stddef.h>
#include <stdint.h>
#include "resolve.h"

typedef struct TileScratch {
    size_t capacity;            /* samples the buffers below hold */
    float *depth;
    int32_t *ids, *coverage;
    PixelBatch *batch;
    struct TileScratch *next;   /* in the free list */
} TileScratch;

/* A scratch set holding at least `samples` per buffer, or NULL when out of memory. */
static TileScratch *scratch_take(size_t samples);
/* Back to the free list for the next worker, of this frame or the next. */
static void scratch_give(TileScratch *s);

#endif
