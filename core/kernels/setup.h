/* Triangle setup of the unclipped triangles (setup.c). */
#ifndef TESSERA_SETUP_H
#define TESSERA_SETUP_H

#include <stdint.h>
#include "limits.h"

/* Each vertex is projected and snapped once, not once per triangle using it
 * (six on average in a closed mesh): the same expressions as NumPy's, so the
 * records are bit for bit those of core/raster.py's setup_triangles. */
typedef struct {
    double sx, sy;                 /* pixels, unsnapped */
    int32_t fx, fy;                /* fixed point */
    float depth, inv_w;            /* reversed-Z key, 1 / w */
    int32_t outside;               /* bit per clip plane the vertex is outside of */
    int32_t pad;
} ScreenVertex;

typedef struct {
    const double *clip_vertices;   /* V x 4 */
    ScreenVertex *screen_vertices; /* V */
    int64_t vertices;
    const int32_t *corner_vertex;  /* T x 3 */
    int64_t triangles;
    int width, height, region[4], backface_culling;
    double guard_x, guard_y;       /* |x| <= guard * w keeps screen x in the guard band */
    /* outputs: each chunk of triangles writes its kept rows from its first row on */
    int32_t *xy; double *screen; int32_t *bbox; float *depth; float *inv_w; int32_t *piece; int32_t *orig;
    uint8_t *needs_clip;           /* T: 1 where core/clip.py must clip */
    struct { int64_t begin, kept, degenerate, culled, offscreen, clipped; } chunk[MAX_THREADS];
} SetupJob;

static void setup_vertices_range(void *ctx, int thread, int64_t begin, int64_t end);
static void setup_range(void *ctx, int thread, int64_t begin, int64_t end);
/* Close the gaps between the chunks' kept rows (the first chunk is in place). */
static int64_t setup_compact(SetupJob *j, int chunks);

#endif
