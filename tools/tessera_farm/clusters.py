"""Where a farm job's chunks run: the command-line choice and the executors behind it.

- one local worker (``--workers 1``, the default on a machine of up to three cores): this
  process runs the chunks one after another, each in its render child; no scheduler;
- ``--workers N``: a Dask LocalCluster of N worker processes, one thread each (spawned);
- ``--scheduler tcp://HOST:PORT``: an existing Dask cluster (``dask scheduler``,
  ``dask worker``), shared with other clients;
- ``--slurm-jobs N``: dask-jobqueue's SLURMCluster, N batch jobs of one worker each.

A worker runs one chunk at a time (one Dask thread); the render child's threads are the
worker's CPUs (its affinity: a SLURM allocation's) divided by the workers on its host,
unless ``--threads`` says otherwise. Frames do not depend on the thread count.
"""
from __future__ import annotations

import concurrent.futures
import logging
import os
import signal
import sys
import threading
from dataclasses import dataclass

from tessera.post import DiskFull

from .child import CannotStart, close_render_children, stop_render_children
from .task import cpus, render_chunk

# One chunk per worker thread on the worker, the rest kept on the scheduler: a chunk queued
# on a worker that dies would be counted as a failure it never started. A scheduler started
# apart (dask scheduler) reads it from DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION=1.0.
DASK_CONFIG = {"distributed.scheduler.worker-saturation": 1.0}


def add_arguments(p) -> None:
    g = p.add_argument_group("where the frames are rendered (tessera_farm.clusters)")
    g.add_argument("--workers", type=int,
                   help=f"local worker processes (default: cores / 2 = {default_workers()}; 1 needs no Dask)")
    g.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask scheduler")
    g.add_argument("--slurm-jobs", type=int, metavar="N", help="N SLURM batch jobs, one worker each (dask-jobqueue)")
    g.add_argument("--slurm-cpus", type=int, default=2, help="CPUs per SLURM job (default: %(default)s)")
    g.add_argument("--slurm-memory", default="3GiB", help="memory per SLURM job (default: %(default)s)")
    g.add_argument("--slurm-walltime", default="01:00:00", help="time limit per job (default: %(default)s)")
    g.add_argument("--slurm-queue", help="the SLURM partition")
    g.add_argument("--slurm-account", help="the SLURM account")
    g.add_argument("--slurm-directive", action="append", default=[], metavar="'--flag=value'",
                   help="an extra #SBATCH line (repeatable)")
    g.add_argument("--slurm-prologue", action="append", default=[], metavar="COMMAND",
                   help="a shell command before the worker starts, e.g. 'source venv/bin/activate' (repeatable)")
    g.add_argument("--slurm-python", help="the Python the jobs run (default: this one, %(default)s)",
                   default=sys.executable)
    g.add_argument("--slurm-print-script", action="store_true", help="print the job script and exit")


