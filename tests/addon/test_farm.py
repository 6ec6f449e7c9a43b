"""``tessera render FILE.blend --frames A-B`` over worker processes (tessera_farm):
local workers (a Dask LocalCluster), a real ``dask scheduler`` with two ``dask worker``
processes, one of them killed mid-job, and a client killed mid-job. Every frame is
bit-identical to a one-process render, nothing half-written stays, nothing is rendered
twice, and a re-run renders only what is missing."""
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import OpenImageIO as oiio
import pytest

from child_runs import REPO, exr_channels, tessera

import distributed  # noqa: E402 - scripts/setup.sh installs it in .venv (Blender 5.3)

TURNTABLE = REPO / "sample_blends" / "turntable.blend"
PASSES = "depth,normal,instance,vector,object_index"


def arrays(stem) -> dict:
    with np.load(f"{stem}.npz") as a:
        out = {f"npz:{k}": a[k] for k in a.files}
    out.update({f"exr:{k}": v for k, v in exr_channels(f"{stem}.exr").items()})
    return out


def pixels(path):
    buf = oiio.ImageBuf(str(path))
    assert not buf.has_error, buf.geterror()
    return buf.get_pixels(oiio.UINT8)


def job_folder(out) -> pathlib.Path:
    (job,) = (out / ".tessera-job").iterdir()
    return job


def attempt_records(out) -> list:
    folder = job_folder(out) / "attempts"
    return [json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))]


def leftovers(out) -> list:
    """Temporary files: hidden names beside the frames (tessera.post's .NAME.tessera-XXXX.EXT),
    and unfinished JSON writes in the job's folder."""
    return [p.name for p in out.iterdir() if p.name.startswith(".") and p.name != ".tessera-job"] + \
           [p.name for p in (out / ".tessera-job").rglob("*.part")]


