/* Corner attributes of one mesh: world positions gathered per corner, unit
 * face normals (p1 - p0) x (p2 - p0), facing, and the corner normals (given
 * ones transformed, or vertex normals averaged from the faces). The per-
 * triangle passes run on all threads. The NumPy equivalents
 * (shade.face_normals, shade.vertex_normals) are the reference in the tests. */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include "transform.h"

static void transform_vertices_range(void *ctx, int thread, int64_t begin, int64_t end)
{
    VertexJob *j = ctx;
    const double *m = j->m, *q = j->mvp;
    int bad = 0;
    for (int64_t v = begin; v < end; v++) {
        const float *p = j->positions + 3 * v;
        double x = p[0], y = p[1], z = p[2];
        double wx = m[0] * x + m[1] * y + m[2] * z + m[3];
        double wy = m[4] * x + m[5] * y + m[6] * z + m[7];
        double wz = m[8] * x + m[9] * y + m[10] * z + m[11];
        double *w = j->world + 3 * v, *c = j->clip + 4 * v;
        w[0] = wx; w[1] = wy; w[2] = wz;
        for (int r = 0; r < 4; r++) c[r] = q[4 * r] * wx + q[4 * r + 1] * wy + q[4 * r + 2] * wz + q[4 * r + 3];
        /* written so that NaN fails too */
        bad |= !(fabs(wx) <= FLT_MAX && fabs(wy) <= FLT_MAX && fabs(wz) <= FLT_MAX)
             | !(fabs(c[0]) <= DBL_MAX && fabs(c[1]) <= DBL_MAX && fabs(c[2]) <= DBL_MAX && fabs(c[3]) <= DBL_MAX);
    }
    j->out_of_range[thread] = bad;
}

static void assemble_range(void *ctx, int thread, int64_t begin, int64_t end)
{
    AssembleJob *j = ctx;
    (void)thread;
    for (int64_t t = begin; t < end; t++) {
        const double *p[3];
        for (int c = 0; c < 3; c++) {
            p[c] = j->world + 3 * (int64_t)j->tris[3 * t + c];
            for (int k = 0; k < 3; k++) j->corner_pos[9 * t + 3 * c + k] = (float)p[c][k];
        }
        double a[3] = {p[1][0] - p[0][0], p[1][1] - p[0][1], p[1][2] - p[0][2]};
        double b[3] = {p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]};
        double n[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
        double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        double inv = len > 0 ? 1.0 / len : 0.0;   /* degenerate faces: a zero normal, no vote */
        double towards = 0;
        for (int k = 0; k < 3; k++) {
            n[k] *= inv;
            j->face_normal[3 * t + k] = (float)n[k];
            towards += n[k] * (j->orthographic ? -j->forward[k] : j->eye[k] - (p[0][k] + p[1][k] + p[2][k]) / 3.0);
        }
        j->facing[t] = towards >= 0 ? 1.0f : -1.0f;
    }
}

/* Vertex normals where the mesh brings none, as the notes define them:
 * N_v = sum_i N_i / |sum_i N_i| over the unit normals of the faces around v.
 * Serial: the sums scatter into shared vertices. */
static int average_vertex_normals(const int32_t *tris, int64_t triangles, int64_t vertices,
                                  const float *face_normal, float *corner_normal)
{
    double *sums = calloc((size_t)(vertices > 0 ? vertices : 1) * 3, sizeof(double));
    if (!sums) return -1;
    for (int64_t t = 0; t < triangles; t++)
        for (int c = 0; c < 3; c++)
            for (int k = 0; k < 3; k++) sums[3 * (int64_t)tris[3 * t + c] + k] += face_normal[3 * t + k];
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
    return 0;
}

static void transform_normals_range(void *ctx, int thread, int64_t begin, int64_t end)
{
    NormalJob *j = ctx;
    const double *m = j->inverse;
    int64_t repaired = 0;
    for (int64_t t = begin; t < end; t++) {
        for (int c = 0; c < 3; c++) {
            const float *n = j->given + 9 * t + 3 * j->order[c];
            double x = n[0] * m[0] + n[1] * m[3] + n[2] * m[6];
            double y = n[0] * m[1] + n[1] * m[4] + n[2] * m[7];
            double z = n[0] * m[2] + n[1] * m[5] + n[2] * m[8];
            double len = sqrt(x * x + y * y + z * z);
            float *o = j->out + 9 * t + 3 * c;
            if (len > 0) {
                double inv = 1.0 / len;
                o[0] = (float)(x * inv); o[1] = (float)(y * inv); o[2] = (float)(z * inv);
            } else {
                const float *fn = j->face_normal + 3 * t;
                o[0] = fn[0]; o[1] = fn[1]; o[2] = fn[2];
                repaired++;
            }
        }
    }
    j->repaired[thread] = repaired;
}
