"""Rasterization CPU time (the render report's raster_cpu_ms: the tile
workers' thread CPU time in the raster stage, tile clears included, summed
over threads) on bench/llvmpipe.py's scenes, for each raster build the
kernels offer.

    .venv/bin/python bench/raster_blocks.py [--rounds N] [--runs N] [--threads T] [cases...]

Each build runs in its own child process (TESSERA_RASTER / TESSERA_SIMD are
read once when the kernels load): "scalar" is the per-sample 64-bit path,
"blocks" the block rasterizer with the CPU's best build (AVX2 here when the
CPU has it), "baseline" the block rasterizer's portable build. The builds'
children take turns, --rounds times, so that all see the same machine load;
each child reports the median of --runs renders after a warm-up. Prints the
median over the rounds and the ratio to the scalar path of the same run."""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
BUILDS = {"scalar": {"TESSERA_RASTER": "scalar"}, "blocks": {}, "baseline": {"TESSERA_SIMD": "0"}}
CASES = ("a", "b", "c1", "c4", "s10k", "e")


def _child(cases, runs, threads):
    sys.path.insert(0, HERE)
    import llvmpipe as L
    import tessera
    # the case builders take keyword arguments only (they become the case's spec)
    make = {"a": lambda: L.sphere_case(key="a", label="a", rings=500),
            "b": lambda: L.sphere_case(key="b", label="b", rings=500, samples=4),
            "c1": lambda: L.fill_case(key="c1", label="c1", samples=1),
            "c4": lambda: L.fill_case(key="c4", label="c4", samples=4),
            "s10k": lambda: L.sphere_case(key="s", label="s", rings=50), "e": lambda: L.textured_case(key="e", label="e")}
    out = {"build": tessera._kernels.raster_build()}
    for key in cases:
        case = make[key]()
        settings = case.settings(threads or None)
        tessera.render(case.scene, settings)
        ms = [tessera.render(case.scene, settings).report.counters["raster_cpu_ms"] for _ in range(runs)]
        out[key] = statistics.median(ms)
    print(json.dumps(out))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("cases", nargs="*", default=list(CASES))
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        return _child(a.cases, a.runs, a.threads)
    rounds = {name: [] for name in BUILDS}
    for _ in range(a.rounds):
        for name, env in BUILDS.items():
            cmd = [sys.executable, __file__, "--child", "--runs", str(a.runs), "--threads", str(a.threads), *a.cases]
            run = subprocess.run(cmd, env={**os.environ, **env}, capture_output=True, text=True, check=True)
            rounds[name].append(json.loads(run.stdout.strip().splitlines()[-1]))
    results = {name: {"build": r[0]["build"], **{key: statistics.median(x[key] for x in r) for key in a.cases}}
               for name, r in rounds.items()}
    print(f"raster_cpu_ms, median over {a.rounds} rounds of each child's median of {a.runs} renders "
          f"({a.threads or 'default'} threads)")
    print(f"{'case':6} " + " ".join(f"{n + ' (' + r['build'] + ')':>22}" for n, r in results.items()) + "   blocks/scalar")
    for key in a.cases:
        row = " ".join(f"{results[n][key]:22.1f}" for n in results)
        print(f"{key:6} {row}   {results['blocks'][key] / max(results['scalar'][key], 1e-9):8.3f}")


if __name__ == "__main__":
    main()
