/* Python binding and the tile scheduler.
 *
 * Built with the stable ABI (Py_LIMITED_API 3.11) so one binary serves every
 * Blender from 4.2 to 5.3; arrays arrive through the buffer protocol, which
 * the limited API has had since 3.11, so NumPy's C API is not needed.
 * The per-stage files are included here as one translation unit so the
 * compiler can inline sampling and shading into the tile loops. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "limits.h"
#include "bin.c"
#include "setup.c"
#include "transform.c"
#include "raster.c"
#include "interpolate.c"
#include "texture.c"
#include "shade.c"
#include "resolve.c"
#include "post.c"

static int64_t now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

/* ---- buffers ------------------------------------------------------------ */

typedef struct { Py_buffer view; int held; } Buf;

static int get_buffer(PyObject *obj, Buf *b, int writable, Py_ssize_t min_bytes, const char *name)
{
    b->held = 0;
    if (PyObject_GetBuffer(obj, &b->view, (writable ? PyBUF_WRITABLE : 0) | PyBUF_C_CONTIGUOUS) < 0) {
        PyErr_Format(PyExc_TypeError, "tessera kernel: argument '%s' must be a C-contiguous%s buffer",
                     name, writable ? " writable" : "");
        return -1;
    }
    b->held = 1;
    if (b->view.len < min_bytes) {
        PyErr_Format(PyExc_ValueError, "tessera kernel: argument '%s' holds %zd bytes, needs %zd",
                     name, b->view.len, min_bytes);
        return -1;
    }
    return 0;
}

static void release_all(Buf *bufs, int n)
{
    for (int i = 0; i < n; i++)
        if (bufs[i].held) PyBuffer_Release(&bufs[i].view);
}

/* Whether any index is outside [0, n): one unsigned compare each and no
 * early exit, so the loop vectorizes (3M indices: a fraction of a millisecond). */
static int indices_out_of_range(const int32_t *idx, int64_t count, int64_t n)
{
    uint32_t bad = 0;
    const uint32_t limit = n > 0xffffffffLL ? 0xffffffffu : (uint32_t)n;
    for (int64_t i = 0; i < count; i++) bad |= (uint32_t)idx[i] >= limit;
    return bad != 0;
}

/* ---- parallel loops over triangles --------------------------------------- */

typedef void (*RangeFn)(void *ctx, int thread, int64_t begin, int64_t end);
typedef struct { RangeFn fn; void *ctx; int thread; int64_t begin, end; } RangeTask;

static void *range_worker(void *arg)
{
    RangeTask *r = arg;
    r->fn(r->ctx, r->thread, r->begin, r->end);
    return NULL;
}

/* How many chunks parallel_for splits n items into. */
static int parallel_chunks(int threads, int64_t n)
{
    if (threads > MAX_THREADS) threads = MAX_THREADS;
    if (threads < 1 || n < 4096) threads = 1;
    return threads;
}

/* fn over [0, n) in `threads` contiguous chunks, the last on the calling
 * thread; a thread that cannot be started leaves its chunk to the caller.
 * Small jobs stay on one thread (a spawn costs tens of microseconds). */
static void parallel_for(int threads, int64_t n, RangeFn fn, void *ctx)
{
    threads = parallel_chunks(threads, n);
    RangeTask tasks[MAX_THREADS];
    pthread_t handles[MAX_THREADS];
    int started[MAX_THREADS] = {0};
    for (int i = 0; i < threads; i++) {
        tasks[i] = (RangeTask){fn, ctx, i, n * i / threads, n * (i + 1) / threads};
        if (i < threads - 1) started[i] = pthread_create(&handles[i], NULL, range_worker, &tasks[i]) == 0;
    }
    range_worker(&tasks[threads - 1]);
    for (int i = 0; i < threads - 1; i++) {
        if (started[i]) pthread_join(handles[i], NULL);
        else range_worker(&tasks[i]);
    }
}

