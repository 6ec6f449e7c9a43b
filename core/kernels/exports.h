/* What the module exports besides its functions (exports.c). */
#ifndef TESSERA_EXPORTS_H
#define TESSERA_EXPORTS_H

#include <Python.h>

/* Every limit, offset, count and code (limits.h, records.h) under its C name,
 * and all of them in the dict CONSTANTS; the code groups as GROUP_CODES
 * dicts, RENDER_BUFFERS, SCREEN_VERTEX_BYTES. */
static int add_constants(PyObject *m);
/* MATERIAL_LAYOUT, LIGHT_LAYOUT, FLOAT_PARAMS_LAYOUT: name -> (first float, width). */
static int add_layouts(PyObject *m);

#endif
