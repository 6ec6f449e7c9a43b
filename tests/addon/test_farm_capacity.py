"""How many local workers ``tessera render --frames --workers N`` starts (tessera_farm.capacity):
at most one a core, and as many as the available memory holds of one worker as measured (a
real render child with the file open, and a Dask worker's process); the command says what
was asked and what was started."""
import re

from child_runs import REPO, tessera
from tessera_farm import capacity as farm_capacity, job as farm
from tessera_farm.task import cpus

TURNTABLE = REPO / "sample_blends" / "turntable.blend"
GIB = 2 ** 30


def test_workers_are_capped_by_cores_and_by_what_the_memory_holds():
    assert farm_capacity.local_workers(4, 8, 64 * GIB, GIB) == (4, None)
    n, why = farm_capacity.local_workers(64, 2, 64 * GIB, GIB)
    assert n == 2 and "this machine has 2 cores" in why and "memory" not in why
    n, why = farm_capacity.local_workers(8, 16, 4 * GIB, GIB)          # 75 % of 4 GiB: three of 1 GiB
    assert n == 3 and "4.0 GiB of memory available (MemAvailable) holds 3 workers of 1.00 GiB" in why
    n, why = farm_capacity.local_workers(64, 16, 4 * GIB, GIB)
    assert n == 3 and "16 cores" in why and "holds 3 workers" in why
    assert farm_capacity.local_workers(4, 8, GIB // 2, GIB)[0] == 1     # never fewer than one
    assert farm_capacity.local_workers(4, 8, None, 0) == (4, None)      # no /proc/meminfo: cores only


def test_a_worker_is_measured_with_the_file_open(tmp_path):
    job = farm.make_job(str(TURNTABLE), (1, 2), str(tmp_path / "f_####.png"), [], 1, 4, samples=False)
    size = farm_capacity.measure_worker(job, 1)
    # bpy with the file open alone is several hundred MiB; this process is counted on top
    assert 200 * 2 ** 20 < size < 8 * GIB
    assert size > farm_capacity.process_memory()
    assert farm_capacity.mem_available() > 0
    assert not list(tmp_path.iterdir())                                 # the measurement writes nothing here


def test_more_workers_than_cores_are_started_as_one_a_core_with_a_warning(tmp_path):
    asked = cpus() + 1
    done = tessera("render", TURNTABLE, "--frames", "1-4", "--workers", asked, "--width", 64, "--height", 48,
                   "-o", tmp_path / "f_####.png", timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    said = re.search(rf"warning: --workers {asked} asked, (\d+) started: this machine has {cpus()} cores?", done.stderr)
    assert said, done.stderr[-2000:]
    started = int(said.group(1))
    assert 1 <= started <= cpus()
    where = "1 local worker" if started == 1 else f"{started} local Dask workers"
    assert f"4 frames, 0 already done, 1 chunks of at most 4 on {where}" in done.stdout, done.stdout[-2000:]
    assert sorted(p.name for p in tmp_path.glob("f_*.png")) == [f"f_{n:04d}.png" for n in range(1, 5)]
    assert "Traceback" not in done.stdout + done.stderr