/* ---- tile workers ------------------------------------------------------- */

typedef struct {
    const Frame *frame;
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
    const Frame *f = job->frame;
    const int samples = f->ip[P_SAMPLES];
    const int W = f->ip[P_WIDTH], H = f->ip[P_HEIGHT], tiles_x = f->ip[P_TILES_X];
    const size_t n = (size_t)TILE_SIZE * TILE_SIZE * samples;
    float *depth = malloc(n * sizeof(float));
    int32_t *ids = malloc(n * sizeof(int32_t));
    int32_t *coverage = f->ip[P_PASS_COVERAGE] ? malloc(n * sizeof(int32_t)) : NULL;
    PixelBatch *batch = malloc(sizeof(PixelBatch));
    /* counted on this thread's stack and added once at the end: the job's
     * per-thread rows share cache lines, and every triangle updates them */
    int64_t stats[STATS_COUNT] = {0};
    if (!depth || !ids || !batch || (f->ip[P_PASS_COVERAGE] && !coverage)) {
        job->failed = 1; free(depth); free(ids); free(coverage); free(batch); return NULL;
    }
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
            rasterize_triangle(f, f->tile_triangles[i], tx0, ty0, tx1, ty1, depth, ids, coverage, stats);
        if (coverage)
            for (int py = ty0; py < ty1; py++)
                memcpy(f->out_coverage + ((int64_t)(H - 1 - py) * W + tx0) * samples,
                       coverage + (size_t)(py - ty0) * TILE_SIZE * samples,
                       (size_t)(tx1 - tx0) * samples * sizeof(int32_t));
        int64_t t1 = now_ns();
        shade_tile(f, tx0, ty0, tx1, ty1, ids, stats, batch);
        int64_t t2 = now_ns();
        stats[S_TRIANGLES_BINNED] += f->tile_offsets[tile + 1] - f->tile_offsets[tile];
        stats[S_RASTER_NS] += t1 - t0;
        stats[S_SHADE_NS] += t2 - t1;
        stats[S_TILES]++;
    }
    for (int i = 0; i < STATS_COUNT; i++) job->stats[w->index][i] = stats[i];
    free(depth);
    free(ids);
    free(coverage);
    free(batch);
    return NULL;
}

/* ---- Python entry points ------------------------------------------------ */

enum {
    A_IP, A_FP, A_SAMPLE_XY, A_TRI_XY, A_TRI_SCREEN, A_TRI_BBOX, A_TRI_DEPTH, A_TRI_INV_W, A_TRI_PIECE, A_TRI_PIECE_BARY, A_TRI_ORIG,
    A_TILE_OFFSETS, A_TILE_TRIANGLES, A_C_POSITION, A_C_NORMAL, A_C_UV, A_C_COLOR, A_C_LIGHT,
    A_F_LIGHT, A_F_NORMAL, A_MATERIAL, A_FACING, A_MESH, A_MATERIALS, A_LIGHTS, A_TEXELS, A_LEVEL_TABLE,
    A_TEXTURE_TABLE, A_OUT_COLOR, A_OUT_DEPTH, A_OUT_NORMAL, A_OUT_UV, A_OUT_COVERAGE, A_OUT_MESH_INDEX, A_STATS,
    RENDER_ARGS
};

static const char *render_arg_names[RENDER_ARGS] = {
    "ip", "fp", "sample_xy", "tri_xy", "tri_screen", "tri_bbox", "tri_depth", "tri_inv_w", "tri_piece", "tri_piece_bary", "tri_orig",
    "tile_offsets", "tile_triangles", "corner_position", "corner_normal", "corner_uv", "corner_color",
    "corner_light", "face_light", "face_normal", "material", "facing", "mesh", "materials", "lights", "texels",
    "level_table", "texture_table", "out_color", "out_depth", "out_normal", "out_uv", "out_coverage",
    "out_mesh_index", "stats"
};

