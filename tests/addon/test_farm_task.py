"""The farm's rules one by one, with real processes and files (tessera_farm.task,
job, progress): which frames count as done, which files are temporaries, an
earlier attempt's render child stopped, a render child that stops itself when its
parent dies, the chunks, the progress line, and the SLURM job script."""
import io
import json
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from child_runs import REPO

from tessera import post
from tessera_farm import child as farm_child, job as farm, task as farm_task
from tessera_farm.progress import Progress


def job(tmp_path, samples=True, ext=".exr"):
    return {"id": "0123456789abcdef", "output": str(tmp_path / f"f_####{ext}"), "samples": samples,
            "frames": [1, 2, 3]}


def write_frame(tmp_path, n):
    frame = post_frame()
    stem = tmp_path / f"f_{n:04d}"
    post.write_image(f"{stem}.exr", frame, passes=True, bits=32)
    np.savez(f"{stem}.npz", color=frame.color)
    (tmp_path / f"f_{n:04d}.json").write_text("{}")


def post_frame():
    from tessera import render   # noqa: PLC0415
    from tessera.demo import demo_scene, demo_settings   # noqa: PLC0415
    return render(demo_scene(16, 12), demo_settings(16, 12, passes=("depth",)))


def test_a_frame_is_done_only_when_every_file_reads_back(tmp_path):
    j = job(tmp_path)
    write_frame(tmp_path, 1)
    assert farm_task.frame_done(j, 1) and not farm_task.frame_done(j, 2)
    (tmp_path / "f_0001.json").write_text("{")                      # cut short
    assert not farm_task.frame_done(j, 1)
    write_frame(tmp_path, 1)
    (tmp_path / "f_0001.npz").write_bytes(b"PK\x03\x04 not a zip")  # a broken .npz
    assert not farm_task.frame_done(j, 1)
    write_frame(tmp_path, 1)
    (tmp_path / "f_0001.exr").write_bytes((tmp_path / "f_0001.exr").read_bytes()[:20])
    assert not farm_task.frame_done(j, 1)
    images = job(tmp_path, samples=False, ext=".png")
    post.write_image(str(tmp_path / "f_0003.png"), post_frame())
    (tmp_path / "f_0002.png").write_bytes(b"\x89PNG")
    assert farm_task.frame_done(images, 3) and not farm_task.frame_done(images, 2)


def test_temporaries_are_the_post_writers_hidden_names_of_the_frame_only(tmp_path):
    j = job(tmp_path)
    mine = [tmp_path / ".f_0002.exr.tessera-0a1b2c3d.exr", tmp_path / ".f_0002.json.tessera-99999999.json"]
    others = [tmp_path / ".f_0003.exr.tessera-0a1b2c3d.exr", tmp_path / "f_0002.exr"]
    for p in mine + others:
        p.write_bytes(b"")
    assert sorted(farm_task.temporaries(j, 2)) == sorted(map(str, mine))
    real = post._reserve_temp(str(tmp_path / "f_0001.npz"), ".npz")        # the name the writer picks
    assert farm_task.temporaries(j, 1) == [real]


def fake_render_child(output):
    """A process whose command line is a render child's of ``output`` (it only sleeps)."""
    return subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)", "-m",
                             "tessera_farm.render_server", "x.blend", "-o", output])


def test_an_earlier_attempts_child_still_rendering_here_is_stopped_first(tmp_path):
    j = job(tmp_path)
    attempts = tmp_path / ".tessera-job" / j["id"] / "attempts"
    attempts.mkdir(parents=True)
    running, other = fake_render_child(j["output"]), fake_render_child(str(tmp_path / "other_####.exr"))
    try:
        for name, pid in (("a", running.pid), ("b", other.pid)):
            (attempts / f"000001-000003.{name}.json").write_text(json.dumps(
                {"chunk": [1, 3], "host": socket.gethostname(), "child": pid, "start": time.time()}))
        assert farm_task.stop_earlier_attempts(j, (1, 3)) == [running.pid]
        assert running.wait(timeout=30) is not None
        assert other.poll() is None                                     # not this job's render: left alone
        assert farm_task.stop_earlier_attempts(j, (4, 6)) == []
    finally:
        for p in (running, other):
            p.kill()
            p.wait()


