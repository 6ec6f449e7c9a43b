/* Texture sampling for eight lanes (texture_lanes.c): nearest, bilinear,
 * trilinear and anisotropic as texture.c defines them, in float32, for lanes
 * that share one texture, filter and wrap. */
#ifndef TESSERA_TEXTURE_LANES_H
#define TESSERA_TEXTURE_LANES_H

#include "kernel_frame.h"
#include "lanes.h"

/* RGB of `texture` at (u, v) with screen derivatives duv (du/dx dv/dx du/dy
 * dv/dy) for lanes whose bit is set in `active`; black in the others. */
LANE_INLINE void sample_texture_lanes(const Textures *tx, int texture, int filter, int wrap, f8 u, f8 v,
                                      const f8 duv[4], float lod_bias, unsigned active, f8 rgb[3]);

#endif
