"""Smoke test on Blender 4.2 LTS: the same extension zip's engine tests run
under .venv311 (Python 3.11, bpy 4.2), in a separate process since one
process can hold only one Blender. Every tests/addon/test_engine*.py runs
there: a test file named so states that its behaviour is the same on 4.2."""
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
LTS_PYTHON = REPO / ".venv311" / "bin" / "python"


@pytest.mark.slow
def test_engine_tests_pass_on_blender_4_2_lts():
    assert LTS_PYTHON.exists(), f"{LTS_PYTHON} missing: run scripts/setup.sh"
    version = subprocess.run([str(LTS_PYTHON), "-c", "import bpy; print('BPY', bpy.app.version_string)"],
                             capture_output=True, text=True, timeout=120)
    assert "BPY 4.2" in version.stdout, version.stdout + version.stderr
    files = sorted(str(p.relative_to(REPO)) for p in (REPO / "tests" / "addon").glob("test_engine*.py"))
    out = subprocess.run([str(LTS_PYTHON), "-m", "pytest", "-q", "-p", "no:cacheprovider", *files],
                         cwd=REPO, capture_output=True, text=True, timeout=1800)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    assert " passed" in out.stdout and " failed" not in out.stdout
