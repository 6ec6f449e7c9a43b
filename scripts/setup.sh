#!/usr/bin/env bash
# Sets Tessera up on a fresh machine:
#   .venv     Python 3.13 + Blender 5.3 as a module (bpy) + the pinned tools: the main environment
#   .venv311  Python 3.11 + Blender 4.2 LTS: the LTS smoke tests, and the proof that one binary serves both
# Both run the checkout: tessera (core/, its C kernels compiled into core/) and the measuring
# tools (tools/, with the add-on of addon/) are installed editable, so an edit is tested as
# it is; the tests refuse kernels older than their sources. The Blender extension bundles
# the kernels as a stable-ABI (cp311-abi3) wheel, built into dist/ here. The kernels are
# compiled once (setup.py keeps the binary in .kernel-cache/ by the sources' digest), while
# the packages install: the wheel compiles them, both editable installs copy that binary.
# Each step's seconds are printed.
set -euo pipefail
cd "$(dirname "$0")/.."
START=$SECONDS
STEP=$SECONDS
step() { echo "setup: $1: $((SECONDS - STEP)) s"; STEP=$SECONDS; }

PIP=(-m pip install -q --disable-pip-version-check)
# The environments' packages by uv (pinned in requirements/build.txt): bpy's wheels are large,
# and uv fetches and unpacks them in parallel (here 12 s where pip took 200).
UV=(.venv/bin/uv pip install -q)

# The first interpreter of the wanted version among the usual places
# (pyenv shims of inactive versions exist but do not run, so each is tried).
find_python() {
    local version="$1"; shift
    for candidate in "$@" "$HOME"/.pyenv/versions/"$version".*/bin/python3 "python$version" python3; do
        if [ -n "$candidate" ] && "$candidate" -c "import sys; sys.exit(sys.version_info[:2] != tuple(map(int, '$version'.split('.'))))" 2>/dev/null; then
            command -v "$candidate"
            return 0
        fi
    done
    echo "setup: no Python $version found (set TESSERA_PYTHON${version/./})" >&2
    return 1
}
PY313="$(find_python 3.13 "${TESSERA_PYTHON313:-}")"
PY311="$(find_python 3.11 "${TESSERA_PYTHON311:-}")"
if ! command -v cc >/dev/null 2>&1; then
    echo "setup: a C compiler is needed (apt-get install build-essential)" >&2
    exit 1
fi
# Workbench and Eevee render headless through Mesa's EGL.
MESA=(libegl-mesa0 libgl1-mesa-dri libegl1 libgl1 libxi6 libxxf86vm1 libxfixes3 libxrender1 libxkbcommon0 libsm6)
if ! dpkg -s "${MESA[@]}" >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${MESA[@]}" >/dev/null
    else
        echo "setup: please install ${MESA[*]} (Debian packages) for headless Blender" >&2
    fi
fi
step "system packages"

[ -x .venv/bin/python ] || "$PY313" -m venv .venv
[ -x .venv311/bin/python ] || "$PY311" -m venv .venv311
.venv/bin/python "${PIP[@]}" -r requirements/build.txt
step "the build tools (setuptools, wheel, uv)"
# The kernels compile (the wheel) while the environments' packages install: the two
# overlap, the compile on a core of its own.
rm -rf dist/tessera-*.whl build
COMPILE_LOG="$(mktemp)"
trap 'rm -f "$COMPILE_LOG" "$COMPILE_LOG.seconds"' EXIT
( started=$SECONDS
  .venv/bin/python -m pip wheel -q --disable-pip-version-check --no-deps --no-build-isolation -w dist . \
      >"$COMPILE_LOG" 2>&1
  echo $((SECONDS - started)) >"$COMPILE_LOG.seconds" ) &
COMPILING=$!
"${UV[@]}" --python .venv/bin/python -r requirements/blender.txt
step ".venv: Python packages (bpy 5.3 and the tools)"
"${UV[@]}" --python .venv311/bin/python -r requirements/build.txt -r requirements/lts.txt
step ".venv311: Python packages (bpy 4.2)"
if ! wait "$COMPILING" || [ ! -s "$COMPILE_LOG.seconds" ]; then
    cat "$COMPILE_LOG" >&2
    echo "setup: the kernels did not compile (above)" >&2
    exit 1
fi
step "waiting for the kernels (their compile and the abi3 wheel: $(cat "$COMPILE_LOG.seconds") s, alongside)"
for venv in .venv .venv311; do
    "$venv/bin/python" "${PIP[@]}" --no-deps --no-build-isolation -e . -e tools
done
step "editable installs (the kernels reused)"
echo "setup: installed the checkout (core/ as tessera, tools/ as tessera_tools) editable into .venv" \
     "(Python 3.13, bpy 5.3) and .venv311 (Python 3.11, bpy 4.2 LTS); $(ls dist/tessera-*-cp311-abi3-*.whl) built; $((SECONDS - START)) s in all"