static PyObject *py_render_tiles(PyObject *self, PyObject *args)
{
    if (!PyTuple_Check(args) || PyTuple_Size(args) != RENDER_ARGS + 2) {
        PyErr_Format(PyExc_TypeError, "render_tiles takes %d arguments", RENDER_ARGS + 2);
        return NULL;
    }
    Buf b[RENDER_ARGS];
    memset(b, 0, sizeof b);
    for (int i = 0; i < RENDER_ARGS; i++) {
        int writable = i >= A_OUT_COLOR;
        Py_ssize_t min_bytes = 0;
        if (i == A_IP) min_bytes = INT_PARAMS * 4;
        if (i == A_FP) min_bytes = FLOAT_PARAMS * 4;
        if (i == A_STATS) min_bytes = STATS_COUNT * 8;
        if (get_buffer(PyTuple_GetItem(args, i), &b[i], writable, min_bytes, render_arg_names[i]) < 0) {
            release_all(b, RENDER_ARGS);
            return NULL;
        }
    }
    long tile_begin = PyLong_AsLong(PyTuple_GetItem(args, RENDER_ARGS));
    long tile_end = PyLong_AsLong(PyTuple_GetItem(args, RENDER_ARGS + 1));
    if (PyErr_Occurred()) { release_all(b, RENDER_ARGS); return NULL; }

    Frame f;
#define BUF(i, T) ((T *)b[i].view.buf)
    f.ip = BUF(A_IP, const int32_t);
    f.fp = BUF(A_FP, const float);
    f.sample_xy = BUF(A_SAMPLE_XY, const int32_t);
    f.tri.xy = BUF(A_TRI_XY, const int32_t);
    f.tri.screen = BUF(A_TRI_SCREEN, const double);
    f.tri.bbox = BUF(A_TRI_BBOX, const int32_t);
    f.tri.depth = BUF(A_TRI_DEPTH, const float);
    f.tri.inv_w = BUF(A_TRI_INV_W, const float);
    f.tri.piece = BUF(A_TRI_PIECE, const int32_t);
    f.tri.piece_bary = BUF(A_TRI_PIECE_BARY, const double);
    f.tri.orig = BUF(A_TRI_ORIG, const int32_t);
    f.tile_offsets = BUF(A_TILE_OFFSETS, const int32_t);
    f.tile_triangles = BUF(A_TILE_TRIANGLES, const int32_t);
    f.corners.position = BUF(A_C_POSITION, const float);
    f.corners.normal = BUF(A_C_NORMAL, const float);
    f.corners.uv = BUF(A_C_UV, const float);
    f.corners.color = BUF(A_C_COLOR, const float);
    f.corners.light = BUF(A_C_LIGHT, const float);
    f.corners.face_light = BUF(A_F_LIGHT, const float);
    f.corners.face_normal = BUF(A_F_NORMAL, const float);
    f.corners.material = BUF(A_MATERIAL, const int32_t);
    f.corners.facing = BUF(A_FACING, const float);
    f.corners.mesh = BUF(A_MESH, const int32_t);
    f.materials = BUF(A_MATERIALS, const float);
    f.lights = BUF(A_LIGHTS, const float);
    f.textures.texels = BUF(A_TEXELS, const float);
    f.textures.level_table = BUF(A_LEVEL_TABLE, const int32_t);
    f.textures.texture_table = BUF(A_TEXTURE_TABLE, const int32_t);
    f.out_color = BUF(A_OUT_COLOR, float);
    f.out_depth = BUF(A_OUT_DEPTH, float);
    f.out_normal = BUF(A_OUT_NORMAL, float);
    f.out_uv = BUF(A_OUT_UV, float);
    f.out_coverage = BUF(A_OUT_COVERAGE, int32_t);
    f.out_mesh_index = BUF(A_OUT_MESH_INDEX, int32_t);
#undef BUF
    int64_t *stats_out = (int64_t *)b[A_STATS].view.buf;

    const int samples = f.ip[P_SAMPLES];
    const int ntiles = f.ip[P_TILES_X] * f.ip[P_TILES_Y];
    if (samples < 1 || samples > MAX_SAMPLES || tile_begin < 0 || tile_end > ntiles
        || b[A_TILE_OFFSETS].view.len < (Py_ssize_t)(ntiles + 1) * 4
        || b[A_OUT_COLOR].view.len < (Py_ssize_t)f.ip[P_WIDTH] * f.ip[P_HEIGHT] * 16
        || (f.ip[P_PASS_MESH_INDEX] && b[A_OUT_MESH_INDEX].view.len < (Py_ssize_t)f.ip[P_WIDTH] * f.ip[P_HEIGHT] * 4)) {
        release_all(b, RENDER_ARGS);
        PyErr_SetString(PyExc_ValueError, "tessera kernel: inconsistent frame parameters");
        return NULL;
    }

    int threads = f.ip[P_THREADS];
    if (threads < 1) threads = 1;
    if (threads > MAX_THREADS) threads = MAX_THREADS;
    TileJob *job = calloc(1, sizeof(TileJob));
    Worker workers[MAX_THREADS];
    pthread_t handles[MAX_THREADS];
    if (!job) { release_all(b, RENDER_ARGS); return PyErr_NoMemory(); }
    job->frame = &f;
    atomic_init(&job->next_tile, (int)tile_begin);
    job->tile_end = (int)tile_end;

    Py_BEGIN_ALLOW_THREADS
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
    Py_END_ALLOW_THREADS

    for (int i = 0; i < threads; i++)
        for (int s = 0; s < STATS_COUNT; s++) stats_out[s] += job->stats[i][s];
    int failed = job->failed;
    free(job);
    release_all(b, RENDER_ARGS);
    if (failed) return PyErr_NoMemory();
    Py_RETURN_NONE;
}

