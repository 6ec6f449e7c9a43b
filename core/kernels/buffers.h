/* The Python side of every kernel argument: a buffer (NumPy array, bytes,
 * memoryview...) whose element type, size and, for an output, writability are
 * checked before a kernel sees its pointer. A mismatch raises, naming the
 * entry point and the argument: TypeError for the wrong element type, a
 * read-only output or a non-contiguous array; ValueError for too few
 * elements. Included by module.c only (needs Python.h). */
#ifndef TESSERA_BUFFERS_H
#define TESSERA_BUFFERS_H

#include <Python.h>
#include <string.h>

/* The element types the kernels read, named as NumPy names them. */
#define TESSERA_ELEMENT_TYPES(X) X(INT32, "int32") X(INT64, "int64") X(FLOAT32, "float32") \
    X(FLOAT64, "float64") X(UINT8, "uint8")
#define TESSERA_ELEMENT_ENUM(id, name) id,
#define TESSERA_ELEMENT_NAME(id, name) name,
typedef enum { TESSERA_ELEMENT_TYPES(TESSERA_ELEMENT_ENUM) } ElementType;
static const char *const element_type_names[] = { TESSERA_ELEMENT_TYPES(TESSERA_ELEMENT_NAME) };

typedef struct { Py_buffer view; int held; } Buf;

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
#define NATIVE_ORDER '>'
#else
#define NATIVE_ORDER '<'
#endif

/* NumPy's name for a buffer's single-item struct format ("f", "<d", "=i",
 * ...), or NULL for anything else (byte-swapped, records, ...). */
static const char *format_name(const char *format, Py_ssize_t itemsize)
{
    static const char *const sized[2][4] = {{"int8", "int16", "int32", "int64"},
                                            {"uint8", "uint16", "uint32", "uint64"}};
    const char *f = format ? format : "B";
    if (*f == '@' || *f == '=' || *f == NATIVE_ORDER) f++;
    if (f[0] == 0 || f[1] != 0) return NULL;
    int size_index = itemsize == 1 ? 0 : itemsize == 2 ? 1 : itemsize == 4 ? 2 : itemsize == 8 ? 3 : -1;
    switch (f[0]) {
    case 'e': return itemsize == 2 ? "float16" : NULL;
    case 'f': return itemsize == 4 ? "float32" : NULL;
    case 'd': return itemsize == 8 ? "float64" : NULL;
    case '?': return "bool";
    case 'b': case 'h': case 'i': case 'l': case 'q': case 'n':
        return size_index >= 0 ? sized[0][size_index] : NULL;
    case 'B': case 'H': case 'I': case 'L': case 'Q': case 'N':
        return size_index >= 0 ? sized[1][size_index] : NULL;
    default: return NULL;
    }
}

/* Elements a buffer holds (its type already checked). */
static inline Py_ssize_t buf_count(const Buf *b) { return b->view.len / b->view.itemsize; }

/* ValueError unless `b` holds at least `count` elements. */
static int need_count(const Buf *b, Py_ssize_t count, const char *fn, const char *name)
{
    if (buf_count(b) >= count) return 0;
    PyErr_Format(PyExc_ValueError, "%s: '%s' holds %zd elements, needs at least %zd",
                 fn, name, buf_count(b), count);
    return -1;
}

/* `obj` as a C-contiguous buffer of `type` with at least `min_count`
 * elements, writable when the kernel writes it. On failure the exception is
 * set, b->held says whether a view must still be released (release_all). */
static int get_buffer(PyObject *obj, Buf *b, ElementType type, int writable, Py_ssize_t min_count,
                      const char *fn, const char *name)
{
    const char *want = element_type_names[type];
    b->held = 0;
    if (PyObject_GetBuffer(obj, &b->view, PyBUF_FORMAT | PyBUF_C_CONTIGUOUS | (writable ? PyBUF_WRITABLE : 0)) < 0) {
        PyErr_Clear();
        Py_buffer probe;
        if (writable && PyObject_GetBuffer(obj, &probe, PyBUF_FORMAT | PyBUF_C_CONTIGUOUS) == 0) {
            PyBuffer_Release(&probe);
            PyErr_Format(PyExc_TypeError, "%s: '%s' is read-only; it is an output and must be writable", fn, name);
            return -1;
        }
        PyErr_Clear();
        PyObject *type_name = PyType_GetName(Py_TYPE(obj));
        if (!type_name) { PyErr_Clear(); type_name = PyUnicode_FromString("?"); }
        if (type_name)
            PyErr_Format(PyExc_TypeError, "%s: '%s' must be a C-contiguous %s buffer, got %U", fn, name, want,
                         type_name);
        Py_XDECREF(type_name);
        return -1;
    }
    b->held = 1;
    const char *got = format_name(b->view.format, b->view.itemsize);
    if (!got || strcmp(got, want) != 0) {
        if (got) PyErr_Format(PyExc_TypeError, "%s: '%s' must be %s, got %s", fn, name, want, got);
        else PyErr_Format(PyExc_TypeError, "%s: '%s' must be %s, got buffer format '%s' (item size %zd)",
                          fn, name, want, b->view.format ? b->view.format : "B", b->view.itemsize);
        return -1;
    }
    return need_count(b, min_count, fn, name);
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

static void release_all(Buf *bufs, int n)
{
    for (int i = 0; i < n; i++)
        if (bufs[i].held) { PyBuffer_Release(&bufs[i].view); bufs[i].held = 0; }
}

#endif
