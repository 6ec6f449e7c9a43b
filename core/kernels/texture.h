/* Texture sampling (texture.c): what shading uses. */
#ifndef TESSERA_TEXTURE_H
#define TESSERA_TEXTURE_H

#include <stdint.h>
#include "kernel_frame.h"
#include "lanes.h"

typedef struct { float r, g, b, a; } Texel;

/* ---- the formulas of both samplers ---------------------------------------
 * One source for texture.c (double) and texture_lanes.c (f8), as lanes.h's
 * LANE_GENERIC; NumPy's are core/texture.py, the independent reference. */

/* The coordinate u in texels of a level `size` texels wide. The period is
 * taken out before scaling so that u = 1e6 + 0.3 keeps the precision of 0.3;
 * EXTEND and CLIP give the same answer anywhere past the edge, so clamping
 * keeps huge u out of overflow. */
#define WRAP_SCALED(T, S, function) \
    LANE_INLINE T function(T u, T size, int wrap) \
    { \
        if (wrap == WRAP_REPEAT) return (u - lane_floor(u)) * size; \
        if (wrap == WRAP_MIRROR) return (u - lane_const(u, 2) * lane_floor(u * lane_const(u, 0.5))) * size; \
        return lane_min(lane_max(u * size, lane_const(u, -2)), size + lane_const(u, 2)); \
    }
LANE_GENERIC(wrap_scaled, WRAP_SCALED)
#undef WRAP_SCALED
#define wrap_scaled(u, ...) lane_generic(wrap_scaled, u)(u, __VA_ARGS__)

/* Trilinear's level of detail, D = log2 L + lod_bias, L = max(|(du/dx,
 * dv/dx)|, |(du/dy, dv/dy)|) in texels of level 0 (w x h); duv = du/dx dv/dx
 * du/dy dv/dy. A footprint past the type's range: lane_far, past every level. */
#define MIP_LOD(T, S, function) \
    LANE_INLINE T function(const T duv[4], S w, S h, S lod_bias) \
    { \
        T ux = duv[0] * w, vx = duv[1] * h, uy = duv[2] * w, vy = duv[3] * h; \
        T l2 = lane_max(ux * ux + vx * vx, uy * uy + vy * vy); \
        T lod = lane_const(l2, 0.5) * lane_log2(l2) + lod_bias; \
        return lane_select((l2 != l2) | (l2 > lane_huge(l2)), lane_far(l2), lod); \
    }
LANE_GENERIC(mip_lod, MIP_LOD)
#undef MIP_LOD
#define mip_lod(duv, ...) lane_generic(mip_lod, (duv)[0])(duv, __VA_ARGS__)

/* The level below lod (clamped to [0, top], NaN to 0) and, in *frac, the
 * fraction of the way to the next. */
#define MIP_LEVEL(T, S, function) \
    LANE_INLINE T function(T lod, S top, T *frac) \
    { \
        lod = lane_min(lane_select(lod > 0, lod, lane_const(lod, 0)), lane_const(lod, top)); \
        T level = lane_floor(lod); \
        *frac = lod - level; \
        return level; \
    }
LANE_GENERIC(mip_level, MIP_LEVEL)
#undef MIP_LEVEL
#define mip_level(lod, ...) lane_generic(mip_level, lod)(lod, __VA_ARGS__)

/* Anisotropic filtering's footprint: its axes' lengths in texels of level 0
 * (w x h), the major axis (au, av) in uv, and the number of trilinear probes
 * along it, n = min(ceil(major / minor), MAX_ANISOTROPY) (MAX_ANISOTROPY
 * when minor is 0 and major not, 1 when both are). The probes sit at
 * (i + .5) / n - .5 of the major axis (probe_offset), each at the level of
 * major / n. */
#define ANISOTROPIC_PROBES(T, S, function) \
    LANE_INLINE T function(const T duv[4], S w, S h, T *major, T *minor, T *au, T *av) \
    { \
        T lx = lane_sqrt(duv[0] * duv[0] * w * w + duv[1] * duv[1] * h * h); \
        T ly = lane_sqrt(duv[2] * duv[2] * w * w + duv[3] * duv[3] * h * h); \
        const T zero = lane_const(lx, 0), one = lane_const(lx, 1), most = lane_const(lx, MAX_ANISOTROPY); \
        *major = lane_max(lx, ly); \
        *minor = lane_select(lx > ly, ly, lx); \
        *au = lane_select(lx > ly, duv[0], duv[2]); \
        *av = lane_select(lx > ly, duv[1], duv[3]); \
        T ratio = lane_ceil(*major / lane_select(*minor > zero, *minor, one)); \
        return lane_select(*minor > zero, lane_min(ratio, most), lane_select(*major > zero, most, one)); \
    }
LANE_GENERIC(anisotropic_probes, ANISOTROPIC_PROBES)
#undef ANISOTROPIC_PROBES
#define anisotropic_probes(duv, ...) lane_generic(anisotropic_probes, (duv)[0])(duv, __VA_ARGS__)
#define PROBE_OFFSET(T, S, function) \
    LANE_INLINE T function(T n, S i) { return (lane_const(n, i) + lane_const(n, 0.5)) / n - lane_const(n, 0.5); }
LANE_GENERIC(probe_offset, PROBE_OFFSET)
#undef PROBE_OFFSET
#define probe_offset(n, i) lane_generic(probe_offset, n)(n, i)

/* One texel of texture `texture` with its material's filter and wrap;
 * duv = du/dx dv/dx du/dy dv/dy (pixels), used by the mip filters. */
static Texel sample_texture(const Textures *tx, int texture, int filter, int wrap,
                            double u, double v, const double duv[4], double lod_bias);

#endif
