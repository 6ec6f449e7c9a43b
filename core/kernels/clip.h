/* Clipping in homogeneous space and the setup of the pieces (clip.c), for
 * the triangles setup.c flagged. */
#ifndef TESSERA_CLIP_H
#define TESSERA_CLIP_H

#include <stdint.h>
#include "limits.h"

#define CLIP_PLANES 6
/* A plane cuts a piece into at most two, so six planes leave at most 2^6
 * pieces of one triangle (cutting triangle by triangle, as core/clip.py
 * does, can make more pieces than the 7 of a fan over the clipped polygon:
 * a plane also splits the pieces' inner edges). */
#define CLIP_MAX_PIECES (1 << CLIP_PLANES)
/* The fill pass runs its chunks on threads only from this many pieces on:
 * below, its work (a few rows moved, those pieces set up) is less than
 * starting a thread (the floor to the horizon of bench/llvmpipe.py's (e):
 * 41,620 triangles flagged, 452 pieces kept, 0.27 ms on one thread). */
#define CLIP_FILL_PARALLEL_PIECES 4096

/* One piece: its clip-space vertices and their barycentrics in the original
 * triangle (row k: vertex k). */
typedef struct {
    double c[3][4];
    double b[3][3];
} ClipPiece;

typedef struct {
    const double *clip_vertices;   /* V x 4 */
    const int32_t *corner_vertex;  /* T x 3 */
    int64_t triangles;
    /* per triangle: 0 not clipped; 1 flagged (setup.c), then 1 + its pieces kept (count pass) */
    uint8_t *pieces;
    int width, height, region[4], backface_culling;
    double guard_x, guard_y;
    double planes[CLIP_PLANES][4]; /* core/clip.py's clip_planes */
    int plane_mask;                /* the planes applied: those a vertex of a flagged triangle is outside of
                                    * (setup_triangles' last result) */
    int chunks;
    int64_t bounds[MAX_THREADS + 1]; /* chunk c: triangles [bounds[c], bounds[c + 1]), about as many flagged in each */
    struct {
        int64_t kept, cuts, degenerate, culled, offscreen;
        int64_t row_begin, row_end;  /* fill: the chunk's output rows */
        int64_t kept_rows;           /* fill: its unclipped rows, at row_begin on when the pass starts */
        int64_t piece_begin;         /* fill: its first row of piece_bary */
        int mismatch;                /* fill: a triangle's pieces differ from the count pass's */
    } chunk[MAX_THREADS];
    /* fill: the records, unclipped rows merged with the pieces in triangle order */
    int32_t *xy; double *screen; int32_t *bbox; float *depth; float *inv_w; int32_t *piece; int32_t *orig;
    double *piece_bary;
} ClipJob;

/* Plane vectors from the guard band, and the chunks' bounds over the flagged
 * triangles (about as many in each); returns the number of flagged triangles. */
static int64_t clip_job_init(ClipJob *j, int threads);
/* parallel_for ranges over the flagged triangles, chunk c on thread c: the
 * count pass (the pieces each flagged triangle keeps, into j->pieces), then
 * the fill pass. */
static void clip_count_range(void *ctx, int thread, int64_t begin, int64_t end);
static void clip_fill_range(void *ctx, int thread, int64_t begin, int64_t end);
/* Fill, before the pass: each chunk's output rows and piece_bary rows from
 * the count pass's bytes (-1 if one is above what a count pass writes), the
 * total number of pieces kept; then clip_open_gaps moves each chunk's
 * unclipped rows (the first `kept` rows of the records, in triangle order) to
 * the start of its output rows. */
static int clip_fill_plan(ClipJob *j, int64_t kept, int64_t *pieces_total);
static void clip_open_gaps(ClipJob *j, int64_t kept);

#endif
