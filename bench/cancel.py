"""How fast a cancel takes effect: a 3840x2160 render of the demo scene is
cancelled from another thread at several points; the latency is the time from
the moment the user asks (the flag is set) to RenderCancelled reaching the
caller. Blender's test_break is polled the same way, between tile batches.

    .venv/bin/python bench/cancel.py [--runs 5]
"""
from __future__ import annotations

import argparse
import statistics
import threading
import time

import tessera
from tessera.demo import demo_scene, demo_settings


def cancel_latency(scene, settings, after_seconds):
    flag = threading.Event()
    flagged_at = []

    def press_escape():
        flagged_at.append(time.perf_counter())
        flag.set()

    timer = threading.Timer(after_seconds, press_escape)
    timer.start()
    try:
        tessera.render(scene, settings, cancel=flag.is_set)
        return None   # finished before the cancel
    except tessera.RenderCancelled:
        return time.perf_counter() - flagged_at[0]
    finally:
        timer.cancel()


def main(argv=None):
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args(argv)
    W, H = 3840, 2160
    scene = demo_scene(W, H)
    for aa, samples in (("NONE", 1), ("MSAA", 16)):
        settings = demo_settings(W, H, aa=aa, aa_samples=samples)
        start = time.perf_counter()
        tessera.render(scene, settings)
        full = time.perf_counter() - start
        latencies = []
        for i in range(args.runs):
            got = cancel_latency(scene, settings, full * (i + 1) / (args.runs + 1))
            if got is not None:
                latencies.append(got)
        print(f"3840x2160 {aa} x{samples}: full render {full * 1e3:.0f} ms; cancel latency median "
              f"{statistics.median(latencies) * 1e3:.1f} ms, max {max(latencies) * 1e3:.1f} ms "
              f"over {len(latencies)} cancels (target < 500 ms)")


if __name__ == "__main__":
    main()