static PyObject *py_bin_triangles(PyObject *self, PyObject *args)
{
    PyObject *o[4];
    int tiles_x, tiles_y, fill, threads;
    if (!PyArg_ParseTuple(args, "OiiOOOpi", &o[0], &tiles_x, &tiles_y, &o[1], &o[2], &o[3], &fill, &threads))
        return NULL;
    Buf b[4];
    memset(b, 0, sizeof b);
    int64_t ntiles = (int64_t)tiles_x * tiles_y;
    if (get_buffer(o[0], &b[0], 0, 0, "bbox") < 0) { release_all(b, 4); return NULL; }
    int64_t n = b[0].view.len / 16;
    int chunks = parallel_chunks(threads, n);
    if (get_buffer(o[1], &b[1], !fill, (Py_ssize_t)(chunks * ntiles * 4), "chunk_counts") < 0
        || get_buffer(o[2], &b[2], 0, fill ? (Py_ssize_t)(ntiles + 1) * 4 : 0, "offsets") < 0
        || get_buffer(o[3], &b[3], 1, 0, "tile_triangles") < 0) {
        release_all(b, 4);
        return NULL;
    }
    BinJob j = {b[0].view.buf, tiles_x, tiles_y, b[1].view.buf, NULL, b[3].view.buf};
    int failed = 0;
    Py_BEGIN_ALLOW_THREADS
    if (!fill) {
        memset(j.chunk_counts, 0, (size_t)(chunks * ntiles) * sizeof(int32_t));
        parallel_for(threads, n, bin_count_range, &j);
    } else {
        const int32_t *offsets = b[2].view.buf;
        j.cursors = malloc(sizeof(int32_t) * (size_t)(chunks * ntiles > 0 ? chunks * ntiles : 1));
        if (!j.cursors) failed = 1;
        else {
            for (int64_t tile = 0; tile < ntiles; tile++) {
                int32_t at = offsets[tile];
                for (int c = 0; c < chunks; c++) {
                    j.cursors[c * ntiles + tile] = at;
                    at += j.chunk_counts[c * ntiles + tile];
                }
            }
            parallel_for(threads, n, bin_fill_range, &j);
            free(j.cursors);
        }
    }
    Py_END_ALLOW_THREADS
    release_all(b, 4);
    if (failed) return PyErr_NoMemory();
    return PyLong_FromLong(chunks);
}

