/* The transform stage's kernels (transform.c). */
#ifndef TESSERA_TRANSFORM_H
#define TESSERA_TRANSFORM_H

#include <stdint.h>
#include "limits.h"

/* Vertices to world space (relative to the camera) and to clip space, in
 * double: world = M p + t, clip = MVP world (both matrices row-major). */
typedef struct {
    const float *positions; double *world, *clip;
    double m[12], mvp[16];
    int out_of_range[MAX_THREADS];  /* a world coordinate beyond float32, or a clip one not finite */
} VertexJob;

/* `facing` (+1 / -1): whether the face's geometric normal points at the
 * viewer, an eye point (perspective) or against a view direction (orthographic);
 * two-sided lighting flips the normals of the faces that do not. */
typedef struct {
    const double *world; const int32_t *tris;
    float *corner_pos, *face_normal, *facing;
    double eye[3], forward[3]; int orthographic;
} AssembleJob;

/* Given corner normals through the inverse transpose of the mesh matrix
 * (row vectors: n' = n M^-1), normalized. Done in double, whose range holds
 * the product of any finite float32 normal and the (power-of-two scaled)
 * inverse, so every non-zero normal keeps its direction; an exactly zero one
 * takes its face's normal and is counted. `order` is the corner permutation
 * of a mirrored mesh (0 2 1), identity otherwise. */
typedef struct {
    const float *given; const double *inverse; const float *face_normal; float *out;
    int order[3]; int64_t repaired[MAX_THREADS];
} NormalJob;

static void transform_vertices_range(void *ctx, int thread, int64_t begin, int64_t end);
static void assemble_range(void *ctx, int thread, int64_t begin, int64_t end);
static void transform_normals_range(void *ctx, int thread, int64_t begin, int64_t end);
/* Vertex normals averaged from the faces; 0, or -1 when out of memory. */
static int average_vertex_normals(const int32_t *tris, int64_t triangles, int64_t vertices,
                                  const float *face_normal, float *corner_normal);

#endif
