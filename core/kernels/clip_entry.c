/* The Python entry points of clipping (clip.c): the count pass, then the
 * fill pass into records sized from its count. Included by module.c. */
#include <Python.h>
#include <stdlib.h>
#include <string.h>
#include "buffers.h"
#include "clip.h"
#include "schedule.h"

/* The arguments both passes share: clip_vertices, corner_vertex, needs_clip
 * (b[0..2]), then width, height, region, culling, guard band, plane mask. */
#define CLIP_SHARED_FORMAT "OOOiiiiiipddi"
#define CLIP_SHARED_ARGS(o, j) &o[0], &o[1], &o[2], &j->width, &j->height, &j->region[0], &j->region[1], \
    &j->region[2], &j->region[3], &j->backface_culling, &j->guard_x, &j->guard_y, &j->plane_mask

static const char *const clip_input_names[3] = {"clip_vertices", "corner_vertex", "needs_clip"};

/* The shared buffers checked and pointed at; -1 with the exception set. */
static int clip_job_buffers(PyObject *const o[3], Buf b[3], ClipJob *j, const char *fn)
{
    static const ElementType types[3] = {FLOAT64, INT32, UINT8};
    for (int i = 0; i < 3; i++)
        if (get_buffer(o[i], &b[i], types[i], i == 2, 0, fn, clip_input_names[i]) < 0) return -1;
    int64_t vertices = buf_count(&b[0]) / 4;
    j->triangles = buf_count(&b[1]) / 3;
    if (need_count(&b[2], j->triangles, fn, clip_input_names[2]) < 0) return -1;
    if (indices_out_of_range(b[1].view.buf, 3 * j->triangles, vertices)) {
        PyErr_Format(PyExc_ValueError, "%s: vertex index out of range", fn);
        return -1;
    }
    if (j->plane_mask < 0 || j->plane_mask >= 1 << CLIP_PLANES) {
        PyErr_Format(PyExc_ValueError, "%s: plane mask %d out of range", fn, j->plane_mask);
        return -1;
    }
    j->clip_vertices = b[0].view.buf;
    j->corner_vertex = b[1].view.buf;
    j->pieces = b[2].view.buf;
    return 0;
}

static PyObject *py_count_clipped_pieces(PyObject *self, PyObject *args)
{
    PyObject *o[3];
    int threads;
    ClipJob *j = calloc(1, sizeof(ClipJob));
    if (!j) return PyErr_NoMemory();
    if (!PyArg_ParseTuple(args, CLIP_SHARED_FORMAT "i", CLIP_SHARED_ARGS(o, j), &threads)) { free(j); return NULL; }
    Buf b[3];
    memset(b, 0, sizeof b);
    if (clip_job_buffers(o, b, j, "count_clipped_pieces") < 0) { release_all(b, 3); free(j); return NULL; }
    int64_t sum[5] = {0, 0, 0, 0, 0};
    Py_BEGIN_ALLOW_THREADS
    int64_t flagged = clip_job_init(j, threads);
    parallel_for(threads, flagged, clip_count_range, j);
    for (int c = 0; c < j->chunks; c++) {
        sum[0] += j->chunk[c].kept; sum[1] += j->chunk[c].cuts; sum[2] += j->chunk[c].degenerate;
        sum[3] += j->chunk[c].culled; sum[4] += j->chunk[c].offscreen;
    }
    Py_END_ALLOW_THREADS
    free(j);
    release_all(b, 3);
    return Py_BuildValue("LLLLL", (long long)sum[0], (long long)sum[1], (long long)sum[2], (long long)sum[3],
                         (long long)sum[4]);
}

static PyObject *py_fill_clipped_pieces(PyObject *self, PyObject *args)
{
    enum { RECORDS = 8, BUFS = 3 + RECORDS };
    static const char *const names[RECORDS] = {"xy", "screen", "bbox", "depth", "inv_w", "piece", "orig", "piece_bary"};
    static const ElementType types[RECORDS] = {INT32, FLOAT64, INT32, FLOAT32, FLOAT32, INT32, INT32, FLOAT64};
    static const Py_ssize_t widths[RECORDS] = {6, 6, 4, 3, 3, 1, 1, 9};
    static const char *fn = "fill_clipped_pieces";
    PyObject *o[BUFS];
    long long kept;
    int threads;
    ClipJob *j = calloc(1, sizeof(ClipJob));
    if (!j) return PyErr_NoMemory();
    if (!PyArg_ParseTuple(args, CLIP_SHARED_FORMAT "LOOOOOOOOi", CLIP_SHARED_ARGS(o, j), &kept,
                          &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10], &threads)) {
        free(j);
        return NULL;
    }
    Buf b[BUFS];
    memset(b, 0, sizeof b);
    int failed = clip_job_buffers(o, b, j, fn);
    for (int i = 0; i < RECORDS && !failed; i++)
        failed = get_buffer(o[3 + i], &b[3 + i], types[i], 1, i < 7 ? widths[i] * (Py_ssize_t)kept : 0, fn,
                            names[i]);
    if (!failed && kept < 0) {
        PyErr_Format(PyExc_ValueError, "%s: kept %lld is negative", fn, kept);
        failed = -1;
    }
    int64_t pieces = 0, flagged = 0;
    if (!failed) {
        flagged = clip_job_init(j, threads);
        j->orig = b[9].view.buf;
        if (clip_fill_plan(j, kept, &pieces) < 0) {
            PyErr_Format(PyExc_ValueError, "%s: 'needs_clip' holds a piece count above %d", fn, CLIP_MAX_PIECES);
            failed = -1;
        } else if (kept + pieces > INT32_MAX) {
            PyErr_Format(PyExc_ValueError, "%s: %lld screen triangles exceed 2^31 - 1", fn, kept + (long long)pieces);
            failed = -1;
        }
    }
    for (int i = 0; i < RECORDS && !failed; i++)
        failed = need_count(&b[3 + i], widths[i] * (Py_ssize_t)(i < 7 ? kept + pieces : pieces), fn, names[i]);
    if (failed) { release_all(b, BUFS); free(j); return NULL; }
    j->xy = b[3].view.buf; j->screen = b[4].view.buf; j->bbox = b[5].view.buf; j->depth = b[6].view.buf;
    j->inv_w = b[7].view.buf; j->piece = b[8].view.buf; j->piece_bary = b[10].view.buf;
    int mismatch = 0;
    Py_BEGIN_ALLOW_THREADS
    clip_open_gaps(j, kept);
    if (pieces >= CLIP_FILL_PARALLEL_PIECES) parallel_for(threads, flagged, clip_fill_range, j);
    else for (int c = 0; c < j->chunks; c++) clip_fill_range(j, c, 0, 0);
    for (int c = 0; c < j->chunks; c++) mismatch |= j->chunk[c].mismatch;
    Py_END_ALLOW_THREADS
    free(j);
    release_all(b, BUFS);
    if (mismatch) {
        PyErr_Format(PyExc_ValueError, "%s: the pieces differ from the count in 'needs_clip' (not the count pass's "
                     "output for these triangles and plane mask)", fn);
        return NULL;
    }
    return PyLong_FromLongLong((long long)(kept + pieces));
}
