/* The x86-64 baseline build of the stages in build.c (builds.h): each 8-lane
 * operation in two SSE2 halves, libm's exact fmaf for the lanes' fused
 * multiply-adds. */
#define TESSERA_BUILD baseline
#define BUILD_NAME(name) name##_baseline
#define BUILD_RASTER
#define BUILD_FMA
#define BUILD_LIGHTING
/* raster_lanes.h's conversions, broadcasts and select in GCC's generic vectors */
#define LANES_TO_F64(q) __builtin_convertvector((q), f64x4)
#define LANES_SPLAT_I32(x) splat_i32(x)
#define LANES_SPLAT_U32(x) splat_u32(x)
#define LANES_SELECT(m, a, b) (((a) & (m)) | ((b) & ~(m)))
#include "build.c"
