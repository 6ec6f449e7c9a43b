/* The block rasterizer: the scalar path's coverage and depth keys (raster.c),
 * eight samples an instruction.
 *
 * Inside a tile, a triangle's box is cut into 16 x 16-pixel blocks aligned to
 * the tile, and a partly covered block into fine blocks (8 x 4 pixels at one
 * sample, 4 x 4 otherwise), as llvmpipe's lp_rast_tri and Intel's Masked
 * Occlusion Culling do. Each block is classified exactly, in int64, from the
 * extremes of E_k + bias_k over its samples (E is affine, so they are at the
 * corners plus the extreme sample offsets): rejected when some edge's largest
 * value is negative, accepted when every edge's smallest is >= 0, partial
 * otherwise. Accepted and partial blocks are then evaluated sample by sample
 * in 32-bit lanes: eight consecutive samples of the tile buffer (8 / S pixels
 * of a row, or half a pixel at 16 samples), the same inside test (E + bias
 * >= 0, so the same top-left rule and watertightness) and the same depth key,
 * (float)((w0 d0 + w1 d1 + w2 d2) / (2 area)) in double, the same operations
 * in the same order with no contraction, so the buffers are bit-identical to
 * the scalar path's. Within one triangle every sample is written at most once,
 * so the order in which lanes are visited cannot change a result; triangles
 * still arrive in bin order, and the strict '>' keeps the earlier on a tie.
 *
 * Why 32-bit lanes cannot overflow. A block's lanes hold v_k = E_k(p) + bias_k
 * - o_k for samples p of the block only (lanes of pixels outside the box are
 * computed, then masked, but are still the block's samples), so v_k lies in
 * [lo_k - o_k, hi_k - o_k], lo_k and hi_k the extremes classify_block finds.
 * Those differ by at most span_k = (|a_k| + |b_k|) 2^8 16: a block is at most
 * 16 pixels a side and a sample lies within its pixel. The block path takes
 * only triangles with |a_k| + |b_k| <= 2^18 (edges under 1024 pixels a side),
 * so span_k <= 2^30. o_k = 0 when the edge is partial in the block (lo_k < 0
 * <= hi_k, so |v_k| <= span_k) or when hi_k <= 2^30; otherwise (every sample
 * inside the edge, far from it) o_k = lo_k and v_k is in [0, span_k]. Either
 * way |v_k| <= 2^30, and v_k - bias_k (bias_k is 0 or -1) fits too. Lane
 * arithmetic is modulo 2^32 (unsigned), so an intermediate sum may wrap: a
 * lane's final value is the true one. Larger triangles take the scalar path,
 * whose int64 bound is limits.h's.
 * The depth weights are w_k = (double)(v_k - bias_k) when every o_k is 0 and
 * (double)v_k + (double)(o_k - bias_k) otherwise, both equal to E_k(p): the
 * terms are integers below 2^53, so the sum is exact, as the scalar
 * path's (double)(e - bias) is. */
#include <stdint.h>
#include <stdlib.h>
#include "raster_blocks.h"

static RasterLanes *raster_lanes_new(const KernelFrame *f)
{
    RasterLanes *l = aligned_alloc(32, (sizeof(RasterLanes) + 31) / 32 * 32);
    if (!l) return NULL;
    const int S = f->ip[P_SAMPLES];
    l->samples = S;
    l->group_px = S <= LANES ? LANES / S : 1;
    l->group_shift = __builtin_ctz((unsigned)l->group_px);
    l->group_vectors = S <= LANES ? 1 : S / LANES;
    l->fine_w = l->group_px > 4 ? l->group_px : 4;
    for (int h = 0; h < 2; h++)
        for (int j = 0; j < LANES; j++) {
            int lane = h * LANES + j, s = lane % S, pixel = S <= LANES ? lane / S : 0;
            l->lane_x[h][j] = (pixel << SUBPIXEL_BITS) + f->sample_xy[2 * s];
            l->lane_y[h][j] = f->sample_xy[2 * s + 1];
            if (h == 0) l->lane_px[j] = pixel;
        }
    return l;
}