/* Light sums at arbitrary points: the same light_terms_batch() the Phong path
 * uses, for Gouraud's vertices and flat shading's face centroids. */
static PyObject *py_light_points(PyObject *self, PyObject *args)
{
    PyObject *o[7];
    if (!PyArg_ParseTuple(args, "OOOOOOO", &o[0], &o[1], &o[2], &o[3], &o[4], &o[5], &o[6])) return NULL;
    static const char *names[7] = {"ip", "fp", "lights", "positions", "normals", "shininess", "out"};
    Buf b[7];
    memset(b, 0, sizeof b);
    for (int i = 0; i < 7; i++)
        if (get_buffer(o[i], &b[i], i == 6, i == 0 ? INT_PARAMS * 4 : (i == 1 ? FLOAT_PARAMS * 4 : 0), names[i]) < 0) {
            release_all(b, 7);
            return NULL;
        }
    Frame f;
    memset(&f, 0, sizeof f);
    f.ip = (const int32_t *)b[0].view.buf;
    f.fp = (const float *)b[1].view.buf;
    f.lights = (const float *)b[2].view.buf;
    int64_t n = b[3].view.len / 12;
    if (b[4].view.len < n * 12 || b[5].view.len < n * 4 || b[6].view.len < n * 24) {
        release_all(b, 7);
        PyErr_SetString(PyExc_ValueError, "light_points: inconsistent array sizes");
        return NULL;
    }
    const float *pos = b[3].view.buf, *nrm = b[4].view.buf, *shin = b[5].view.buf;
    float *out = b[6].view.buf;
    LightBatch *lb = malloc(sizeof(LightBatch));
    if (!lb) { release_all(b, 7); return PyErr_NoMemory(); }
    Py_BEGIN_ALLOW_THREADS
    for (int64_t first = 0; first < n; first += LIGHT_BATCH) {
        lb->n = n - first < LIGHT_BATCH ? (int)(n - first) : LIGHT_BATCH;
        for (int i = 0; i < lb->n; i++) {
            const float *p = pos + 3 * (first + i), *q = nrm + 3 * (first + i);
            lb->px[i] = p[0]; lb->py[i] = p[1]; lb->pz[i] = p[2];
            lb->nx[i] = q[0]; lb->ny[i] = q[1]; lb->nz[i] = q[2];
            /* a negative shininess marks a point whose material has k_s = 0 */
            float s = shin[first + i];
            lb->shininess[i] = s >= 0 ? s : 0;
            lb->want_specular[i] = s >= 0 ? 1.0 : 0.0;
        }
        light_terms_batch(&f, lb);
        for (int i = 0; i < lb->n; i++)
            for (int k = 0; k < 3; k++) {
                out[6 * (first + i) + k] = clamp_color(lb->diffuse[k][i]);
                out[6 * (first + i) + 3 + k] = clamp_color(lb->specular[k][i]);
            }
    }
    Py_END_ALLOW_THREADS
    free(lb);
    release_all(b, 7);
    Py_RETURN_NONE;
}

static PyObject *py_fxaa(PyObject *self, PyObject *args)
{
    PyObject *o_in, *o_out, *o_changed;
    int w, h;
    if (!PyArg_ParseTuple(args, "OOOii", &o_in, &o_out, &o_changed, &w, &h)) return NULL;
    Buf b[3];
    memset(b, 0, sizeof b);
    Py_ssize_t pixels = (Py_ssize_t)w * h;
    if (w < 1 || h < 1 || get_buffer(o_in, &b[0], 0, pixels * 16, "image") < 0
        || get_buffer(o_out, &b[1], 1, pixels * 16, "out") < 0
        || get_buffer(o_changed, &b[2], 1, pixels, "changed") < 0) {
        release_all(b, 3);
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "fxaa: bad image size");
        return NULL;
    }
    Py_BEGIN_ALLOW_THREADS
    fxaa_rows(b[0].view.buf, b[1].view.buf, b[2].view.buf, w, h, 0, h);
    Py_END_ALLOW_THREADS
    release_all(b, 3);
    Py_RETURN_NONE;
}

