"""One compiled artifact serves CPython 3.11 to 3.13 (Blender 4.2 LTS to 5.3).

The kernels are built with the stable ABI (Py_LIMITED_API 3.11, tag cp311-abi3):
the extension bundles them as a cp311-abi3 wheel (dist/), and scripts/setup.sh
installs the checkout editable into .venv (Python 3.13, Blender 5.3) and .venv311
(Python 3.11, Blender 4.2 LTS), whose kernels are one binary in core/. Here both
interpreters load that binary and render the demo scene, and must agree.
"""
import hashlib
import pathlib
import subprocess
import sys

import numpy as np

import tessera
from tessera.demo import demo_scene, demo_settings

REPO = pathlib.Path(__file__).resolve().parents[1]
# the interpreter of the other environment than the one running the tests
OTHER = REPO / (".venv311" if sys.version_info[:2] >= (3, 13) else ".venv") / "bin" / "python"

SNIPPET = """
import sys, numpy as np, tessera
from tessera.demo import demo_scene, demo_settings
frame = tessera.render(demo_scene(96, 64), demo_settings(96, 64, threads=1))
np.save(sys.argv[1], frame.color)
print(f"{sys.version_info[0]}.{sys.version_info[1]}|{tessera._kernels.__file__}")
"""


def test_wheel_is_tagged_abi3():
    wheels = sorted((REPO / "dist").glob("tessera-*.whl"))
    assert wheels, "no wheel in dist/: run scripts/setup.sh"
    assert all("-cp311-abi3-" in w.name for w in wheels), [w.name for w in wheels]
    assert tessera._kernels.__file__.endswith("_kernels.abi3.so")


def test_the_same_binary_renders_the_same_under_python_3_11_and_3_13(tmp_path):
    assert OTHER.exists(), f"{OTHER} missing: run scripts/setup.sh"
    out = subprocess.run([str(OTHER), "-c", SNIPPET, str(tmp_path / "other.npy")],
                         capture_output=True, text=True, cwd="/", timeout=120)
    assert out.returncode == 0, out.stderr
    version, path = out.stdout.strip().splitlines()[-1].split("|")
    assert {version, f"{sys.version_info[0]}.{sys.version_info[1]}"} == {"3.11", "3.13"}
    # one binary: the same file of this checkout, byte for byte, loaded by both interpreters
    assert pathlib.Path(path).resolve() == REPO / "core" / "_kernels.abi3.so"
    digest = lambda p: hashlib.sha256(pathlib.Path(p).read_bytes()).hexdigest()  # noqa: E731
    assert digest(path) == digest(tessera._kernels.__file__)
    # and the same image (the two environments pin different NumPy versions,
    # whose setup arithmetic may differ in the last bit)
    here = tessera.render(demo_scene(96, 64), demo_settings(96, 64, threads=1)).color
    there = np.load(tmp_path / "other.npy")
    assert np.isfinite(here).all() and np.abs(here - there).max() <= 1e-5
