"""``tessera render FILE.blend --frames A-B --workers N`` (tessera_tools.farm, issue 15): a frame
range over a real local Dask cluster (a scheduler and worker processes), each chunk rendered in
a child process; the frames are bit-identical to one-process renders of each frame, a re-run
renders only what is missing, and nothing half-written is left."""
import json

import numpy as np
import pytest

from child_runs import build_in_child, exr_channels, tessera

import distributed  # noqa: E402,F401 - scripts/setup.sh installs it in .venv (Blender 5.3)

BUILD = r'''
import os, sys
import bpy
from tessera_addon.session import ensure_registered
out = sys.argv[1]
ensure_registered()
bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
s = bpy.context.scene
s.render.resolution_x, s.render.resolution_y, s.render.resolution_percentage = 64, 48, 100
cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
s.collection.objects.link(cam)
s.camera = cam
cam.location, cam.rotation_euler = (0, -7, 2.5), (1.25, 0, 0)
bpy.ops.mesh.primitive_plane_add(size=20)
bpy.ops.mesh.primitive_cube_add(size=1.5, location=(-1.5, 0, 0.75))
cube = bpy.context.object
for f in range(1, 7):
    cube.location.x = -1.5 + 0.5 * f
    cube.keyframe_insert("location", frame=f)
s.frame_start, s.frame_end = 1, 6
bpy.ops.wm.save_as_mainfile(filepath=os.path.join(out, "anim.blend"))
sys.stdout.flush()
os._exit(0)
'''
PASSES = "depth,instance,vector,object_index"


@pytest.fixture(scope="module")
def blend(tmp_path_factory):
    out = tmp_path_factory.mktemp("farm")
    build_in_child(BUILD, out)
    return out / "anim.blend"


def arrays(stem) -> dict:
    with np.load(f"{stem}.npz") as a:
        out = {f"npz:{k}": a[k] for k in a.files}
    out.update({f"exr:{k}": v for k, v in exr_channels(f"{stem}.exr").items()})
    return out


def test_a_range_on_two_local_workers_equals_one_process_renders_and_resumes(blend, tmp_path):
    out = tmp_path / "farm"
    done = tessera("render", blend, "--passes", PASSES, "--frames", "1-6", "--chunk", 2, "--workers", 2,
                   "-o", out / "f_####.exr", timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert "6 of 6 frames done (0 skipped, 6 rendered)" in done.stdout and "dashboard http" in done.stdout
    workers = {line.rsplit(" on ", 1)[1].rstrip(")") for line in done.stdout.splitlines() if " on " in line}
    assert len(workers) == 2                                        # both workers took chunks
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted([".tessera-job"] + [f"f_{n:04d}.{ext}" for n in range(1, 7) for ext in ("exr", "json", "npz")])
    moved = []
    for n in (1, 4, 6):                                            # the same frames from one process each
        local = tmp_path / f"local{n}"
        one = tessera("render", blend, "--passes", PASSES, "--frames", f"{n}-{n}", "-o", local / "f_####.exr")
        assert one.returncode == 0, one.stderr[-2000:]
        ours, ref = arrays(out / f"f_{n:04d}"), arrays(local / f"f_{n:04d}")
        assert ours.keys() == ref.keys()
        for name in ref:
            assert ours[name].tobytes() == ref[name].tobytes(), (n, name)
        moved.append(np.abs(ours["npz:vector"]).max())
    assert min(moved) > 0.5                                          # the cube moves in every frame
    job = next((out / ".tessera-job").iterdir())
    manifest = json.loads((job / "manifest.json").read_text())
    assert manifest["frames"] == list(range(1, 7)) and len(manifest["blend_sha256"]) == 64
    assert not [p for p in out.rglob("*") if ".tmp" in p.name]       # nothing half-written

    again = tessera("render", blend, "--passes", PASSES, "--frames", "1-6", "--chunk", 2, "--workers", 2,
                    "-o", out / "f_####.exr", timeout=600)
    assert again.returncode == 0 and "6 already done" in again.stdout and "(6 skipped, 0 rendered)" in again.stdout
    (out / "f_0005.npz").unlink()                                    # as a killed render would leave it
    (out / "f_0003.json").write_text("{")                            # half a sidecar
    third = tessera("render", blend, "--passes", PASSES, "--frames", "1-6", "--chunk", 2, "--workers", 2,
                    "-o", out / "f_####.exr", timeout=600)
    assert third.returncode == 0, third.stdout[-3000:] + third.stderr[-3000:]
    assert "(4 skipped, 2 rendered)" in third.stdout
    assert json.loads((out / "f_0003.json").read_text())["width"] == 64 and (out / "f_0005.npz").exists()


def test_bad_farm_options_are_clear_errors(blend, tmp_path):
    for argv, message in ((["--workers", 2, "--scheduler", "tcp://127.0.0.1:1"], "not both"),
                          (["--workers", 0], "at least 1"), (["--chunk", 0], "at least 1")):
        done = tessera("render", blend, "--passes", "depth", "--frames", "1-3", *argv, "-o", tmp_path / "f_####.exr")
        assert done.returncode == 2 and message in done.stderr and "Traceback" not in done.stderr, done.stderr
    done = tessera("render", "--workers", 2, "-o", tmp_path / "x.png")
    assert done.returncode == 2 and "only for --frames of a .blend" in done.stderr
    assert list(tmp_path.iterdir()) == []
