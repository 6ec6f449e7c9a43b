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
    struct {
        int64_t begin, kept, degenerate, culled, offscreen, clipped;
        int planes;                /* the planes a vertex of a flagged triangle is outside of */
    } chunk[MAX_THREADS];
} SetupJob;

/* What becomes of a snapped triangle (setup.c's and clip.c's pieces alike). */
typedef enum { PLACE_FRONT, PLACE_BACK, PLACE_DEGENERATE, PLACE_CULLED, PLACE_OFFSCREEN } Placement;

/* Bit k set: the clip-space vertex v is outside clip plane k of core/clip.py's
 * clip_planes (near, far, guard band right, left, top, bottom). */
static inline int outside_planes(const double v[4], double guard_x, double guard_y);
/* Orientation from the exact area, culling, and the bounding box (pixel
 * bounds, half-open, clamped to region x0 y0 x1 y1) of a snapped triangle:
 * the same steps and tests as core/raster.py's setup_triangles, in its order. */
static inline Placement place_triangle(const int64_t fx[3], const int64_t fy[3], const int region[4], int culling,
                                       int32_t bbox[4]);
static void setup_vertices_range(void *ctx, int thread, int64_t begin, int64_t end);
static void setup_range(void *ctx, int thread, int64_t begin, int64_t end);
/* Rows [from, from + rows) of the seven screen-triangle records to row `to`
 * on (memmove: the two may overlap); MOVE_RECORDS for a job holding them
 * under these names (SetupJob, ClipJob). */
static void move_records(int32_t *xy, double *screen, int32_t *bbox, float *depth, float *inv_w, int32_t *piece,
                         int32_t *orig, int64_t to, int64_t from, int64_t rows);
#define MOVE_RECORDS(j, to, from, rows) move_records((j)->xy, (j)->screen, (j)->bbox, (j)->depth, (j)->inv_w, \
                                                     (j)->piece, (j)->orig, to, from, rows)
/* Close the gaps between the chunks' kept rows (the first chunk is in place). */
static int64_t setup_compact(SetupJob *j, int chunks);

#endif
