"""Sweep build (Watchdog.set_plan, conservative method) of today's package against an older revision's.

usage: .venv/bin/python -m bench.sweep_build [--old-rev REV | --old-tree DIR] [--repeat N] [--waypoints 100 1000 10000]
       (writes bench/results/sweep_build.json)

Both packages are loaded into one process (the old one from `git archive REV paci_watchdog`, imported
under another name) and timed in alternation, repetition by repetition, so that the load of a shared
machine spreads over both. Plans: UR5, the corpus' 20-point plan (s101_0002_ur5_time_shift) and
bench/timing.py's smooth_plan with n waypoints over n * 0.05 s. Every field of both sweeps is
compared: the largest difference is reported (the build must not change them beyond rounding).

The old build's large matrix products run on OpenBLAS's threads: on a loaded machine their spinning
slows down whatever runs next, the new build included. OPENBLAS_NUM_THREADS=1 takes that out of both.
"""

from __future__ import annotations

import argparse
import importlib
import subprocess
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

import numpy as np

from bench.common import REPO, load_tree, write
from bench.timing import smooth_plan
from paci_watchdog.check.watchdog import Watchdog, WatchdogSettings
from paci_watchdog.tools.scenario import cached_robot, load_scenario

FIELDS = ("slab_start", "slab_end", "slab_segment", "a", "b", "radius", "sphere_centre", "sphere_radius",
          "motion_bound", "half_axis", "robot_centre", "robot_radius", "boundaries", "block_first", "block_count",
          "block_centre", "block_radius", "block_start", "block_end")
CORPUS_PLAN = REPO / "test" / "scenarios" / "s101_0002_ur5_time_shift.yaml"


def old_package(rev: str, where: Path) -> str:
    """paci_watchdog at `rev`, importable as paci_watchdog_old beside today's package."""
    name = "paci_watchdog_old"
    archive = subprocess.run(["git", "archive", rev, "paci_watchdog"], cwd=REPO, check=True,
                             capture_output=True).stdout
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(where, filter="data")
    load_tree(str(where), name)
    return name


def timed(dog, plan, samples: list[float]) -> None:
    start = time.perf_counter()
    dog.set_plan(plan)
    samples.append((time.perf_counter() - start) * 1e3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--old-rev", default="main")
    parser.add_argument("--old-tree", type=Path, help="the old package from this source tree instead of --old-rev "
                        "(e.g. a `git archive` extracted where git is not: a tree copied out of the repository)")
    parser.add_argument("--repeat", type=int, default=200, help="repetitions (a tenth past 5000 slabs)")
    parser.add_argument("--waypoints", type=int, nargs="*", default=[100, 1000, 10000])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        old = "paci_watchdog_old"
        if args.old_tree:
            load_tree(str(args.old_tree.resolve()), old)
        else:
            old_package(args.old_rev, Path(tmp))
        old_scenario = importlib.import_module(f"{old}.scenario")
        old_watchdog = importlib.import_module(f"{old}.watchdog")
        robot, old_robot = cached_robot("ur5", None, ()), old_scenario.cached_robot("ur5", None, ())
        cases = [(f"corpus {CORPUS_PLAN.stem}", load_scenario(str(CORPUS_PLAN)).plan,
                  old_scenario.load_scenario(str(CORPUS_PLAN)).plan)]
        old_plans = importlib.import_module(f"{old}.plan")
        for n in args.waypoints:
            new_plan = smooth_plan(robot, n, duration=n * 0.05)
            old_plan = old_plans.make_plan(old_robot, old_robot.joint_names, new_plan.times, new_plan.positions)
            cases.append((f"{n} waypoints", new_plan, old_plan))
        rows = []
        for label, new_plan, old_plan in cases:
            new_dog, old_dog = (Watchdog(robot, WatchdogSettings()),
                                old_watchdog.Watchdog(old_robot, old_watchdog.WatchdogSettings()))
            new_dog.set_plan(new_plan)
            old_dog.set_plan(old_plan)
            worst = 0.0
            for name in FIELDS:
                got, want = getattr(new_dog.sweep, name), getattr(old_dog.sweep, name)
                if got.shape != want.shape:
                    raise SystemExit(f"{label}: {name} has shape {got.shape}, the old build {want.shape}")
                worst = max(worst, float(np.abs(got - want).max(initial=0.0)))
            repeat = args.repeat if new_dog.resolution < 5000 else max(args.repeat // 10, 10)
            samples: dict[str, list[float]] = {"old": [], "new": []}
            for _ in range(repeat):
                timed(old_dog, old_plan, samples["old"])
                timed(new_dog, new_plan, samples["new"])
            row = {"plan": label, "slabs": len(new_dog.sweep.slab_start), "repeat": repeat, "max_difference": worst}
            for key, values in samples.items():
                row[key] = {f"p{q}_ms": float(np.percentile(values, q)) for q in (10, 50, 90)}
            rows.append(row)
            print(f"{label:<40} {row['slabs']:>6} slabs  old p50 {row['old']['p50_ms']:8.2f} ms "
                  f"(p10-p90 {row['old']['p10_ms']:.2f}-{row['old']['p90_ms']:.2f})  new p50 "
                  f"{row['new']['p50_ms']:7.2f} ms (p10-p90 {row['new']['p10_ms']:.2f}-{row['new']['p90_ms']:.2f})"
                  f"  x{row['old']['p50_ms'] / row['new']['p50_ms']:.1f}  max |diff| {worst:.1e}  n={repeat}")
    path = write("sweep_build", {"old_rev": str(args.old_tree) if args.old_tree else args.old_rev, "rows": rows})
    print(f"written {path}")


if __name__ == "__main__":
    main()
