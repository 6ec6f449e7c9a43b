/* Clipping in homogeneous clip space, and the setup of the pieces, for the
 * triangles setup.c flagged (a vertex outside the near or far plane or the
 * guard band).
 *
 * The same Sutherland-Hodgman as core/clip.py (which stays the reference the
 * tests compare against) and the same setup as core/raster.py's
 * setup_triangles, one triangle at a time instead of one plane at a time over
 * all of them, with bit-identical records:
 *  - plane distances are summed as NumPy's matmul sums them,
 *    ((x p0 + y p1) + z p2) + w p3, and points interpolated as a + (b - a) t
 *    (-std=c11 turns off fused multiply-adds);
 *  - a plane is applied to every flagged triangle when any of them has a
 *    vertex outside it, as clip.py applies it to the whole batch: a piece
 *    vertex that rounding put just outside is cut again there too;
 *  - after each plane a triangle's pieces are in clip.py's order: those wholly
 *    inside, those with one vertex inside, then the first and the second
 *    halves of those with two.
 * Two passes over the flagged triangles, so that nothing grows with them but
 * the output: the count pass keeps in a byte per triangle how many pieces it
 * keeps; the fill pass clips again and writes them between the unclipped
 * rows, in triangle order (the depth test's tie-break is submission order). */
#include <math.h>
#include <string.h>
#include "clip.h"
#include "records.h"
#include "schedule.h"
#include "setup.h"

static int64_t clip_job_init(ClipJob *j, int threads)
{
    static const double axes[CLIP_PLANES][3] = {{0, 0, 1}, {0, 0, -1}, {-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}};
    for (int k = 0; k < CLIP_PLANES; k++) {
        for (int c = 0; c < 3; c++) j->planes[k][c] = axes[k][c];
        j->planes[k][3] = k < 2 ? 1.0 : k < 4 ? j->guard_x : j->guard_y;
    }
    int64_t flagged = 0;
    for (int64_t t = 0; t < j->triangles; t++) flagged += j->pieces[t] != 0;
    j->chunks = parallel_chunks(threads, flagged);
    j->bounds[0] = 0;
    j->bounds[j->chunks] = j->triangles;
    int c = 1;
    int64_t seen = 0;
    for (int64_t t = 0; t < j->triangles && c < j->chunks; t++) {
        if (!j->pieces[t]) continue;
        if (seen == flagged * c / j->chunks) j->bounds[c++] = t;   /* the chunk starts at this flagged triangle */
        seen++;
    }
    return flagged;
}

static inline void lerp_vertex(const double *a, const double *b, double t, int n, double *out)
{
    for (int i = 0; i < n; i++) out[i] = a[i] + (b[i] - a[i]) * t;
}

/* src's n pieces against plane p into dst, in clip.py's order; returns their
 * number, or -1 when every piece is inside (src stands as it is). */
static int clip_step(const ClipPiece *src, int n, const double p[4], ClipPiece *dst, int64_t *cuts)
{
    double d[CLIP_MAX_PIECES][3];
    int inside[CLIP_MAX_PIECES], groups[4] = {0, 0, 0, 0};
    for (int i = 0; i < n; i++) {
        int in = 0, cut = 0;
        for (int k = 0; k < 3; k++) {
            const double *v = src[i].c[k];
            d[i][k] = ((v[0] * p[0] + v[1] * p[1]) + v[2] * p[2]) + v[3] * p[3];
            in += d[i][k] >= 0;
            cut |= d[i][k] < 0;
        }
        inside[i] = in;
        groups[in]++;
        *cuts += cut;
    }
    if (groups[3] == n) return -1;
    int at[4] = {0, groups[3], groups[3] + groups[1], groups[3] + groups[1] + groups[2]};  /* keep, one, two a, two b */
    for (int i = 0; i < n; i++) {
        const ClipPiece *s = &src[i];
        int lead = 0;   /* one inside: the inside vertex; two: the outside one */
        if (inside[i] == 3) { dst[at[0]++] = *s; continue; }
        if (inside[i] == 0) continue;
        while ((d[i][lead] >= 0) != (inside[i] == 1)) lead++;
        int o0 = lead, o1 = (lead + 1) % 3, o2 = (lead + 2) % 3;
        if (inside[i] == 1) {
            ClipPiece *q = &dst[at[1]++];
            double t1 = d[i][o0] / (d[i][o0] - d[i][o1]), t2 = d[i][o0] / (d[i][o0] - d[i][o2]);
            memcpy(q->c[0], s->c[o0], sizeof q->c[0]);
            memcpy(q->b[0], s->b[o0], sizeof q->b[0]);
            lerp_vertex(s->c[o0], s->c[o1], t1, 4, q->c[1]);
            lerp_vertex(s->b[o0], s->b[o1], t1, 3, q->b[1]);
            lerp_vertex(s->c[o0], s->c[o2], t2, 4, q->c[2]);
            lerp_vertex(s->b[o0], s->b[o2], t2, 3, q->b[2]);
        } else {
            /* the polygon a, v1, v2, b (the original winding) as (a, v1, v2) and (a, v2, b) */
            ClipPiece *qa = &dst[at[2]++], *qb = &dst[at[3]++];
            double t1 = d[i][o1] / (d[i][o1] - d[i][o0]), t2 = d[i][o2] / (d[i][o2] - d[i][o0]);
            lerp_vertex(s->c[o1], s->c[o0], t1, 4, qa->c[0]);
            lerp_vertex(s->b[o1], s->b[o0], t1, 3, qa->b[0]);
            memcpy(qa->c[1], s->c[o1], sizeof qa->c[1]);
            memcpy(qa->b[1], s->b[o1], sizeof qa->b[1]);
            memcpy(qa->c[2], s->c[o2], sizeof qa->c[2]);
            memcpy(qa->b[2], s->b[o2], sizeof qa->b[2]);
            memcpy(qb->c[0], qa->c[0], sizeof qb->c[0]);
            memcpy(qb->b[0], qa->b[0], sizeof qb->b[0]);
            memcpy(qb->c[1], s->c[o2], sizeof qb->c[1]);
            memcpy(qb->b[1], s->b[o2], sizeof qb->b[1]);
            lerp_vertex(s->c[o2], s->c[o0], t2, 4, qb->c[2]);
            lerp_vertex(s->b[o2], s->b[o0], t2, 3, qb->b[2]);
        }
    }
    return at[3];
}

