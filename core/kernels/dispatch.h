/* The one rule for choosing a stage's AVX2 build over its baseline build,
 * read by dispatch.c for every stage that has both (builds.h) once when the
 * module loads. */
#ifndef TESSERA_DISPATCH_H
#define TESSERA_DISPATCH_H

#include <stdlib.h>

/* The CPU has AVX2 (and FMA when `need_fma`), and TESSERA_SIMD=0 does not
 * force the baseline (the tests compare the two builds). */
static inline int avx2_build_allowed(int need_fma)
{
    const char *simd = getenv("TESSERA_SIMD");
    __builtin_cpu_init();
    return !(simd && simd[0] == '0') && __builtin_cpu_supports("avx2") && (!need_fma || __builtin_cpu_supports("fma"));
}

#endif
