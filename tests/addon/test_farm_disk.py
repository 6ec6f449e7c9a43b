"""Writing frames where there is no room or no right to write: a tmpfs of a few hundred KiB
mounted for the test (and a read-only one). A full disk is an error that says so and names
the file, without a traceback and never with exit 0; no file under a final name is cut
short; the resume renders what did not fit. A single frame into a read-only folder is
refused before the render."""
import json
import os
import subprocess

import OpenImageIO as oiio
import pytest

from child_runs import REPO, tessera

TURNTABLE = REPO / "sample_blends" / "turntable.blend"


class Disk:
    def __init__(self, path):
        self.path = path

    def remount(self, options: str) -> None:
        subprocess.run(["mount", "-o", f"remount,{options}", "tmpfs", str(self.path)], check=True)

    def fill(self) -> None:
        """Leave no byte free (a file that grows until the write fails)."""
        with open(self.path / "filler", "wb") as f:
            try:
                while True:
                    f.write(b"\0" * 65536)
                    f.flush()
            except OSError:
                pass


@pytest.fixture
def small_disk(tmp_path):
    """A 512 KiB tmpfs (a frame of the turntable is about 125 KiB), unmounted after the test."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root, and this runs as another user")
    path = tmp_path / "disk"
    path.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(path)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"mounting a tmpfs is not permitted here: {done.stderr.strip()}")
    try:
        yield Disk(path)
    finally:
        subprocess.run(["umount", str(path)])


def reads_back_whole(path) -> bool:
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        oiio.geterror()
        return False
    try:
        return inp.read_image(format="float") is not None and not inp.has_error
    finally:
        inp.geterror()
        inp.close()


def frames_and_temporaries(folder):
    frames = sorted(p for p in folder.glob("f_*") if p.is_file())
    temporaries = [p.name for p in folder.iterdir() if p.name.startswith(".") and p.name != ".tessera-job"]
    return frames, temporaries


def test_frames_onto_a_full_disk_end_with_a_clear_error_and_resume_once_there_is_room(small_disk):
    out = small_disk.path / "a"
    argv = ("render", TURNTABLE, "--frames", "1-12", "-o", out / "f_####.png")
    done = tessera(*argv, timeout=600)
    text = done.stdout + done.stderr
    assert done.returncode == 1, text[-3000:]
    assert "the disk is full" in text and "Traceback" not in text, text[-3000:]
    frames, temporaries = frames_and_temporaries(out)
    assert 1 <= len(frames) < 12 and not temporaries
    assert all(reads_back_whole(p) for p in frames), [p.name for p in frames if not reads_back_whole(p)]

    small_disk.remount("size=64m")
    again = tessera(*argv, timeout=600)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    frames, temporaries = frames_and_temporaries(out)
    assert len(frames) == 12 and all(reads_back_whole(p) for p in frames) and not temporaries

    # a frame changed on disk since its record was written is rendered again, and the command says so
    kept = (out / "f_0004.png").read_bytes()
    (out / "f_0004.png").write_bytes(kept[:len(kept) // 2])
    third = tessera(*argv, timeout=600)
    assert third.returncode == 0 and "(11 skipped, 1 rendered)" in third.stdout, third.stdout[-3000:]
    assert "frame 4): a file no longer matches its record" in third.stdout
    assert reads_back_whole(out / "f_0004.png")


@pytest.mark.parametrize("ext", [".png", ".exr"])
def test_a_single_frame_onto_a_full_disk_fails_and_leaves_no_file(small_disk, ext):
    small_disk.fill()
    target = small_disk.path / f"single{ext}"
    done = tessera("render", TURNTABLE, "-o", target)
    text = done.stdout + done.stderr
    assert done.returncode == 1, text[-3000:]
    assert "the disk is full" in done.stderr and repr(str(target)) in done.stderr, done.stderr[-2000:]
    assert "Traceback" not in text
    assert sorted(p.name for p in small_disk.path.iterdir()) == ["filler"]


def test_data_set_samples_onto_a_full_disk_say_the_disk_is_full(small_disk):
    out = small_disk.path / "b"
    done = tessera("render", TURNTABLE, "--frames", "1-6", "--passes", "depth,normal,uv",
                   "-o", out / "f_####.exr", timeout=600)
    text = done.stdout + done.stderr
    assert done.returncode == 1, text[-3000:]
    assert "the disk is full" in text and "Traceback" not in text, text[-3000:]
    assert not [p.name for p in out.iterdir() if p.name.startswith(".") and p.name != ".tessera-job"]
    for sidecar in out.glob("f_*.json"):
        json.loads(sidecar.read_text())
    one = tessera("render", TURNTABLE, "--passes", "depth", "-o", small_disk.path / "one.exr")
    assert one.returncode == 1 and "the disk is full" in one.stderr and "Traceback" not in one.stderr, one.stderr
    assert not (small_disk.path / "one.exr").exists()


def test_a_single_frame_into_a_read_only_folder_is_refused_before_the_render(small_disk):
    small_disk.remount("ro")
    done = tessera("render", TURNTABLE, "-o", small_disk.path / "out.png")
    assert done.returncode == 2, done.stdout[-2000:] + done.stderr[-2000:]
    assert f"folder {str(small_disk.path)!r} is not writable" in done.stderr
    assert "core render" not in done.stdout and "Saved" not in done.stdout   # nothing was rendered
