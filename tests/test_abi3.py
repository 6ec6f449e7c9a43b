"""One compiled artifact serves CPython 3.11 to 3.13 (Blender 4.2 LTS to 5.3).

scripts/setup.sh builds the kernels once, as a cp311-abi3 wheel, and installs
that same wheel into .venv (3.11) and .venv313 (3.13). Here both interpreters
render the demo scene and must agree bit for bit.
"""
import hashlib
import pathlib
import subprocess
import sys

import numpy as np

import tessera
from tessera.demo import demo_scene, demo_settings

REPO = pathlib.Path(__file__).resolve().parents[1]
PY313 = REPO / ".venv313" / "bin" / "python"

SNIPPET = """
import hashlib, sys, tessera
from tessera.demo import demo_scene, demo_settings
frame = tessera.render(demo_scene(96, 64), demo_settings(96, 64, threads=1))
print(sys.version_info[:2], tessera._kernels.__file__, hashlib.sha256(frame.color.tobytes()).hexdigest())
"""


def test_wheel_is_tagged_abi3():
    wheels = sorted((REPO / "dist").glob("tessera-*.whl"))
    assert wheels, "no wheel in dist/: run scripts/setup.sh"
    assert all("-cp311-abi3-" in w.name for w in wheels), [w.name for w in wheels]
    assert tessera._kernels.__file__.endswith("_kernels.abi3.so")


def test_the_same_binary_renders_identically_under_python_3_13():
    assert PY313.exists(), f"{PY313} missing: scripts/setup.sh installs the wheel into it when Python 3.13 exists"
    out = subprocess.run([str(PY313), "-c", SNIPPET], capture_output=True, text=True, cwd="/", timeout=120)
    assert out.returncode == 0, out.stderr
    version, path, digest = out.stdout.strip().rsplit(" ", 2)
    assert version == "(3, 13)" and path.endswith("_kernels.abi3.so")
    here = tessera.render(demo_scene(96, 64), demo_settings(96, 64, threads=1))
    assert sys.version_info[:2] != (3, 13)
    assert digest == hashlib.sha256(here.color.tobytes()).hexdigest()
    # and the two binaries are one file, byte for byte
    same = hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()
    assert same == hashlib.sha256(pathlib.Path(tessera._kernels.__file__).read_bytes()).hexdigest()
    assert np.isfinite(here.color).all()
