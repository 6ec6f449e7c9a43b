#!/usr/bin/env bash
# The kernels built with AddressSanitizer in a folder of their own (the checkout's build is left
# alone), then tests run on them: by default tests/test_kernel_bounds.py (every shading, lighting,
# AA and pass; three progressive renderers with their own scene copies interleaved from threads).
# ASan sees what the guard pages of tests/guarded_kernels.py cannot: over-reads inside the
# alignment slack, use after free, reads of memory freed by another renderer.
#   usage: scripts/asan_stress.sh [PYTEST_ARGS...]   (PYTHON=... to choose the interpreter)
# About three minutes to compile on two cores; the tests then run about three times slower.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-.venv/bin/python}"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
cp -r core "$WORK/tessera"
rm -f "$WORK"/tessera/_kernels*.so
INCLUDE="$("$PY" -c "import sysconfig; print(sysconfig.get_paths()['include'])")"
mapfile -t SOURCES < <("$PY" -c "import runpy; print(*runpy.run_path('scripts/kernel_sources.py')['translation_units'](), sep='\n')")
cc -shared -fPIC -O1 -g -fsanitize=address -fno-omit-frame-pointer -std=c11 -pthread -fno-math-errno \
   -fno-trapping-math -DPy_LIMITED_API=0x030B0000 -I"$INCLUDE" "${SOURCES[@]}" \
   -o "$WORK/tessera/_kernels.abi3.so" -lm
[ $# -gt 0 ] || set -- tests/test_kernel_bounds.py -k "not faults_one_byte"
# The harness's own test is left out by default: it faults on purpose, which ASan reports as an error.
PYTHONPATH="$WORK" LD_PRELOAD="$(cc -print-file-name=libasan.so)" \
ASAN_OPTIONS="detect_leaks=0:abort_on_error=1:allocator_may_return_null=1" \
    "$PY" -m pytest -q -p no:cacheprovider --noconftest "$@"