static PyObject *py_setup_triangles(PyObject *self, PyObject *args)
{
    PyObject *o[11];
    int width, height, x0, y0, x1, y1, culling, threads;
    double gx, gy;
    if (!PyArg_ParseTuple(args, "OOiiiiiipddOOOOOOOOOi", &o[0], &o[1], &width, &height, &x0, &y0, &x1, &y1,
                          &culling, &gx, &gy, &o[2], &o[3], &o[4], &o[5], &o[6], &o[7], &o[8], &o[9], &o[10],
                          &threads))
        return NULL;
    static const char *names[11] = {"clip_vertices", "corner_vertex", "xy", "screen", "bbox", "depth", "inv_w",
                                    "piece", "orig", "needs_clip", "vertex_scratch"};
    Buf b[11];
    memset(b, 0, sizeof b);
    for (int i = 0; i < 11; i++)
        if (get_buffer(o[i], &b[i], i >= 2, 0, names[i]) < 0) { release_all(b, 11); return NULL; }
    SetupJob *j = calloc(1, sizeof(SetupJob));
    if (!j) { release_all(b, 11); return PyErr_NoMemory(); }
    j->triangles = b[1].view.len / 12;
    int64_t vertices = b[0].view.len / 32;
    /* every output must hold a row per triangle, and every index must be a vertex */
    const Py_ssize_t row_bytes[8] = {24, 48, 16, 12, 12, 4, 4, 1};
    for (int i = 0; i < 8; i++)
        if (b[2 + i].view.len < row_bytes[i] * j->triangles) {
            release_all(b, 11);
            free(j);
            PyErr_Format(PyExc_ValueError, "setup_triangles: '%s' is too small", names[2 + i]);
            return NULL;
        }
    if (b[10].view.len < (Py_ssize_t)(vertices * sizeof(ScreenVertex))) {
        release_all(b, 11);
        free(j);
        PyErr_SetString(PyExc_ValueError, "setup_triangles: 'vertex_scratch' is too small");
        return NULL;
    }
    const int32_t *cv = b[1].view.buf;
    if (indices_out_of_range(cv, 3 * j->triangles, vertices)) {
        release_all(b, 11);
        free(j);
        PyErr_SetString(PyExc_ValueError, "setup_triangles: vertex index out of range");
        return NULL;
    }
    j->clip_vertices = b[0].view.buf;
    j->screen_vertices = b[10].view.buf;
    j->vertices = vertices;
    j->corner_vertex = cv;
    j->width = width; j->height = height;
    j->region[0] = x0; j->region[1] = y0; j->region[2] = x1; j->region[3] = y1;
    j->backface_culling = culling;
    j->guard_x = gx; j->guard_y = gy;
    j->xy = b[2].view.buf; j->screen = b[3].view.buf; j->bbox = b[4].view.buf; j->depth = b[5].view.buf;
    j->inv_w = b[6].view.buf; j->piece = b[7].view.buf; j->orig = b[8].view.buf; j->needs_clip = b[9].view.buf;
    int chunks = parallel_chunks(threads, j->triangles);
    int64_t kept;
    Py_BEGIN_ALLOW_THREADS
    parallel_for(threads, vertices, setup_vertices_range, j);
    parallel_for(threads, j->triangles, setup_range, j);
    kept = setup_compact(j, chunks);
    Py_END_ALLOW_THREADS
    int64_t sum[4] = {0, 0, 0, 0};
    for (int i = 0; i < chunks; i++) {
        sum[0] += j->chunk[i].degenerate; sum[1] += j->chunk[i].culled;
        sum[2] += j->chunk[i].offscreen; sum[3] += j->chunk[i].clipped;
    }
    free(j);
    release_all(b, 11);
    return Py_BuildValue("LLLLL", (long long)kept, (long long)sum[0], (long long)sum[1], (long long)sum[2],
                         (long long)sum[3]);
}

