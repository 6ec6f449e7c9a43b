/* The Python module tessera._kernels: its entry points and constants.
 *
 * Built with the stable ABI (Py_LIMITED_API 3.11) so one binary serves every
 * Blender from 4.2 to 5.3; arrays arrive through the buffer protocol, which
 * the limited API has had since 3.11, so NumPy's C API is not needed. Every
 * buffer's element type, size and (for outputs) writability is checked
 * (buffers.h; render_tiles takes its buffers as a dict by name,
 * render_buffers.h), so a wrong array raises TypeError or ValueError naming
 * the argument instead of being read as garbage.
 *
 * Three translation units: this file includes the files of the module and
 * the general path, so the compiler can inline them into the tile loops;
 * build_avx2.c and build_baseline.c each include build.c, the stages whose
 * hot loops run in vectors (the block rasterizer's lanes, the batched
 * lighting, the lanes' sampling and shading) compiled for one target, called
 * through dispatch.c (builds.h). The three share no hot inlining, so they
 * compile in parallel. Each file says what it offers the others in its
 * header (raster.h, interpolate.h, texture.h, shade.h, resolve.h, ...) and
 * includes the headers of what it uses, so each compiles on its own
 * (gcc -fsyntax-only) and the order of the includes below does not matter.
 * Limits are in limits.h, record layouts and codes in records.h, the
 * per-frame buffers in kernel_frame.h; exports.c exports all of them under
 * their C names (core/limits.py reads them from this module). */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdlib.h>
#include <string.h>

#include "limits.h"
#include "records.h"
#include "kernel_frame.h"
#include "buffers.h"
#include "schedule.h"
#include "pool.h"
#include "render_buffers.h"
#include "exports.h"
#include "bin.c"
#include "setup.c"
#include "clip.c"
#include "transform.c"
#include "raster.c"
#include "raster_blocks.c"
#include "interpolate.c"
#include "texture.c"
#include "lane_setup.c"
#include "dispatch.c"
#include "resolve.c"
#include "scratch.c"
#include "post.c"
#include "pool.c"
#include "schedule.c"
#include "render_buffers.c"
#include "exports.c"
#include "clip_entry.c"

/* ---- Python entry points ------------------------------------------------ */