/* Triangle t's pieces after every applied plane: their number, *out pointing
 * at them (in one of the two buffers). */
static int clip_one(const ClipJob *j, int64_t t, ClipPiece *a, ClipPiece *b, const ClipPiece **out, int64_t *cuts)
{
    for (int k = 0; k < 3; k++) {
        memcpy(a[0].c[k], j->clip_vertices + 4 * (int64_t)j->corner_vertex[3 * t + k], sizeof a[0].c[k]);
        for (int c = 0; c < 3; c++) a[0].b[k][c] = k == c;
    }
    int n = 1;
    for (int k = 0; k < CLIP_PLANES && n > 0; k++) {
        if (!(j->plane_mask >> k & 1)) continue;
        int m = clip_step(a, n, j->planes[k], b, cuts);
        if (m < 0) continue;
        ClipPiece *swap = a;
        a = b;
        b = swap;
        n = m;
    }
    *out = a;
    return n;
}

/* NumPy's float64 -> int64 cast on x86: out of range (and NaN) gives INT64_MIN. */
static inline int64_t cast_int64(double v)
{
    return v >= -9223372036854775808.0 && v < 9223372036854775808.0 ? (int64_t)v : INT64_MIN;
}

/* raster.py's to_screen and snap of a piece's vertices, then its placement. */
static Placement place_piece(const ClipJob *j, const ClipPiece *p, double screen[6], int64_t fx[3], int64_t fy[3],
                             int32_t bbox[4])
{
    const double half_w = j->width * 0.5, half_h = j->height * 0.5;
    for (int k = 0; k < 3; k++) {
        const double *v = p->c[k];
        screen[2 * k] = (v[0] / v[3] + 1.0) * half_w;
        screen[2 * k + 1] = (v[1] / v[3] + 1.0) * half_h;
        fx[k] = cast_int64(nearbyint(screen[2 * k] * SUBPIXEL_ONE));
        fy[k] = cast_int64(nearbyint(screen[2 * k + 1] * SUBPIXEL_ONE));
    }
    return place_triangle(fx, fy, j->region, j->backface_culling, bbox);
}

static void clip_count_range(void *ctx, int thread, int64_t begin, int64_t end)
{
    ClipJob *j = ctx;
    ClipPiece a[CLIP_MAX_PIECES], b[CLIP_MAX_PIECES];
    int64_t kept = 0, cuts = 0, counts[PLACE_OFFSCREEN + 1] = {0};
    for (int64_t t = j->bounds[thread]; t < j->bounds[thread + 1]; t++) {
        if (!j->pieces[t]) continue;
        const ClipPiece *p;
        int n = clip_one(j, t, a, b, &p, &cuts), k = 0;
        for (int i = 0; i < n; i++) {
            double screen[6];
            int64_t fx[3], fy[3];
            int32_t bbox[4];
            Placement place = place_piece(j, &p[i], screen, fx, fy, bbox);
            counts[place]++;
            k += place == PLACE_FRONT || place == PLACE_BACK;
        }
        j->pieces[t] = (uint8_t)(1 + k);
        kept += k;
    }
    j->chunk[thread].kept = kept;
    j->chunk[thread].cuts = cuts;
    j->chunk[thread].degenerate = counts[PLACE_DEGENERATE];
    j->chunk[thread].culled = counts[PLACE_CULLED];
    j->chunk[thread].offscreen = counts[PLACE_OFFSCREEN];
}

