/* FXAA (post.c). */
#ifndef TESSERA_POST_H
#define TESSERA_POST_H

#include <stdint.h>

/* FXAA 3.11 of rows [y0, y1) of an sRGB-encoded RGBA image; changed[p] = 1 where it wrote. */
static void fxaa_rows(const float *in, float *out, uint8_t *changed, int w, int h, int y0, int y1);

#endif
