/* The module's constants, generated from the X-macro lists of limits.h and
 * records.h: core/limits.py reads them instead of repeating them. */
#include "exports.h"
#include "limits.h"
#include "records.h"
#include "render_buffers.h"
#include "setup.h"

/* groups[group][name] = code, the group's dict made on first use. */
static int add_code(PyObject *groups, const char *group, const char *name, long code)
{
    PyObject *d = PyDict_GetItemString(groups, group);
    if (!d) {
        d = PyDict_New();
        if (!d || PyDict_SetItemString(groups, group, d) < 0) { Py_XDECREF(d); return -1; }
        Py_DECREF(d);
    }
    PyObject *v = PyLong_FromLong(code);
    int rc = v ? PyDict_SetItemString(d, name, v) : -1;
    Py_XDECREF(v);
    return rc < 0 ? -1 : 0;
}

/* m.name = value and constants[name] = value; steals the reference to value. */
static int add_value(PyObject *m, PyObject *constants, const char *name, PyObject *value)
{
    int rc = value && PyModule_AddObjectRef(m, name, value) == 0 && PyDict_SetItemString(constants, name, value) == 0;
    Py_XDECREF(value);
    return rc ? 0 : -1;
}

/* layout[name] = (first float, width) of a record field. */
static int add_field(PyObject *layout, const char *name, long at, long width)
{
    PyObject *v = Py_BuildValue("(ll)", at, width);
    int rc = v ? PyDict_SetItemString(layout, name, v) : -1;
    Py_XDECREF(v);
    return rc < 0 ? -1 : 0;
}

/* Each record's fields as a dict name -> (first float, width), its size as
 * width 0 (MATERIAL_STRIDE, LIGHT_STRIDE, FLOAT_PARAMS): the layout itself,
 * for tests that the fields neither overlap nor leave the record. */
static int add_layouts(PyObject *m)
{
    PyObject *material = PyDict_New(), *light = PyDict_New(), *float_params = PyDict_New(), *layout;
    int rc = material && light && float_params ? 0 : -1;
#define FIELD(name, at, width) rc |= add_field(layout, #name, at, width);
    if (!rc) {
        layout = material; TESSERA_MATERIAL_FIELDS(FIELD)
        layout = light; TESSERA_LIGHT_FIELDS(FIELD)
        layout = float_params; TESSERA_FLOAT_PARAMS(FIELD)
    }
#undef FIELD
    if (!rc) rc |= PyModule_AddObjectRef(m, "MATERIAL_LAYOUT", material);
    if (!rc) rc |= PyModule_AddObjectRef(m, "LIGHT_LAYOUT", light);
    if (!rc) rc |= PyModule_AddObjectRef(m, "FLOAT_PARAMS_LAYOUT", float_params);
    Py_XDECREF(material);
    Py_XDECREF(light);
    Py_XDECREF(float_params);
    return rc ? -1 : 0;
}

/* Every limit, offset, count and code of limits.h and records.h as a module
 * attribute of the same name, and all of them in CONSTANTS; each code group
 * also as GROUP_CODES, a dict of its names ("REPEAT": WRAP_REPEAT, ...) in
 * code order; the names of render_tiles' buffers as RENDER_BUFFERS. */
static int add_constants(PyObject *m)
{
    int rc = 0;
    PyObject *groups = PyDict_New(), *constants = PyDict_New();
    if (!groups || !constants) { Py_XDECREF(groups); Py_XDECREF(constants); return -1; }
#define ADD_INT(name) rc |= add_value(m, constants, #name, PyLong_FromLong(name));
#define ADD_FLOAT(name) rc |= add_value(m, constants, #name, PyFloat_FromDouble(name));
#define ADD_OFFSET(name, at, width) ADD_INT(name)
#define ADD_MARKER(name, value) ADD_INT(name)
#define ADD_CODE(group, name) ADD_INT(group##_##name) rc |= add_code(groups, #group "_CODES", #name, group##_##name);
    TESSERA_LIMITS(ADD_INT, ADD_FLOAT)
    TESSERA_MATERIAL_FIELDS(ADD_OFFSET)
    TESSERA_LIGHT_FIELDS(ADD_OFFSET)
    TESSERA_FLOAT_PARAMS(ADD_OFFSET)
    TESSERA_INT_PARAMS(ADD_INT)
    TESSERA_STATS(ADD_INT)
    TESSERA_COUNTS(ADD_INT)
    TESSERA_MARKERS(ADD_MARKER)
    TESSERA_CODES(ADD_CODE)
#undef ADD_INT
#undef ADD_FLOAT
#undef ADD_OFFSET
#undef ADD_MARKER
#undef ADD_CODE
    rc |= PyModule_AddIntConstant(m, "SCREEN_VERTEX_BYTES", (long)sizeof(ScreenVertex));
    PyObject *key, *value;
    Py_ssize_t pos = 0;
    while (!rc && PyDict_Next(groups, &pos, &key, &value)) {
        rc |= PyModule_AddObjectRef(m, PyUnicode_AsUTF8AndSize(key, NULL), value);
    }
    Py_DECREF(groups);
    if (!rc) rc |= PyModule_AddObjectRef(m, "CONSTANTS", constants);
    Py_DECREF(constants);
    PyObject *names = PyTuple_New(RENDER_ARGS);
    if (!names) return -1;
    for (int i = 0; i < RENDER_ARGS; i++) {
        PyObject *name = PyUnicode_FromString(render_buffers[i].name);
        if (!name || PyTuple_SetItem(names, i, name) < 0) rc = -1;
    }
    if (!rc) rc |= PyModule_AddObjectRef(m, "RENDER_BUFFERS", names);
    Py_DECREF(names);
    return rc ? -1 : 0;
}
