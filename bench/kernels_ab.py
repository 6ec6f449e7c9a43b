"""Two builds of the C kernels against each other, in one process, on
bench/llvmpipe.py's scenes: the checkout's (``new``) and a saved copy of
``core/_kernels.abi3.so`` (``base``, e.g. copied aside before an edit).

    cp core/_kernels.abi3.so /tmp/base.so      # before the change
    ... edit core/kernels/, rebuild ...
    .venv/bin/python bench/kernels_ab.py /tmp/base.so [--rounds N] [--threads T] [cases...]

On a shared machine the load changes between one process and the next by
more than most kernel changes gain. Here both builds are loaded side by side
(the saved one under another module name) and swapped into tessera's modules
between renders, which alternate, so both see the same load; each render's
raster_cpu_ms + shade_cpu_ms (the tile workers' thread CPU time) is kept.
Prints, per case, the largest difference between the two images and the
minimum and median of each build, and their ratios (new / base): the minimum
is the figure least touched by other work on the machine. Valid only while
the two builds take the same arguments (the Python side is the checkout's).
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402

import tessera  # noqa: E402
from tessera import pipeline, post, raster, transform  # noqa: E402
from llvmpipe_bench import scenes  # noqa: E402

KERNEL_USERS = (pipeline, post, raster, transform)   # the modules that hold `_kernels`
CASES = {
    "a": lambda: scenes.sphere_case(key="a", label="sphere 1M", rings=500),
    "b": lambda: scenes.sphere_case(key="b", label="sphere 1M, MSAA 4", rings=500, samples=4),
    "c": lambda: scenes.fill_case(key="c", label="fill 10k", samples=1),
    "c4": lambda: scenes.fill_case(key="c4", label="fill 10k, MSAA 4", samples=4),
    "e": lambda: scenes.textured_case(key="e", label="trilinear floor"),
    "g": lambda: scenes.donut_case(key="g", label="donut 51k"),
    "g4": lambda: scenes.donut_case(key="g4", label="donut 51k, MSAA 4", samples=4),
    "s": lambda: scenes.sphere_case(key="s", label="sphere 9.8k", rings=50),
}


def load_base(path: str):
    """The saved build as a module of its own (its init function is still PyInit__kernels)."""
    spec = importlib.util.spec_from_file_location("tessera_base_build._kernels", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class WithFallback:
    """A build's functions, and the checkout's for those it does not have yet
    (a function added since the saved build, e.g. a counter the report reads)."""

    def __init__(self, build, fallback):
        self._build, self._fallback = build, fallback

    def __getattr__(self, name):
        return getattr(self._build if hasattr(self._build, name) else self._fallback, name)


def use(kernels) -> None:
    for module in KERNEL_USERS:
        module._kernels = kernels


def cpu_ms(frame) -> float:
    counters = frame.report.counters
    return counters["raster_cpu_ms"] + counters["shade_cpu_ms"]


def compare(key: str, builds: dict, rounds: int, threads: int) -> None:
    case = CASES[key]()
    settings = case.settings(threads=threads)
    images = {}
    for name, kernels in builds.items():   # warm-up, and the images
        use(kernels)
        images[name] = tessera.render(case.scene, settings).color
    times = {name: [] for name in builds}
    for _ in range(rounds):
        for name, kernels in builds.items():
            use(kernels)
            times[name].append(cpu_ms(tessera.render(case.scene, settings)))
    use(builds["new"])
    diff = float(np.abs(images["new"] - images["base"]).max())
    low = {n: min(t) for n, t in times.items()}
    mid = {n: statistics.median(t) for n, t in times.items()}
    print(f"{key:3} {case.label:20} max |new - base| {diff:.3g}   "
          f"base {low['base']:.1f} / {mid['base']:.1f} ms   new {low['new']:.1f} / {mid['new']:.1f} ms   "
          f"new/base: min {low['new'] / low['base']:.3f}, median {mid['new'] / mid['base']:.3f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("base", help="a saved core/_kernels.abi3.so to compare the checkout's build with")
    parser.add_argument("cases", nargs="*", default=["c", "c4", "e", "g", "s"], metavar="case",
                        help=f"of {', '.join(sorted(CASES))} (default: c c4 e g s)")
    parser.add_argument("--rounds", type=int, default=11, help="renders of each build per case (default 11)")
    parser.add_argument("--threads", type=int, default=1, help="render threads (default 1: CPU time is clearest)")
    args = parser.parse_args()
    if not os.path.isfile(args.base):
        parser.error(f"base build {args.base!r}: no such file")
    unknown = [key for key in args.cases if key not in CASES]
    if unknown:
        parser.error(f"unknown case(s) {', '.join(unknown)}; known: {', '.join(sorted(CASES))}")
    builds = {"base": WithFallback(load_base(args.base), pipeline._kernels), "new": pipeline._kernels}
    print("raster+shade CPU ms, minimum / median of", args.rounds, "renders each, interleaved")
    for key in args.cases:
        compare(key, builds, args.rounds, args.threads)


if __name__ == "__main__":
    main()
