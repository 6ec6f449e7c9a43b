#!/usr/bin/env bash
# Builds the Blender extension zip into dist/ with Blender's own builder (the
# blender_ext.py shipped in the bpy wheel), after putting the wheels the
# manifest lists into wheels/: the tessera abi3 wheel (built by setup.sh) and
# xatlas for Python 3.11 and 3.13. Then runs the builder's validate.
#   usage: scripts/build_extension.sh [PYTHON_WITH_BPY]   (default .venv/bin/python)
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${1:-.venv/bin/python}"
XATLAS=0.0.11

mkdir -p wheels dist
rm -f wheels/tessera-*.whl dist/tessera-*.whl
"$PY" -m pip wheel -q --disable-pip-version-check --no-deps --no-build-isolation -w dist .
cp dist/tessera-*-cp311-abi3-*.whl wheels/
for version in 3.11 3.13; do
    "$PY" -m pip download -q --disable-pip-version-check --only-binary=:all: --no-deps \
        --python-version "$version" --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
        -d wheels "xatlas==$XATLAS"
done
# Found beside bpy without importing it (starting Blender prints to stdout).
BUILDER="$("$PY" -c "import glob, importlib.util, os; d = os.path.dirname(importlib.util.find_spec('bpy').origin); print(glob.glob(os.path.join(d, '*', 'scripts', 'addons_core', 'bl_pkg', 'cli', 'blender_ext.py'))[0])")"
rm -f dist/tessera-*.zip
"$PY" "$BUILDER" build --source-dir . --output-dir dist
ZIP="$(ls dist/tessera-*.zip)"
"$PY" "$BUILDER" validate "$ZIP"
echo "built $ZIP"
