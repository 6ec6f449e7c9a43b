/* The AVX2 build of the stages in build.c (builds.h): 8 int32 and 4 double
 * lanes an instruction for the rasterizer (no FMA there, so nothing can be
 * contracted), AVX2 + FMA for the lighting and the lanes. */
#define TESSERA_BUILD avx2
#define BUILD_NAME(name) name##_avx2
#define BUILD_RASTER __attribute__((target("avx2")))
#define BUILD_FMA __attribute__((target("avx2,fma")))
#define BUILD_LIGHTING __attribute__((target("avx2,fma"), optimize("fp-contract=fast", "no-trapping-math")))
#include <immintrin.h>
/* raster_lanes.h's conversions, broadcasts and select, one instruction each */
#define LANES_TO_F64(q) ((f64x4)_mm256_cvtepi32_pd((__m128i)(q)))
#define LANES_SPLAT_I32(x) ((i32x8)_mm256_set1_epi32(x))
#define LANES_SPLAT_U32(x) ((u32x8)_mm256_set1_epi32((int32_t)(x)))
#define LANES_SELECT(m, a, b) ((i32x8)_mm256_blendv_epi8((__m256i)(b), (__m256i)(a), (__m256i)(m)))
#include "build.c"