def alive(pid) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def wait_until(condition, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    pytest.fail(f"timed out after {timeout} s waiting for {what}")


def test_a_range_on_two_local_workers_equals_one_process_renders_and_resumes(tmp_path):
    out = tmp_path / "farm"
    common = ["--passes", PASSES, "--width", 160, "--height", 120]
    done = tessera("render", TURNTABLE, "--frames", "1-6", "--chunk", 2, "--workers", 2, *common,
                   "-o", out / "f_####.exr", timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert "6 of 6 frames done (0 skipped, 6 rendered)" in done.stdout and "dashboard: http" in done.stdout
    assert "6/6 frames" in done.stdout and "frames/s" in done.stdout           # the progress line
    assert len({r["worker"] for r in attempt_records(out)}) == 2               # both workers took chunks
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([".tessera-job"] + [f"f_{n:04d}.{ext}" for n in range(1, 7) for ext in ("exr", "json", "npz")])
    moved = []
    for n in (1, 4, 6):                                            # the same frames from one process each
        local = tmp_path / f"local{n}"
        one = tessera("render", TURNTABLE, "--frames", f"{n}-{n}", *common, "-o", local / "f_####.exr")
        assert one.returncode == 0, one.stderr[-2000:]
        ours, ref = arrays(out / f"f_{n:04d}"), arrays(local / f"f_{n:04d}")
        assert ours.keys() == ref.keys()
        for name in ref:
            assert ours[name].tobytes() == ref[name].tobytes(), (n, name)
        moved.append(np.abs(ours["npz:vector"]).max())
    assert min(moved) > 0.5                                          # the camera moves in every frame
    manifest = json.loads((job_folder(out) / "manifest.json").read_text())
    assert manifest["frames"] == list(range(1, 7)) and len(manifest["blend_sha256"]) == 64
    assert manifest["tessera"] and "--passes" in manifest["render_args"]
    report = json.loads((job_folder(out) / "report.json").read_text())
    assert report["renders_per_frame"] == {str(n): 1 for n in range(1, 7)}
    assert report["median_seconds"]["core render"] > 0 and report["median_seconds"]["process startup"] > 0
    assert not leftovers(out)

    again = tessera("render", TURNTABLE, "--frames", "1-6", "--chunk", 2, "--workers", 2, *common,
                    "-o", out / "f_####.exr", timeout=600)
    assert again.returncode == 0 and "6 already done" in again.stdout and "(6 skipped, 0 rendered)" in again.stdout
    (out / "f_0005.npz").unlink()                                    # as a killed render would leave it
    stale = out / ".f_0005.npz.tessera-deadbeef.npz"                 # ... with its temporary file
    stale.write_bytes(b"PK")
    (out / "f_0003.json").write_text("{")                            # half a sidecar
    third = tessera("render", TURNTABLE, "--frames", "1-6", "--chunk", 2, "--workers", 2, *common,
                    "-o", out / "f_####.exr", timeout=600)
    assert third.returncode == 0, third.stdout[-3000:] + third.stderr[-3000:]
    assert "(4 skipped, 2 rendered)" in third.stdout
    assert json.loads((out / "f_0003.json").read_text())["width"] == 160 and (out / "f_0005.npz").exists()
    assert not stale.exists() and not leftovers(out)
    assert any(str(stale) in r["removed_temporaries"] for r in attempt_records(out))


def test_frames_of_other_settings_are_refused_and_overwrite_renders_them_again(tmp_path):
    out, small = tmp_path / "farm", ["--width", 160, "--height", 120]
    first = tessera("render", TURNTABLE, "--frames", "1-4", *small, "-o", out / "f_####.png")
    assert first.returncode == 0, first.stdout[-2000:] + first.stderr[-2000:]
    before = {n: (out / f"f_{n:04d}.png").stat().st_mtime_ns for n in range(1, 5)}
    wider = tessera("render", TURNTABLE, "--frames", "1-6", "--width", 200, "--height", 120, "-o", out / "f_####.png")
    assert wider.returncode == 2 and "4 of these frames (first: 1) were rendered with other settings" in wider.stderr
    assert "--width 160 --height 120 instead of --width 200 --height 120" in wider.stderr and "--overwrite" in wider.stderr
    assert {n: (out / f"f_{n:04d}.png").stat().st_mtime_ns for n in range(1, 5)} == before   # nothing touched
    more = tessera("render", TURNTABLE, "--frames", "3-6", *small, "-o", out / "f_####.png")   # the same settings
    assert more.returncode == 0 and "(2 skipped, 2 rendered)" in more.stdout, more.stdout[-2000:]
    again = tessera("render", TURNTABLE, "--frames", "1-6", "--width", 200, "--height", 120, "--overwrite",
                    "-o", out / "f_####.png")
    assert again.returncode == 0 and "(0 skipped, 6 rendered)" in again.stdout, again.stdout[-2000:]
    assert {pixels(out / f"f_{n:04d}.png").shape for n in range(1, 7)} == {(120, 200, 4)}
    resumed = tessera("render", TURNTABLE, "--frames", "1-6", "--width", 200, "--height", 120, "-o", out / "f_####.png")
    assert resumed.returncode == 0 and "(6 skipped, 0 rendered)" in resumed.stdout
    assert not leftovers(out)


def dask(*argv, log, env=None):
    """``dask scheduler`` / ``dask worker`` as a process of its own (a session of its own, so the
    test can end what it leaves)."""
    return subprocess.Popen([str(pathlib.Path(sys.executable).parent / "dask"), *map(str, argv)], stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True, env=env)


def end(processes):
    for p in processes:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait(timeout=30)


def test_a_worker_killed_mid_job_loses_nothing_and_renders_nothing_twice(tmp_path):
    out, ref, log = tmp_path / "farm", tmp_path / "one", open(tmp_path / "cluster.log", "wb")
    sched_file = tmp_path / "scheduler.json"
    # one chunk at a time per worker, the rest on the scheduler (tessera_farm.clusters.DASK_CONFIG)
    env = dict(os.environ, DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION="1.0")
    cluster = [dask("scheduler", "--host", "127.0.0.1", "--port", 0, "--dashboard-address", "127.0.0.1:0",
                    "--scheduler-file", sched_file, log=log, env=env)]
    try:
        wait_until(sched_file.exists, 120, "the scheduler")
        for name in ("w1", "w2"):
            cluster.append(dask("worker", "--scheduler-file", sched_file, "--nthreads", 1, "--no-nanny",
                                "--name", name, log=log))
        with distributed.Client(scheduler_file=str(sched_file), timeout="60s") as c:
            c.wait_for_workers(2, timeout=120)
            address = c.scheduler.address
        argv = [sys.executable, "-m", "tessera", "render", TURNTABLE, "--frames", "1-24", "--chunk", 3,
                "--passes", PASSES, "--aa-samples", 4, "--scheduler", address, "-o", out / "f_####.exr"]
        client_log = open(tmp_path / "client.log", "w+")
        client = subprocess.Popen(list(map(str, argv)), cwd=REPO, stdout=client_log, stderr=subprocess.STDOUT)

        def w1_rendering():   # an attempt of w1's whose render child runs, once a frame is done
            if not (out / "f_0001.json").exists() and not (out / "f_0004.json").exists():
                return None
            return next((r for r in attempt_records(out) if r["worker"] == "w1" and "end" not in r
                         and r["child"] and alive(r["child"])), None)

        killed = wait_until(w1_rendering, 300, "w1 rendering a chunk")
        os.kill(cluster[1].pid, signal.SIGKILL)
        client.wait(timeout=600)
        client_log.seek(0)
        text = client_log.read()
        assert client.returncode == 0, text[-4000:]
        wait_until(lambda: not alive(killed["child"]), 30, "the killed worker's render child to stop")
    finally:
        end(cluster)
    assert "24 of 24 frames done (0 skipped, 24 rendered)" in text and "dashboard: http" in text
    report = json.loads((job_folder(out) / "report.json").read_text())
    chunk = "{}-{}".format(*killed["chunk"])
    assert chunk in report["retried_chunks"], report                          # the report shows the retry
    assert report["attempts"][chunk] == 2 and not report["failed"] and not report["missing"]
    assert report["renders_per_frame"] == {str(n): 1 for n in range(1, 25)}   # nothing rendered twice
    retry = [r for r in attempt_records(out) if r["chunk"] == killed["chunk"] and r["worker"] == "w2"]
    assert len(retry) == 1 and "end" in retry[0]
    assert not leftovers(out)

    one = tessera("render", TURNTABLE, "--frames", "1-24", "--workers", 1, "--chunk", 24, "--passes", PASSES,
                  "--aa-samples", 4, "-o", ref / "f_####.exr", timeout=600)
    assert one.returncode == 0, one.stdout[-2000:] + one.stderr[-2000:]
    assert len({r["pid"] for r in attempt_records(ref)}) == 1                # one process rendered them all
    for n in range(1, 25):
        ours, theirs = arrays(out / f"f_{n:04d}"), arrays(ref / f"f_{n:04d}")
        assert ours.keys() == theirs.keys() and np.isfinite(ours["npz:color"]).all()
        for name in theirs:
            assert ours[name].tobytes() == theirs[name].tobytes(), (n, name)


def test_a_client_killed_mid_job_stops_its_work_and_the_rerun_renders_only_the_missing_frames(tmp_path):
    out = tmp_path / "farm"
    look = ["--aa-samples", 16, "--width", 480, "--height", 360]
    argv = [sys.executable, "-m", "tessera_farm", TURNTABLE, "--frames", "1-24", "--chunk", 2, "--workers", 2,
            *look, "-o", out / "f_####.png"]
    with open(tmp_path / "first.log", "w") as log:
        client = subprocess.Popen(list(map(str, argv)), cwd=REPO, stdout=log, stderr=subprocess.STDOUT,
                                  start_new_session=True)
        try:
            wait_until(lambda: len(list(out.glob("f_*.png"))) >= 4, 300, "four frames")
            os.kill(client.pid, signal.SIGKILL)
            client.wait(timeout=30)

            def all_gone():   # the local workers and their render children
                try:
                    os.killpg(client.pid, 0)
                    return False
                except ProcessLookupError:
                    return True

            wait_until(all_gone, 60, "the workers and render children to stop")
        finally:
            try:
                os.killpg(client.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    done_at_kill = sorted(int(p.stem[2:]) for p in out.glob("f_*.png"))
    assert 4 <= len(done_at_kill) < 24 and not leftovers(out)

    again = subprocess.run(list(map(str, argv)), cwd=REPO, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    missing = sorted(set(range(1, 25)) - set(done_at_kill))
    assert f"({len(done_at_kill)} skipped, {len(missing)} rendered)" in again.stdout
    reports = sorted(job_folder(out).glob("report.json"))
    report = json.loads(reports[0].read_text())
    assert report["renders_per_frame"] == {str(n): 1 for n in missing}        # only the missing frames
    assert not leftovers(out)
    one = tessera("render", TURNTABLE, "--frames", "22-24", "--workers", 1, *look, "-o", tmp_path / "one" / "f_####.png")
    assert one.returncode == 0, one.stderr[-2000:]
    for n in range(1, 25):
        image = pixels(out / f"f_{n:04d}.png")
        assert image.shape == (360, 480, 4) and image[..., :3].std() > 10
        if n >= 22:
            assert image.tobytes() == pixels(tmp_path / "one" / f"f_{n:04d}.png").tobytes(), n


def render_children(output) -> list:
    """Live render children of the job writing ``output`` (their command line names it)."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            argv = pathlib.Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"tessera_farm.render_server" in argv and str(output).encode() in argv and alive(int(pid)):
            found.append(int(pid))
    return found


def interrupted_job(tmp_path, workers, interrupt, **popen):
    """A 48-frame job, ``interrupt(command)`` once three frames are written and a render child is
    at work: (its exit code, seconds from the interrupt to the exit, its output, the output folder)."""
    out = tmp_path / "farm"
    argv = [sys.executable, "-m", "tessera", "render", TURNTABLE, "--frames", "1-48", "--workers", workers,
            "--aa-samples", 16, "--width", 960, "--height", 720, "-o", out / "f_####.png"]
    with open(tmp_path / "log", "w+") as log:
        command = subprocess.Popen(list(map(str, argv)), cwd=REPO, stdout=log, stderr=subprocess.STDOUT, **popen)
        try:
            wait_until(lambda: len(list(out.glob("f_*.png"))) >= 3, 300, "three frames")
            wait_until(lambda: render_children(out / "f_####.png"), 60, "a render child at work")
            started = time.monotonic()
            interrupt(command)
            code = command.wait(timeout=60)
            seconds = time.monotonic() - started
        finally:
            command.kill()
        log.seek(0)
        return code, seconds, log.read(), out


@pytest.mark.parametrize("workers", [1, 2])
def test_a_kill_of_the_command_stops_its_renders_at_once_and_leaves_nothing(tmp_path, workers):
    # the command itself: it is the farm (exec)
    code, seconds, text, out = interrupted_job(tmp_path, workers, lambda c: os.kill(c.pid, signal.SIGTERM))
    assert code == 130 and seconds < 10, text[-3000:]       # the renders stop at once, not after a grace
    assert "interrupted" in text and "Traceback" not in text, text[-3000:]
    wait_until(lambda: not render_children(out / "f_####.png"), 30, "the render children to stop")
    assert not leftovers(out)
    report = json.loads((job_folder(out) / "report.json").read_text())
    assert report["interrupted"] and report["missing"] and 3 <= report["done"] < 48


def test_bad_farm_options_are_clear_errors(tmp_path):
    for argv, message in ((["--workers", 2, "--scheduler", "tcp://127.0.0.1:1"], "not both"),
                          (["--width", 0], "--width 0: below Blender's minimum of 4 pixels a side"),
                          (["--aa", "MSAA", "--aa-samples", 3], "aa_samples 3 must be one of (1, 2, 4, 8, 16) for MSAA"),
                          (["--report-file", tmp_path / "r.jsonl"], "frames.jsonl"),
                          (["--workers", 0], "at least 1"), (["--chunk", 0], "at least 1"),
                          (["--scheduler", "127.0.0.1:8786"], "expected an address like tcp://"),
                          (["--passes-only"], "name the passes too"), (["--passes", "depht"], "depht")):
        done = tessera("render", TURNTABLE, "--frames", "1-3", *argv, "-o", tmp_path / "f_####.exr")
        assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr, done.stderr
    done = tessera("render", TURNTABLE, "--frames", "1-3", "-o", tmp_path / "f_####.bmp")
    assert done.returncode == 2 and "unsupported extension '.bmp'" in done.stderr
    done = tessera("render", TURNTABLE, "--frames", "1-3", "--scheduler", "tcp://127.0.0.1:9", "-o",
                   tmp_path / "f_####.png", timeout=120,
                   env=dict(os.environ, DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="3s"))
    assert done.returncode == 1 and "cannot reach the cluster" in done.stderr and "Traceback" not in done.stderr
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "text.blend").write_text("not a blend")
    done = tessera("render", tmp_path / "text.blend", "--frames", "1-3", "-o", tmp_path / "out" / "f_####.png")
    assert done.returncode == 2 and "not a .blend file" in done.stderr
    # a setting only Blender's side refuses ends the job at its first chunk: one render child, one attempt
    done = tessera("render", TURNTABLE, "--frames", "1-12", "--aa", "TAA", "--aa-samples", 300,
                   "-o", tmp_path / "out" / "f_####.png")
    assert done.returncode == 1 and "the job ends" in done.stdout and "TAA takes 1 ... 256" in done.stdout
    assert "Traceback" not in done.stdout + done.stderr
    assert len(attempt_records(tmp_path / "out")) == 1 and not list((tmp_path / "out").glob("f_*"))


@pytest.mark.parametrize("workers", [1, 2])
def test_a_second_ctrl_c_is_ignored_and_the_report_counts_the_frames_on_disk(tmp_path, workers):
    def ctrl_c_twice(command):
        os.killpg(command.pid, signal.SIGINT)
        time.sleep(0.3)
        os.killpg(command.pid, signal.SIGINT)       # while the renders stop: ignored

    # a session of its own: the signals go to its process group, as a terminal sends them
    code, _, text, out = interrupted_job(tmp_path, workers, ctrl_c_twice, start_new_session=True)
    assert code == 130, text[-3000:]                # not killed by the signal (-2)
    assert "interrupted" in text and "Traceback" not in text, text[-3000:]
    assert not render_children(out / "f_####.png") and not leftovers(out)
    report = json.loads((job_folder(out) / "report.json").read_text())
    on_disk = sorted(int(p.stem[2:]) for p in out.glob("f_*.png"))
    assert report["interrupted"] and report["done"] == len(on_disk) >= 3
    assert sorted(set(range(1, 49)) - set(report["missing"])) == on_disk
