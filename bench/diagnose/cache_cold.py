"""The compiled check with warm and with cold caches: how much of a re-check in the node is memory.

usage: .venv/bin/python -m bench.diagnose.cache_cold [--repeat 400] [--turns 3]   (writes out/diagnose/cache_cold.json)
In the node a snapshot arrives every 10 ms, and between two the probe, DDS and the other core's work evict
the caches, so the check reads the sweep from memory; in a tight loop (bench/timing.py) it finds it in cache.
Here the cases of bench/timing.py (one person near the arm, one passing, ten people), UR5 100-waypoint plan
over 5 s, checked back to back (warm) and after touching a 16 MiB buffer before each check (cold), in turns.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from bench.common import write_diagnosis as write
from bench.timing import person, smooth_plan
from paci_watchdog.check import kernels
from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.tools.scenario import cached_robot

THRASH = np.ones(16 * 2**20 // 8)  # larger than this machine's caches


def timed_us(check, cold: bool, repeat: int) -> float:
    samples = []
    for _ in range(repeat):
        if cold:
            THRASH[::8] += 1.0  # every cache line written: the sweep is evicted
        start = time.perf_counter()
        check()
        samples.append(time.perf_counter() - start)
    return float(np.median(samples) * 1e6)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=400)
    ap.add_argument("--turns", type=int, default=3)
    args = ap.parse_args()
    assert kernels.ready(), kernels.compile_error
    robot = cached_robot("ur5", None, ())
    dog = Watchdog(robot)
    dog.set_plan(smooth_plan(robot))
    cases = {"near (collision)": [person(0.3)], "passing (clear)": [person(1.2)],  # as bench/timing.py
             "ten people": [person(0.3 + 0.25 * i, f"p{i}") for i in range(10)]}
    rows = {name: {"warm_us": [], "cold_us": []} for name in cases}
    for _ in range(args.turns):
        for name, obstacles in cases.items():
            for key, cold in (("warm_us", False), ("cold_us", True)):
                rows[name][key].append(round(timed_us(lambda o=obstacles: dog.check(o), cold, args.repeat), 1))
    for name, row in rows.items():
        row["cold_over_warm"] = round(float(np.median(row["cold_us"]) / np.median(row["warm_us"])), 2)
        print(f"{name:17s} warm {row['warm_us']} us, cold {row['cold_us']} us: x{row['cold_over_warm']}")
    sweep_kib = sum(a.nbytes for a in kernels._sweep_inputs(dog.sweep)[0]) / 1024
    path = write("cache_cold", {"what": "Watchdog.check p50 (us) with warm caches and after evicting them, in turns",
                                "sweep_inputs_kib": round(sweep_kib), "repeat": args.repeat, "rows": rows})
    print(f"sweep as the kernel reads it: {sweep_kib:.0f} KiB; written {path}")


if __name__ == "__main__":
    main()
