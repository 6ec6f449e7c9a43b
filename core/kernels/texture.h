/* Texture sampling (texture.c): what shading uses. */
#ifndef TESSERA_TEXTURE_H
#define TESSERA_TEXTURE_H

#include <stdint.h>
#include "kernel_frame.h"

typedef struct { float r, g, b, a; } Texel;

/* One texel of texture `texture` with its material's filter and wrap;
 * duv = du/dx dv/dx du/dy dv/dy (pixels), used by the mip filters. */
static Texel sample_texture(const Textures *tx, int texture, int filter, int wrap,
                            double u, double v, const double duv[4], double lod_bias);

#endif
