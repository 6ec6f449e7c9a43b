#!/usr/bin/env bash
# Sets Tessera up on a fresh machine: a Python 3.11 virtual environment in
# .venv with the pinned dependencies, and the C kernels built once as a
# stable-ABI (abi3) wheel in dist/. When Python 3.13 is present (Blender 5.3's
# Python), the same wheel is also installed into .venv313 so the tests can show
# that one binary serves both.
set -euo pipefail
cd "$(dirname "$0")/.."

PY311="${TESSERA_PYTHON:-$(command -v python3.11 || command -v python3)}"
PY313="${TESSERA_PYTHON313:-/root/.pyenv/versions/3.13.0/bin/python3}"

if ! command -v cc >/dev/null 2>&1; then
    echo "setup: a C compiler is needed (apt-get install build-essential)" >&2
    exit 1
fi

if [ ! -x .venv/bin/python ]; then
    "$PY311" -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check -r requirements/build.txt -r requirements/test.txt

rm -rf dist build
.venv/bin/python -m pip wheel -q --disable-pip-version-check --no-deps --no-build-isolation -w dist .
WHEEL="$(ls dist/tessera-*-abi3-*.whl)"
.venv/bin/python -m pip install -q --disable-pip-version-check --force-reinstall --no-deps "$WHEEL"

if [ -x "$PY313" ]; then
    if [ ! -x .venv313/bin/python ]; then
        "$PY313" -m venv .venv313
    fi
    .venv313/bin/python -m pip install -q --disable-pip-version-check -r requirements/core.txt
    .venv313/bin/python -m pip install -q --disable-pip-version-check --force-reinstall --no-deps "$WHEEL"
fi
echo "setup: installed $(basename "$WHEEL") into .venv${PY313:+ (and .venv313 when Python 3.13 is present)}"
