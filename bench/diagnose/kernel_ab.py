"""Two source trees' compiled checks over the generated corpus, alternated obstacle by obstacle in one
process: robust to a machine whose speed drifts by tens of percent between minutes.

usage: .venv/bin/python -m bench.diagnose.kernel_ab TREE_A TREE_B [--calls 9] [--runs 3] [--name kernel_ab]
(prints a table per run; writes out/diagnose/NAME.json)
Each tree's package is imported under an alias of its own (its own numba cache beside its sources). Per
obstacle: A's fastest of `calls` checks, then B's, alternating call by call; per robot the sums over
obstacles one at a time ("ur5", "panda") and each scenario's obstacles in one call ("ur5_all",
"panda_all"), with p50 and p99 over obstacles, and B / A per obstacle. Every check's verdict (collision,
segments, first contact, smallest separation) is compared between the trees and differences are counted.
How kernel changes are measured (README, results): e.g. the best-first refinement in turns against the
kernel before it.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.common import GENERATED, load_tree
from bench.common import write_diagnosis as write


class Tree:
    """One tree's scenario loader, watchdog and kernel."""

    def __init__(self, path: str, alias: str) -> None:
        import numba

        load_tree(path, alias)
        self.path = path
        self.kernels = importlib.import_module(f"{alias}.kernels")
        # a cache of its own: what numba caches refers to the module by name (the alias), and the tree's
        # own __pycache__ must stay loadable as paci_watchdog
        digest = hashlib.sha1(os.path.realpath(path).encode()).hexdigest()[:12]
        numba.config.CACHE_DIR = os.path.join(tempfile.gettempdir(), f"paci_kernel_ab-{os.getuid()}",
                                              f"{alias}-{digest}")
        self.scenario = importlib.import_module(f"{alias}.scenario")
        self.watchdog = importlib.import_module(f"{alias}.watchdog")
        if not self.kernels.ready():
            raise SystemExit(f"{path}: the compiled kernel is unavailable: {self.kernels.compile_error}")

    def dogs(self, files: list[Path]) -> list[tuple[str, object, list]]:
        """(robot name, watchdog with the scenario's plan set, obstacles) per scenario file."""
        out = []
        for file in files:
            scenario = self.scenario.load_scenario(str(file))
            dog = self.watchdog.Watchdog(scenario.robot, self.watchdog.WatchdogSettings())
            dog.set_plan(scenario.plan)
            out.append((scenario.robot.name, dog, scenario.obstacles))
        return out


def decisions(verdict) -> list[tuple]:
    return [(o.collision, o.first_collision_time, tuple(o.at_risk_segments), o.min_separation)
            for o in verdict.obstacles]


def fastest_pair(fa, fb, calls: int) -> tuple[float, float]:
    """Fastest of `calls` for each, alternating a and b call by call (ms)."""
    fa(), fb()
    best_a = best_b = np.inf
    for _ in range(calls):
        start = time.perf_counter()
        fa()
        middle = time.perf_counter()
        fb()
        end = time.perf_counter()
        best_a, best_b = min(best_a, middle - start), min(best_b, end - middle)
    return best_a * 1e3, best_b * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tree_a")
    parser.add_argument("tree_b")
    parser.add_argument("--calls", type=int, default=9)
    parser.add_argument("--runs", type=int, default=3, help="passes over the corpus (each prints its table)")
    parser.add_argument("--name", default="kernel_ab", help="results file: out/diagnose/NAME.json")
    args = parser.parse_args()
    trees = Tree(args.tree_a, "tree_a"), Tree(args.tree_b, "tree_b")
    files = sorted(GENERATED.glob("*.yaml"))
    if not files:
        raise SystemExit(f"no scenarios in {GENERATED}: run bench/generate.py {GENERATED} --count 200 --seed 1")
    scenarios = list(zip(*(tree.dogs(files) for tree in trees), strict=True))
    runs = []
    for run in range(args.runs):
        spent: dict[str, list[tuple[float, float]]] = {}
        differ = 0
        for (robot, dog_a, obstacles_a), (_, dog_b, obstacles_b) in scenarios:
            for oa, ob in zip(obstacles_a, obstacles_b, strict=True):
                differ += decisions(dog_a.check([oa])) != decisions(dog_b.check([ob]))
                spent.setdefault(robot, []).append(fastest_pair(lambda d=dog_a, o=oa: d.check([o]),
                                                                lambda d=dog_b, o=ob: d.check([o]), args.calls))
            if len(obstacles_a) > 1:
                spent.setdefault(f"{robot}_all", []).append(fastest_pair(
                    lambda d=dog_a, o=obstacles_a: d.check(o), lambda d=dog_b, o=obstacles_b: d.check(o), args.calls))
        print(f"run {run + 1}: A = {args.tree_a}, B = {args.tree_b}; obstacles whose verdict differs: {differ}")
        print(f"  {'case':<10} {'n':>4} {'A sum':>8} {'B sum':>8} {'A p50':>7} {'B p50':>7} {'A p99':>7} {'B p99':>7} "
              f"{'B/A p50':>8}")
        table = {}
        for name, pairs in sorted(spent.items()):
            a, b = np.array(pairs).T
            table[name] = {"n": len(a), "a_sum_ms": float(a.sum()), "b_sum_ms": float(b.sum()),
                           "a_p50_ms": float(np.median(a)), "b_p50_ms": float(np.median(b)),
                           "a_p99_ms": float(np.percentile(a, 99)), "b_p99_ms": float(np.percentile(b, 99)),
                           "b_over_a_p50": float(np.median(b / a))}
            print(f"  {name:<10} {len(a):>4} {a.sum():>8.2f} {b.sum():>8.2f} {np.median(a):>7.3f} {np.median(b):>7.3f} "
                  f"{np.percentile(a, 99):>7.3f} {np.percentile(b, 99):>7.3f} {np.median(b / a):>8.3f}")
        runs.append({"verdicts_differing": differ, "cases": table})
    path = write(args.name, {"tree_a": args.tree_a, "tree_b": args.tree_b, "calls": args.calls, "runs": runs})
    print(f"written {path}")


if __name__ == "__main__":
    main()
