"""The compiled check over the generated corpus, min of 9 calls per obstacle: robust to a noisy machine,
for A/B runs of kernel changes in turns.

usage: PYTHONPATH=<tree> TREE=<tree> .venv/bin/python bench/kernel_ab.py   (prints one line; no JSON)
Run it for two source trees in turns (A B A B ...; each tree keeps its own numba cache): per robot the
sum over obstacles of each obstacle's fastest of 9 checks, one obstacle at a time ("ur5", "panda") and
each scenario's obstacles in one call ("ur5_all", "panda_all"), with p50 and p99 over obstacles.
How this version's kernel changes were measured (README, results): e.g. the standing-contact rule took
the Panda sum from 23.3 to 16.5 ms and its p99 from 0.53 to 0.25 ms, in turns on this machine.
"""

from __future__ import annotations

import os
import sys
import time

sys.path.insert(0, os.path.join(os.environ.get("TREE", os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
                                "bench"))

import numpy as np
from common import GENERATED, load_corpus

from paci_watchdog import kernels
from paci_watchdog.watchdog import Watchdog, WatchdogSettings


def fastest(fn, calls: int = 9) -> float:
    fn()
    best = np.inf
    for _ in range(calls):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best * 1e3


def main() -> None:
    if not kernels.ready():
        raise SystemExit(f"the compiled kernel is unavailable: {kernels.compile_error}")
    scenarios, _ = load_corpus(GENERATED)
    spent: dict[str, list[float]] = {}
    for scenario in scenarios:
        dog = Watchdog(scenario.robot, WatchdogSettings())
        dog.set_plan(scenario.plan)
        for obstacle in scenario.obstacles:
            spent.setdefault(scenario.robot.name, []).append(fastest(lambda d=dog, o=obstacle: d.check([o])))
        if len(scenario.obstacles) > 1:
            spent.setdefault(f"{scenario.robot.name}_all", []).append(fastest(
                lambda d=dog, obstacles=scenario.obstacles: d.check(obstacles)))
    print(os.environ.get("TREE", "this tree"), " ".join(
        f"{name}: sum {sum(v):.2f} ms p50 {np.median(v):.3f} p99 {np.percentile(v, 99):.3f}"
        for name, v in sorted(spent.items())))


if __name__ == "__main__":
    main()
