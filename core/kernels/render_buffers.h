/* render_tiles' buffers: their names, element types and which the kernel
 * writes (render_buffers.c checks them; core/pipeline.py's kernel_buffers
 * builds the dict). */
#ifndef TESSERA_RENDER_BUFFERS_H
#define TESSERA_RENDER_BUFFERS_H

#include "buffers.h"
#include "kernel_frame.h"

/* X(name, element type, written by the kernel, KernelFrame field), in the
 * order of A_name; the outputs are kernel_frame.h's TESSERA_FRAME_OUTPUTS. */
#define RENDER_OUTPUT(X, name, field, ctype, type, flag, values) X(name, type, 1, field)
#define TESSERA_RENDER_BUFFERS(X) \
    X(ip, INT32, 0, ip) X(fp, FLOAT32, 0, fp) X(sample_xy, INT32, 0, sample_xy) \
    X(tri_xy, INT32, 0, tri.xy) X(tri_screen, FLOAT64, 0, tri.screen) X(tri_bbox, INT32, 0, tri.bbox) \
    X(tri_depth, FLOAT32, 0, tri.depth) X(tri_inv_w, FLOAT32, 0, tri.inv_w) X(tri_piece, INT32, 0, tri.piece) \
    X(tri_piece_bary, FLOAT64, 0, tri.piece_bary) X(tri_orig, INT32, 0, tri.orig) \
    X(tile_offsets, INT32, 0, tile_offsets) X(tile_triangles, INT32, 0, tile_triangles) \
    X(corner_position, FLOAT32, 0, corners.position) X(corner_normal, FLOAT32, 0, corners.normal) \
    X(corner_uv, FLOAT32, 0, corners.uv) X(corner_color, FLOAT32, 0, corners.color) \
    X(corner_light, FLOAT32, 0, corners.light) X(face_light, FLOAT32, 0, corners.face_light) \
    X(face_normal, FLOAT32, 0, corners.face_normal) X(material, INT32, 0, corners.material) \
    X(facing, FLOAT32, 0, corners.facing) X(mesh, INT32, 0, corners.mesh) \
    X(materials, FLOAT32, 0, materials) X(lights, FLOAT32, 0, lights) \
    X(texels, FLOAT32, 0, textures.texels) X(level_table, INT32, 0, textures.level_table) \
    X(texture_table, INT32, 0, textures.texture_table) \
    TESSERA_FRAME_OUTPUTS(RENDER_OUTPUT, X) \
    X(stats, INT64, 1, stats)

#define RENDER_ENUM(name, type, writable, field) A_##name,
enum { TESSERA_RENDER_BUFFERS(RENDER_ENUM) RENDER_ARGS };
#undef RENDER_ENUM

typedef struct { const char *name; ElementType type; int writable; } BufferSpec;
static const BufferSpec render_buffers[RENDER_ARGS];

/* The dict's buffers into b, checked for type and writability; TypeError for
 * a missing or unknown name. */
static int get_render_buffers(PyObject *dict, Buf *b);
/* The sizes the frame's parameters imply (ValueError naming the buffer), and
 * that the tiles' triangle indices are screen triangles. */
static int check_render_sizes(const Buf *b, long tile_begin, long tile_end);

#endif
