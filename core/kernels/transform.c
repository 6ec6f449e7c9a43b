/* Corner attributes of one mesh, in one pass over its triangles: world
 * positions gathered per corner, unit face normals (p1 - p0) x (p2 - p0), and,
 * when the mesh brings no normals, vertex normals as the notes define them,
 * N_v = sum_i N_i / |sum_i N_i| over the faces around each vertex (unit face
 * normals, not area-weighted). The NumPy equivalents (shade.face_normals,
 * shade.vertex_normals) are the reference in the tests. */
#include <math.h>
#include <stdlib.h>
#include "limits.h"

/* `facing` (+1 / -1): whether the face's geometric normal points at the
 * viewer, an eye point (perspective) or against a view direction (orthographic);
 * two-sided lighting flips the normals of the faces that do not. */
static int assemble_mesh(const double *world, int64_t vertices, const int32_t *tris, int64_t triangles,
                         float *corner_pos, float *face_normal, float *corner_normal /* NULL: normals given */,
                         float *facing, const double eye[3], const double forward[3], int orthographic)
{
    double *sums = NULL;
    if (corner_normal) {
        sums = calloc((size_t)(vertices > 0 ? vertices : 1) * 3, sizeof(double));
        if (!sums) return -1;
    }
    for (int64_t t = 0; t < triangles; t++) {
        const double *p[3];
        for (int c = 0; c < 3; c++) {
            p[c] = world + 3 * (int64_t)tris[3 * t + c];
            for (int k = 0; k < 3; k++) corner_pos[9 * t + 3 * c + k] = (float)p[c][k];
        }
        double a[3] = {p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]};
        double b[3] = {p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]};
        double n[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
        double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        double inv = len > 0 ? 1.0 / len : 0.0;   /* degenerate faces: a zero normal, no vote */
        for (int k = 0; k < 3; k++) {
            n[k] *= inv;
            face_normal[3 * t + k] = (float)n[k];
        }
        double towards = 0;
        for (int k = 0; k < 3; k++)
            towards += n[k] * (orthographic ? -forward[k] : eye[k] - (p[0][k] + p[1][k] + p[2][k]) / 3.0);
        facing[t] = towards >= 0 ? 1.0f : -1.0f;
        if (sums)
            for (int c = 0; c < 3; c++)
                for (int k = 0; k < 3; k++) sums[3 * (int64_t)tris[3 * t + c] + k] += n[k];
    }
    if (sums) {
        for (int64_t v = 0; v < vertices; v++) {
            double *s = sums + 3 * v;
            double len = sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
            if (len > 1e-30) { s[0] /= len; s[1] /= len; s[2] /= len; }
            else { s[0] = 0; s[1] = 0; s[2] = 1; }   /* faces that cancel: +z rather than NaN */
        }
        for (int64_t t = 0; t < triangles; t++)
            for (int c = 0; c < 3; c++)
                for (int k = 0; k < 3; k++)
                    corner_normal[9 * t + 3 * c + k] = (float)sums[3 * (int64_t)tris[3 * t + c] + k];
        free(sums);
    }
    return 0;
}
