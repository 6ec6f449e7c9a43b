/* Checks of render_tiles' buffers against the frame's parameters. */
#include <string.h>
#include "render_buffers.h"
#include "kernel_frame.h"

#define RENDER_SPEC(name, type, writable, field) {#name, type, writable},
static const BufferSpec render_buffers[RENDER_ARGS] = { TESSERA_RENDER_BUFFERS(RENDER_SPEC) };
#undef RENDER_SPEC

/* The dict's buffers into b, checked for type and writability; TypeError for
 * a missing or unknown name. */
static int get_render_buffers(PyObject *dict, Buf *b)
{
    static const char *fn = "render_tiles";
    PyObject *key, *value;
    Py_ssize_t pos = 0;
    while (PyDict_Next(dict, &pos, &key, &value)) {
        int known = 0;
        const char *name = PyUnicode_Check(key) ? PyUnicode_AsUTF8AndSize(key, NULL) : NULL;
        if (!name) { PyErr_Clear(); PyErr_Format(PyExc_TypeError, "%s: buffer names must be strings, got %R", fn, key); return -1; }
        for (int i = 0; i < RENDER_ARGS && !known; i++) known = strcmp(name, render_buffers[i].name) == 0;
        if (!known) { PyErr_Format(PyExc_TypeError, "%s: unknown buffer '%s'", fn, name); return -1; }
    }
    for (int i = 0; i < RENDER_ARGS; i++) {
        const BufferSpec *s = &render_buffers[i];
        PyObject *obj = PyDict_GetItemString(dict, s->name);
        if (!obj) { PyErr_Format(PyExc_TypeError, "%s: missing buffer '%s'", fn, s->name); return -1; }
        Py_ssize_t min_count = i == A_ip ? INT_PARAMS : i == A_fp ? FLOAT_PARAMS : i == A_stats ? STATS_COUNT : 0;
        if (get_buffer(obj, &b[i], s->type, s->writable, min_count, fn, s->name) < 0) return -1;
    }
    return 0;
}

/* The sizes the frame's parameters imply (ValueError naming the buffer), and
 * that the tiles' triangle indices are screen triangles. */
static int check_render_sizes(const Buf *b, long tile_begin, long tile_end)
{
    static const char *fn = "render_tiles";
    const int32_t *ip = b[A_ip].view.buf;
    const int samples = ip[P_SAMPLES];
    const int64_t ntiles = (int64_t)ip[P_TILES_X] * ip[P_TILES_Y];
    if (samples < 1 || samples > MAX_SAMPLES || ip[P_WIDTH] < 1 || ip[P_HEIGHT] < 1 || ntiles < 1
        || tile_begin < 0 || tile_begin > tile_end || tile_end > ntiles || ip[P_N_LIGHTS] < 0 || ip[P_N_MATERIALS] < 0) {
        PyErr_SetString(PyExc_ValueError, "render_tiles: inconsistent frame parameters");
        return -1;
    }
    const Py_ssize_t pixels = (Py_ssize_t)ip[P_WIDTH] * ip[P_HEIGHT];
    const Py_ssize_t tris = buf_count(&b[A_tri_orig]), corners = buf_count(&b[A_material]);
    const int lit = ip[P_LIGHTING] == LIGHTING_BLINN_PHONG && ip[P_N_LIGHTS] > 0;
#define NEED(arg, count) if (need_count(&b[A_##arg], (count), fn, #arg) < 0) return -1
    NEED(sample_xy, 2 * samples);
    NEED(tile_offsets, ntiles + 1);
    NEED(tri_xy, 6 * tris); NEED(tri_screen, 6 * tris); NEED(tri_bbox, 4 * tris);
    NEED(tri_depth, 3 * tris); NEED(tri_inv_w, 3 * tris); NEED(tri_piece, tris);
    NEED(corner_position, 9 * corners); NEED(corner_normal, 9 * corners); NEED(corner_uv, 6 * corners);
    NEED(face_normal, 3 * corners); NEED(facing, corners);
    if (ip[P_HAS_COLORS]) NEED(corner_color, 9 * corners);
    if (lit && ip[P_SHADING] == SHADING_GOURAUD) NEED(corner_light, 18 * corners);
    if (lit && ip[P_SHADING] == SHADING_FLAT) NEED(face_light, 6 * corners);
    if (ip[P_PASS_MESH_INDEX]) NEED(mesh, corners);
    NEED(materials, (Py_ssize_t)MATERIAL_STRIDE * ip[P_N_MATERIALS]);
    NEED(lights, (Py_ssize_t)LIGHT_STRIDE * ip[P_N_LIGHTS]);
#define NEED_OUTPUT(Y, name, field, ctype, type, flag, values) \
    if ((flag) == PASS_ALWAYS || ip[flag]) NEED(name, (values) * pixels);
    TESSERA_FRAME_OUTPUTS(NEED_OUTPUT, _)
#undef NEED_OUTPUT
    const int32_t *offsets = b[A_tile_offsets].view.buf;
    const int32_t first = offsets[tile_begin], last = offsets[tile_end];
    if (first < 0 || last < first) {
        PyErr_SetString(PyExc_ValueError, "render_tiles: 'tile_offsets' is not ascending");
        return -1;
    }
    NEED(tile_triangles, last);
#undef NEED
    if (indices_out_of_range((const int32_t *)b[A_tile_triangles].view.buf + first, last - first, tris)) {
        PyErr_SetString(PyExc_ValueError, "render_tiles: 'tile_triangles' holds an index past 'tri_orig'");
        return -1;
    }
    return 0;
}