CHILD = r'''
import os, sys, time
sys.path.insert(0, sys.argv[1])
from tessera_farm.child import stop_with_parent
stop_with_parent(poll=0.05)
print(os.getpid(), flush=True)
try:
    while True:
        time.sleep(0.01)
except KeyboardInterrupt:
    open(sys.argv[2], "w").write("stopped cleanly")
'''


def test_a_render_child_stops_itself_cleanly_when_its_parent_dies(tmp_path):
    marker = tmp_path / "marker"
    # the parent starts the child and dies at once; the child must notice and run its clean-up
    parent = subprocess.run([sys.executable, "-c", "import subprocess, sys; p = subprocess.Popen(sys.argv[1:], "
                             "stdout=subprocess.PIPE); print(p.stdout.readline().decode().strip())",
                             sys.executable, "-c", CHILD, str(REPO / "tools"), str(marker)],
                            capture_output=True, text=True, timeout=60)
    child = int(parent.stdout.strip())
    deadline = time.monotonic() + 10
    while not marker.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert marker.read_text() == "stopped cleanly"
    assert not farm_child.alive(child)


def test_chunks_are_runs_of_consecutive_frames():
    assert farm.plan_chunks([1, 2, 3, 4, 5, 7, 8, 20], 3) == [(1, 3), (4, 5), (7, 8), (20, 20)]
    assert farm.plan_chunks(range(1, 11), 4) == [(1, 4), (5, 8), (9, 10)]
    with pytest.raises(ValueError, match="at least 1"):
        farm.plan_chunks([1], 0)


def test_the_progress_line_has_the_count_rate_and_eta():
    out = io.StringIO()
    p = Progress(24, 4, stream=out)
    p.t0 -= 10.0                     # ten seconds in
    p.update(9)                      # five frames rendered: 0.5 frames/s, 15 left: 30 s
    p.note("chunk 1-3 failed")
    p.close()
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("[####") and "4/24 frames" in lines[0]
    assert "9/24 frames  0.50 frames/s  ETA 0:30" in lines[1] and lines[2] == "chunk 1-3 failed"


def test_the_slurm_job_script_asks_for_the_cpus_and_runs_one_thread(tmp_path):
    blend = tmp_path / "a.blend"
    blend.write_bytes(b"BLENDER")
    done = subprocess.run([sys.executable, "-m", "tessera_farm", str(blend), "--frames", "1-100", "-o",
                           str(tmp_path / "out" / "f_####.png"), "--slurm-jobs", "8", "--slurm-cpus", "4",
                           "--slurm-memory", "6GiB", "--slurm-walltime", "02:00:00", "--slurm-queue", "cpu",
                           "--slurm-account", "vision", "--slurm-directive=--constraint=avx2",
                           "--slurm-prologue", "source /shared/venv/bin/activate", "--slurm-python", "python3",
                           "--slurm-print-script"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    for expected in ("#SBATCH -J tessera-worker", "#SBATCH -p cpu", "#SBATCH -A vision", "#SBATCH --cpus-per-task=4",
                     "#SBATCH --mem=6G", "#SBATCH -t 02:00:00", "#SBATCH --constraint=avx2",
                     "source /shared/venv/bin/activate"):
        assert expected in lines, (expected, lines)
    worker = next(line for line in lines if "distributed.cli.dask_worker" in line)
    assert worker.startswith("python3 -m distributed.cli.dask_worker tcp://") and "--nthreads 1" in worker
    assert not (tmp_path / "out").exists()                           # printing the script renders nothing