static PyObject *py_transform_vertices(PyObject *self, PyObject *args)
{
    PyObject *o[3];
    VertexJob j;
    int threads;
    if (!PyArg_ParseTuple(args, "O(dddddddddddd)(dddddddddddddddd)OOi", &o[0],
                          &j.m[0], &j.m[1], &j.m[2], &j.m[3], &j.m[4], &j.m[5], &j.m[6], &j.m[7], &j.m[8],
                          &j.m[9], &j.m[10], &j.m[11], &j.mvp[0], &j.mvp[1], &j.mvp[2], &j.mvp[3], &j.mvp[4],
                          &j.mvp[5], &j.mvp[6], &j.mvp[7], &j.mvp[8], &j.mvp[9], &j.mvp[10], &j.mvp[11],
                          &j.mvp[12], &j.mvp[13], &j.mvp[14], &j.mvp[15], &o[1], &o[2], &threads))
        return NULL;
    static const char *names[3] = {"positions", "world", "clip"};
    Buf b[3];
    memset(b, 0, sizeof b);
    for (int i = 0; i < 3; i++)
        if (get_buffer(o[i], &b[i], i > 0, 0, names[i]) < 0) { release_all(b, 3); return NULL; }
    int64_t n = b[0].view.len / 12;
    if (b[1].view.len < n * 24 || b[2].view.len < n * 32) {
        release_all(b, 3);
        PyErr_SetString(PyExc_ValueError, "transform_vertices: output arrays too small");
        return NULL;
    }
    j.positions = b[0].view.buf; j.world = b[1].view.buf; j.clip = b[2].view.buf;
    memset(j.out_of_range, 0, sizeof j.out_of_range);
    Py_BEGIN_ALLOW_THREADS
    parallel_for(threads, n, transform_vertices_range, &j);
    Py_END_ALLOW_THREADS
    release_all(b, 3);
    int bad = 0;
    for (int i = 0; i < MAX_THREADS; i++) bad |= j.out_of_range[i];
    return PyBool_FromLong(bad);
}