/* First row in [lo, hi) whose orig is >= t (the rows are in triangle order). */
static int64_t first_row_from(const int32_t *orig, int64_t lo, int64_t hi, int64_t t)
{
    while (lo < hi) {
        int64_t mid = lo + (hi - lo) / 2;
        if (orig[mid] < t) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}

static int clip_fill_plan(ClipJob *j, int64_t kept, int64_t *pieces_total)
{
    int64_t total = 0, rows_before = 0;
    for (int c = 0; c < j->chunks; c++) {
        int64_t k = 0;
        for (int64_t t = j->bounds[c]; t < j->bounds[c + 1]; t++) {
            if (j->pieces[t] > 1 + CLIP_MAX_PIECES) return -1;
            k += j->pieces[t] ? j->pieces[t] - 1 : 0;
        }
        /* a chunk's unclipped rows: those of its triangles (searched from the
         * last chunk's end, so that whatever orig holds no row goes to two chunks) */
        int64_t first = c + 1 < j->chunks ? first_row_from(j->orig, rows_before, kept, j->bounds[c + 1]) : kept;
        j->chunk[c].kept_rows = first - rows_before;
        j->chunk[c].piece_begin = total;
        j->chunk[c].row_begin = rows_before + total;
        j->chunk[c].kept = k;
        j->chunk[c].row_end = first + total + k;
        j->chunk[c].mismatch = 0;
        rows_before = first;
        total += k;
    }
    *pieces_total = total;
    return 0;
}

static void clip_open_gaps(ClipJob *j, int64_t kept)
{
    /* the last chunk first: rows only move up, and never past the next chunk's first row */
    int64_t from = kept;
    for (int c = j->chunks - 1; c >= 0; c--) {
        from -= j->chunk[c].kept_rows;
        MOVE_RECORDS(j, j->chunk[c].row_begin, from, j->chunk[c].kept_rows);
    }
}

/* One piece's records at row `row`, its barycentrics at row `at` of piece_bary. */
static void write_piece(ClipJob *j, const ClipPiece *p, int back, const double screen[6], const int64_t fx[3],
                        const int64_t fy[3], const int32_t bbox[4], int64_t t, int64_t row, int64_t at)
{
    int order[3] = {0, back ? 2 : 1, back ? 1 : 2};
    for (int c = 0; c < 3; c++) {
        int k = order[c];
        const double *v = p->c[k];
        j->xy[6 * row + 2 * c] = (int32_t)fx[k];       /* astype(int32): the low 32 bits */
        j->xy[6 * row + 2 * c + 1] = (int32_t)fy[k];
        j->screen[6 * row + 2 * c] = screen[2 * k];
        j->screen[6 * row + 2 * c + 1] = screen[2 * k + 1];
        j->depth[3 * row + c] = (float)((v[3] - v[2]) / v[3]);
        j->inv_w[3 * row + c] = (float)(1.0 / v[3]);
        memcpy(j->piece_bary + 9 * at + 3 * c, p->b[k], 3 * sizeof(double));
    }
    memcpy(j->bbox + 4 * row, bbox, 4 * sizeof(int32_t));
    j->piece[row] = (int32_t)at;
    j->orig[row] = (int32_t)t;
}

/* The chunk's rows from the last down: the unclipped rows after a flagged
 * triangle move up over the gap its pieces need; once no piece is left to
 * place, the rows below are where they belong. */
static void clip_fill_range(void *ctx, int thread, int64_t begin, int64_t end)
{
    ClipJob *j = ctx;
    ClipPiece a[CLIP_MAX_PIECES], b[CLIP_MAX_PIECES];
    const int64_t row_begin = j->chunk[thread].row_begin;
    int64_t write = j->chunk[thread].row_end, read = row_begin + j->chunk[thread].kept_rows;
    int64_t at = j->chunk[thread].piece_begin + j->chunk[thread].kept, cuts = 0;
    for (int64_t t = j->bounds[thread + 1] - 1; t >= j->bounds[thread] && write > read; t--) {
        if (!j->pieces[t]) continue;
        int64_t above = read;
        while (above > row_begin && j->orig[above - 1] > t) above--;
        MOVE_RECORDS(j, write - (read - above), above, read - above);
        write -= read - above;
        read = above;
        int want = j->pieces[t] - 1, n, k = 0;
        if (!want) continue;
        const ClipPiece *p;
        n = clip_one(j, t, a, b, &p, &cuts);
        int64_t fx[CLIP_MAX_PIECES][3], fy[CLIP_MAX_PIECES][3];
        double screen[CLIP_MAX_PIECES][6];
        int32_t bbox[CLIP_MAX_PIECES][4];
        Placement place[CLIP_MAX_PIECES];
        for (int i = 0; i < n; i++) {
            place[i] = place_piece(j, &p[i], screen[i], fx[i], fy[i], bbox[i]);
            k += place[i] == PLACE_FRONT || place[i] == PLACE_BACK;
        }
        if (k != want || want > write - read) { j->chunk[thread].mismatch = 1; return; }
        write -= want;
        at -= want;
        for (int i = 0, row = 0; i < n; i++)
            if (place[i] == PLACE_FRONT || place[i] == PLACE_BACK) {
                write_piece(j, &p[i], place[i] == PLACE_BACK, screen[i], fx[i], fy[i], bbox[i], t, write + row, at + row);
                row++;
            }
    }
    if (write != read) j->chunk[thread].mismatch = 1;
}