def default_workers() -> int:
    """Two cores a worker (bpy's process and Tessera's threads), at least one."""
    return max(1, (os.cpu_count() or 1) // 2)


@dataclass
class Where:
    description: str
    start: object                        # () -> an executor (Serial or DaskExecutor)
    threads_per_worker: object = None    # Tessera's threads when known here; None: each worker's own
    local_workers: int = 0               # local Dask workers asked for (capacity.py caps them)
    starts: bool = True                  # whether start() starts the cluster (else it connects to one)


def choose(args) -> Where:
    """The executor the options ask for; ValueError on options that do not go together."""
    given = [name for name, v in (("--workers", args.workers), ("--scheduler", args.scheduler),
                                  ("--slurm-jobs", args.slurm_jobs)) if v is not None]
    if len(given) > 1:
        raise ValueError(f"give one of {', '.join(given)}, not both")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers {args.workers}: must be at least 1")
    if args.scheduler is not None:
        if not args.scheduler.startswith(("tcp://", "tls://", "ws://", "wss://", "inproc://", "ucx://")):
            raise ValueError(f"--scheduler {args.scheduler!r}: expected an address like tcp://HOST:8786")
        return Where(f"the Dask cluster at {args.scheduler}", lambda: DaskExecutor.connect(args.scheduler),
                     starts=False)
    if args.slurm_jobs is not None:
        if args.slurm_jobs < 1 or args.slurm_cpus < 1:
            raise ValueError("--slurm-jobs and --slurm-cpus: must be at least 1")
        return Where(f"{args.slurm_jobs} SLURM jobs of {args.slurm_cpus} CPUs",
                     lambda: DaskExecutor.slurm(args), args.slurm_cpus)
    return local(args.workers or default_workers())


def local(workers: int) -> Where:
    if workers == 1:
        return Where("1 local worker (this process's children, no scheduler)", Serial, cpus())
    return Where(f"{workers} local Dask workers", lambda: DaskExecutor.local(workers), max(1, cpus() // workers),
                 local_workers=workers)


def slurm_cluster(args):
    """dask-jobqueue's SLURMCluster for the options: a job is one worker process with one Dask
    thread (one chunk at a time) and ``--slurm-cpus`` CPUs for Tessera's threads."""
    import dask  # noqa: PLC0415
    from dask_jobqueue import SLURMCluster  # noqa: PLC0415

    dask.config.set(DASK_CONFIG)
    return SLURMCluster(
        cores=1, processes=1, job_cpu=args.slurm_cpus, memory=args.slurm_memory, walltime=args.slurm_walltime,
        queue=args.slurm_queue, account=args.slurm_account, job_extra_directives=list(args.slurm_directive),
        job_script_prologue=list(args.slurm_prologue), python=args.slurm_python, job_name="tessera-worker",
        log_directory=getattr(args, "slurm_log_directory", None),
        scheduler_options={"dashboard_address": ":0"})


class Serial:
    """One local worker: chunks one after another on a thread of this process, Dask's retries
    done the same way; cancel() stops the running chunk's render."""
    description = "1 local worker"
    dashboard = None

    def __init__(self):
        self.pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="tessera-chunk")
        self.stop = threading.Event()

    def submit(self, chunks, redos, job, retries) -> list:
        return [self.pool.submit(self._attempts, chunk, redo, job, retries) for chunk, redo in zip(chunks, redos)]

    def _attempts(self, chunk, redo, job, retries):
        for attempt in range(retries + 1):
            if self.stop.is_set():
                raise concurrent.futures.CancelledError()
            try:
                return render_chunk(chunk, redo, job, stop=self.stop)
            except (CannotStart, DiskFull):
                self.stop.set()         # every chunk would fail the same way: none other starts
                raise
            except RuntimeError:
                if attempt == retries or self.stop.is_set():
                    raise
        raise AssertionError("unreachable")

    def wait(self, futures, timeout) -> list:
        done, _ = concurrent.futures.wait(futures, timeout=timeout, return_when=concurrent.futures.FIRST_COMPLETED)
        return list(done)

    def release(self, future) -> None:
        pass

    def cancel(self, futures) -> None:
        self.stop.set()
        for f in futures:
            f.cancel()

    def stop_renders(self, job) -> None:
        """Stop the running chunk's render child now (it removes the file it was writing)."""
        stop_render_children(job["id"], job["run"])
        self.pool.shutdown(wait=True)

    def close(self) -> None:
        self.pool.shutdown(wait=True)
        close_render_children()


@dataclass
class DaskExecutor:
    client: object
    cluster: object = None        # the cluster this process started (closed with it), or None
    description: str = ""

    @classmethod
    def local(cls, workers: int):
        import dask  # noqa: PLC0415
        from distributed import Client, LocalCluster  # noqa: PLC0415

        dask.config.set(DASK_CONFIG)
        # the workers start with SIGINT ignored: a Ctrl-C at the terminal reaches this process,
        # which cancels the tasks (their renders stop), not the workers' event loops
        kept = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            cluster = LocalCluster(n_workers=workers, processes=True, threads_per_worker=1, dashboard_address=":0",
                                   silence_logs=logging.ERROR)   # not the warnings of tasks cancelled on Ctrl-C
        finally:
            signal.signal(signal.SIGINT, kept)
        return cls(Client(cluster), cluster, f"{workers} local Dask workers")

    @classmethod
    def connect(cls, address: str):
        from distributed import Client  # noqa: PLC0415
        # gives up after Dask's distributed.comm.timeouts.connect (30 s unless configured)
        return cls(Client(address), None, f"the Dask cluster at {address}")

    @classmethod
    def slurm(cls, args):
        from distributed import Client  # noqa: PLC0415
        cluster = slurm_cluster(args)
        cluster.scale(jobs=args.slurm_jobs)
        return cls(Client(cluster), cluster, f"{args.slurm_jobs} SLURM jobs")

    @property
    def dashboard(self):
        return self.client.dashboard_link

    def submit(self, chunks, redos, job, retries) -> list:
        info = self.client.scheduler_info(n_workers=-1)["workers"].values()
        hosts: dict = {}            # worker threads per host: each runs a chunk, with a render child
        for w in info:
            hosts[w["host"]] = hosts.get(w["host"], 0) + w.get("nthreads", 1)
        # the run in the key: a cancelled run's tasks still stopping are never taken for this run's
        keys = [f"tessera-{job['id']}-{job['run'][:8]}-{a:06d}-{b:06d}" for a, b in chunks]
        return self.client.map(render_chunk, chunks, redos, job=job, workers_by_host=hosts, key=keys, pure=False,
                               retries=retries) if chunks else []

    def wait(self, futures, timeout) -> list:
        from distributed import wait  # noqa: PLC0415
        try:
            done, _ = wait(futures, timeout=timeout, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return []
        return list(done)

    def release(self, future) -> None:
        future.release()

    def cancel(self, futures) -> None:
        self.client.cancel(futures, force=True)

    def stop_renders(self, job) -> None:
        """Stop every worker's render children of the job now, and wait until they have (each
        removes the file it was writing); a worker that does not answer is left to the task's
        cancellation, which stops its child within a poll."""
        try:
            self.client.run(stop_render_children, job["id"], job["run"], wait=True)
        except (OSError, TimeoutError, ValueError):
            pass

    def close(self) -> None:
        if self.cluster is None:      # a running cluster's workers keep their processes: end the render children
            try:
                self.client.run(close_render_children, wait=True)
            except (OSError, TimeoutError, ValueError):
                pass
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()