static PyObject *py_assemble_mesh(PyObject *self, PyObject *args)
{
    PyObject *o[7];
    int averaged, orthographic, threads, order[3];
    double eye[3], forward[3], inverse[9];
    if (!PyArg_ParseTuple(args, "OOOOOpO(ddddddddd)(iii)O(ddd)(ddd)pi", &o[0], &o[1], &o[2], &o[3], &o[4],
                          &averaged, &o[5], &inverse[0], &inverse[1], &inverse[2], &inverse[3], &inverse[4],
                          &inverse[5], &inverse[6], &inverse[7], &inverse[8], &order[0], &order[1], &order[2],
                          &o[6], &eye[0], &eye[1], &eye[2], &forward[0], &forward[1], &forward[2],
                          &orthographic, &threads))
        return NULL;
    static const char *names[7] = {"world", "triangles", "corner_position", "face_normal", "corner_normal",
                                   "given_normals", "facing"};
    Buf b[7];
    memset(b, 0, sizeof b);
    for (int i = 0; i < 7; i++)
        if (get_buffer(o[i], &b[i], i >= 2 && i != 5, 0, names[i]) < 0) { release_all(b, 7); return NULL; }
    int64_t vertices = b[0].view.len / 24, triangles = b[1].view.len / 12;
    const int32_t *tris = b[1].view.buf;
    int bad = b[2].view.len < triangles * 36 || b[3].view.len < triangles * 12 || b[4].view.len < triangles * 36
              || (!averaged && b[5].view.len < triangles * 36) || b[6].view.len < triangles * 4;
    for (int c = 0; c < 3; c++) bad |= order[c] < 0 || order[c] > 2;
    bad |= indices_out_of_range(tris, 3 * triangles, vertices);
    if (bad) {
        release_all(b, 7);
        PyErr_SetString(PyExc_ValueError, "assemble_mesh: inconsistent array sizes or indices");
        return NULL;
    }
    AssembleJob a = {b[0].view.buf, tris, b[2].view.buf, b[3].view.buf, b[6].view.buf,
                     {eye[0], eye[1], eye[2]}, {forward[0], forward[1], forward[2]}, orthographic};
    NormalJob nj;
    memset(&nj, 0, sizeof nj);
    nj.given = b[5].view.buf; nj.inverse = inverse; nj.face_normal = b[3].view.buf; nj.out = b[4].view.buf;
    for (int c = 0; c < 3; c++) nj.order[c] = order[c];
    int rc = 0;
    Py_BEGIN_ALLOW_THREADS
    parallel_for(threads, triangles, assemble_range, &a);
    if (averaged) rc = average_vertex_normals(tris, triangles, vertices, b[3].view.buf, b[4].view.buf);
    else parallel_for(threads, triangles, transform_normals_range, &nj);
    Py_END_ALLOW_THREADS
    release_all(b, 7);
    if (rc) return PyErr_NoMemory();
    int64_t repaired = 0;
    for (int i = 0; i < MAX_THREADS; i++) repaired += nj.repaired[i];
    return PyLong_FromLongLong((long long)repaired);
}

static PyMethodDef methods[] = {
    {"transform_vertices", py_transform_vertices, METH_VARARGS,
     "World (relative to the camera) and clip coordinates of one mesh's vertices."},
    {"assemble_mesh", py_assemble_mesh, METH_VARARGS,
     "Corner positions, face normals and (optionally) averaged vertex normals of one mesh."},
    {"setup_triangles", py_setup_triangles, METH_VARARGS,
     "Set up the triangles that need no clipping; flag the others."},
    {"fxaa", py_fxaa, METH_VARARGS, "FXAA 3.11 (quality 12) on an sRGB-encoded RGBA float image."},
    {"render_tiles", py_render_tiles, METH_VARARGS, "Rasterize, shade and resolve a range of tiles."},
    {"bin_triangles", py_bin_triangles, METH_VARARGS, "Count (fill=False) or fill (fill=True) tile bins."},
    {"light_points", py_light_points, METH_VARARGS, "Blinn-Phong diffuse and specular light sums at points."},
    {NULL, NULL, 0, NULL}
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, .m_name = "_kernels", .m_doc = NULL, .m_size = -1, .m_methods = methods,
};

PyMODINIT_FUNC PyInit__kernels(void)
{
    PyObject *m = PyModule_Create(&module);
    if (!m) return NULL;
    choose_lighting_build();
#define CONST(name) PyModule_AddIntConstant(m, #name, name)
    CONST(SUBPIXEL_BITS); CONST(GUARD_BAND); CONST(TILE_SIZE); CONST(MAX_SAMPLES); CONST(MAX_THREADS);
    CONST(MATERIAL_STRIDE); CONST(LIGHT_STRIDE); CONST(INT_PARAMS); CONST(FLOAT_PARAMS); CONST(STATS_COUNT);
    CONST(MAX_ANISOTROPY); CONST(PIECE_WHOLE); CONST(PIECE_SWAPPED); CONST(P_PASS_MESH_INDEX); CONST(MESH_NONE);
    PyModule_AddIntConstant(m, "SCREEN_VERTEX_BYTES", (long)sizeof(ScreenVertex));
#undef CONST
    PyModule_AddObject(m, "LIGHT_MIN_DISTANCE", PyFloat_FromDouble(LIGHT_MIN_DISTANCE));
    return m;
}