static PyObject *py_render_tiles(PyObject *self, PyObject *args)
{
    PyObject *dict;
    long tile_begin, tile_end;
    if (!PyArg_ParseTuple(args, "O!ll", &PyDict_Type, &dict, &tile_begin, &tile_end)) return NULL;
    Buf b[RENDER_ARGS];
    memset(b, 0, sizeof b);
    if (get_render_buffers(dict, b) < 0 || check_render_sizes(b, tile_begin, tile_end) < 0) {
        release_all(b, RENDER_ARGS);
        return NULL;
    }

    KernelFrame f;
#define POINT_AT(name, type, writable, field) f.field = b[A_##name].view.buf;
    TESSERA_RENDER_BUFFERS(POINT_AT)
#undef POINT_AT

    int failed;
    Py_BEGIN_ALLOW_THREADS
    failed = run_tiles(&f, (int)tile_begin, (int)tile_end);
    Py_END_ALLOW_THREADS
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
    static const char *fn = "bin_triangles";
    if (get_buffer(o[0], &b[0], INT32, 0, 0, fn, "bbox") < 0) { release_all(b, 4); return NULL; }
    int64_t n = buf_count(&b[0]) / 4;
    int chunks = parallel_chunks(threads, n);
    if (get_buffer(o[1], &b[1], INT32, !fill, (Py_ssize_t)(chunks * ntiles), fn, "chunk_counts") < 0
        || get_buffer(o[2], &b[2], INT32, 0, fill ? (Py_ssize_t)(ntiles + 1) : 0, fn, "offsets") < 0
        || get_buffer(o[3], &b[3], INT32, 1, 0, fn, "tile_triangles") < 0) {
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
    static const char *fn = "light_points";
    for (int i = 0; i < 7; i++)
        if (get_buffer(o[i], &b[i], i == 0 ? INT32 : FLOAT32, i == 6, i == 0 ? INT_PARAMS : (i == 1 ? FLOAT_PARAMS : 0),
                       fn, names[i]) < 0) {
            release_all(b, 7);
            return NULL;
        }
    KernelFrame f;
    memset(&f, 0, sizeof f);
    f.ip = (const int32_t *)b[0].view.buf;
    f.fp = (const float *)b[1].view.buf;
    f.lights = (const float *)b[2].view.buf;
    int64_t n = buf_count(&b[3]) / 3;
    if (f.ip[P_N_LIGHTS] < 0 || need_count(&b[2], (Py_ssize_t)LIGHT_STRIDE * f.ip[P_N_LIGHTS], fn, names[2]) < 0
        || need_count(&b[4], 3 * n, fn, names[4]) < 0 || need_count(&b[5], n, fn, names[5]) < 0
        || need_count(&b[6], 6 * n, fn, names[6]) < 0) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "light_points: negative light count");
        release_all(b, 7);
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
    if (w < 1 || h < 1 || get_buffer(o_in, &b[0], FLOAT32, 0, pixels * 4, "fxaa", "image") < 0
        || get_buffer(o_out, &b[1], FLOAT32, 1, pixels * 4, "fxaa", "out") < 0
        || get_buffer(o_changed, &b[2], UINT8, 1, pixels, "fxaa", "changed") < 0) {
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
    static const ElementType types[11] = {FLOAT64, INT32, INT32, FLOAT64, INT32, FLOAT32, FLOAT32, INT32, INT32,
                                          UINT8, UINT8};
    for (int i = 0; i < 11; i++)
        if (get_buffer(o[i], &b[i], types[i], i >= 2, 0, "setup_triangles", names[i]) < 0) {
            release_all(b, 11);
            return NULL;
        }
    SetupJob *j = calloc(1, sizeof(SetupJob));
    if (!j) { release_all(b, 11); return PyErr_NoMemory(); }
    j->triangles = buf_count(&b[1]) / 3;
    int64_t vertices = buf_count(&b[0]) / 4;
    /* every output must hold a row per triangle, and every index must be a vertex */
    const Py_ssize_t row_counts[8] = {6, 6, 4, 3, 3, 1, 1, 1};
    for (int i = 0; i < 9; i++) {
        Py_ssize_t need = i < 8 ? row_counts[i] * j->triangles : (Py_ssize_t)(vertices * sizeof(ScreenVertex));
        if (need_count(&b[2 + i], need, "setup_triangles", names[2 + i]) < 0) {
            release_all(b, 11);
            free(j);
            return NULL;
        }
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
    int planes = 0;
    for (int i = 0; i < chunks; i++) {
        planes |= j->chunk[i].planes;
        sum[0] += j->chunk[i].degenerate; sum[1] += j->chunk[i].culled;
        sum[2] += j->chunk[i].offscreen; sum[3] += j->chunk[i].clipped;
    }
    free(j);
    release_all(b, 11);
    return Py_BuildValue("LLLLLi", (long long)kept, (long long)sum[0], (long long)sum[1], (long long)sum[2],
                         (long long)sum[3], planes);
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
    static const char *fn = "transform_vertices";
    for (int i = 0; i < 3; i++)
        if (get_buffer(o[i], &b[i], i == 0 ? FLOAT32 : FLOAT64, i > 0, 0, fn, names[i]) < 0) {
            release_all(b, 3);
            return NULL;
        }
    int64_t n = buf_count(&b[0]) / 3;
    if (need_count(&b[1], 3 * n, fn, names[1]) < 0 || need_count(&b[2], 4 * n, fn, names[2]) < 0) {
        release_all(b, 3);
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
    static const char *fn = "assemble_mesh";
    for (int i = 0; i < 7; i++)
        if (get_buffer(o[i], &b[i], i == 0 ? FLOAT64 : i == 1 ? INT32 : FLOAT32, i >= 2 && i != 5, 0, fn, names[i]) < 0) {
            release_all(b, 7);
            return NULL;
        }
    int64_t vertices = buf_count(&b[0]) / 3, triangles = buf_count(&b[1]) / 3;
    const int32_t *tris = b[1].view.buf;
    const Py_ssize_t per_triangle[5] = {9, 3, 9, 9, 1};
    for (int i = 0; i < 5; i++)
        if ((i != 3 || !averaged) && need_count(&b[2 + i], per_triangle[i] * triangles, fn, names[2 + i]) < 0) {
            release_all(b, 7);
            return NULL;
        }
    int bad = 0;
    for (int c = 0; c < 3; c++) bad |= order[c] < 0 || order[c] > 2;
    bad |= indices_out_of_range(tris, 3 * triangles, vertices);
    if (bad) {
        release_all(b, 7);
        PyErr_SetString(PyExc_ValueError, "assemble_mesh: corner order or vertex indices out of range");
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

/* The lane variant render_tiles will run for these parameters and materials:
 * (name, "avx2" or "baseline"), or (None, None) when every pixel takes the
 * general path (TESSERA_LANES=0). The render report names it. */
static PyObject *py_lane_variant(PyObject *self, PyObject *args)
{
    PyObject *o[2];
    if (!PyArg_ParseTuple(args, "OO", &o[0], &o[1])) return NULL;
    Buf b[2];
    memset(b, 0, sizeof b);
    static const char *fn = "lane_variant";
    if (get_buffer(o[0], &b[0], INT32, 0, INT_PARAMS, fn, "ip") < 0
        || get_buffer(o[1], &b[1], FLOAT32, 0, 0, fn, "materials") < 0) {
        release_all(b, 2);
        return NULL;
    }
    KernelFrame f;
    memset(&f, 0, sizeof f);
    f.ip = b[0].view.buf;
    f.materials = b[1].view.buf;
    int n_materials = f.ip[P_N_MATERIALS];
    if (n_materials < 0 || (int64_t)n_materials * MATERIAL_STRIDE > buf_count(&b[1])) {
        release_all(b, 2);
        PyErr_SetString(PyExc_ValueError, "lane_variant: ip[P_N_MATERIALS] exceeds the materials buffer");
        return NULL;
    }
    int variant = lane_variant(&f);
    release_all(b, 2);
    static const char *names[] = {
#define VARIANT_NAME(name) #name,
        TESSERA_LANE_VARIANTS(VARIANT_NAME)
#undef VARIANT_NAME
    };
    if (variant == LANES_OFF) return Py_BuildValue("(OO)", Py_None, Py_None);
    return Py_BuildValue("(ss)", names[variant], lanes_use_avx2() ? "avx2" : "baseline");
}

static PyObject *py_raster_build(PyObject *self, PyObject *args)
{
    return PyUnicode_FromString(raster_build_name());
}

/* The thread pool's state: whether it is on (TESSERA_POOL), its workers and
 * every thread the kernels have started, for tests and bench/thread_pool.py. */
static PyObject *py_pool_counts(PyObject *self, PyObject *args)
{
    PoolCounts c = pool_counts();
    return Py_BuildValue("{s:O,s:i,s:L,s:L}", "pooled", c.pooled ? Py_True : Py_False, "workers", c.workers,
                         "threads_started", (long long)c.threads_started, "jobs", (long long)c.jobs);
}

static PyMethodDef methods[] = {
    {"lane_variant", py_lane_variant, METH_VARARGS,
     "The shading variant (name, build) render_tiles runs in float32 lanes for (ip, materials)."},
    {"pool_counts", py_pool_counts, METH_NOARGS,
     "The thread pool: {'pooled': False under TESSERA_POOL=0, 'workers': alive, 'threads_started', 'jobs'"
     " (on more than one thread): since load}."},
    {"raster_build", py_raster_build, METH_NOARGS,
     "The rasterizer build chosen at load: 'avx2', 'baseline' (TESSERA_SIMD=0) or 'scalar' (TESSERA_RASTER=scalar)."},
    {"transform_vertices", py_transform_vertices, METH_VARARGS,
     "World (relative to the camera) and clip coordinates of one mesh's vertices."},
    {"assemble_mesh", py_assemble_mesh, METH_VARARGS,
     "Corner positions, face normals and (optionally) averaged vertex normals of one mesh."},
    {"setup_triangles", py_setup_triangles, METH_VARARGS,
     "Set up the triangles that need no clipping; flag the others (and say which planes they cross)."},
    {"count_clipped_pieces", py_count_clipped_pieces, METH_VARARGS,
     "Clip the triangles setup_triangles flagged: the pieces each keeps, into 'needs_clip'."},
    {"fill_clipped_pieces", py_fill_clipped_pieces, METH_VARARGS,
     "Clip the flagged triangles again and merge their pieces' records with the unclipped rows."},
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
    choose_lanes_build();
    pool_init();
    const char *why = NULL;
    if (choose_raster_build(&why) < 0) {
        PyErr_SetString(PyExc_ImportError, why);
        Py_DECREF(m);
        return NULL;
    }
    if (add_constants(m) < 0 || add_layouts(m) < 0) { Py_DECREF(m); return NULL; }
    return m;
}
