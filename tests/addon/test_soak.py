"""The soak test (bench/soak.py) in a fresh Blender process: a round of every
kind of file (textured, view layers and holdouts, TAA animation, unsupported
objects, stereo, NaN vertices, Ctrl-C, the sample files), three rounds, with
no crash, no unexpected failure and resident memory flat from round 2 to 3."""
import pathlib
import re
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_many_files_in_one_process_keep_memory_flat(extension_zip, tmp_path):
    out = subprocess.run([sys.executable, str(REPO / "bench" / "soak.py"), "--frames", "1",
                          "--zip", str(extension_zip), "--max-growth-mb", "32"],
                         capture_output=True, text=True, timeout=900, cwd=tmp_path)
    summary = [line for line in out.stdout.splitlines() if line.startswith("soak:")]
    assert out.returncode == 0, "\n".join(summary) + out.stdout[-3000:] + out.stderr[-2000:]
    assert "0 unexpected failures" in summary[0] and summary[-1] == "soak: PASS", summary
    assert re.search(r"(\d+) interrupted by Ctrl-C as planned", summary[0]).group(1) != "0"
