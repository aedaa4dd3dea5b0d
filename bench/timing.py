"""Speed of the cached re-check (issue targets), with the previous release's figures beside.

usage: .venv/bin/python -m bench.timing [--reference-scenarios N]     (writes bench/results/timing.json)
- UR5, 100-waypoint plan over 5 s, one person near / passing, ten people: sweep build and re-check
  distributions, the conservative method through the compiled kernel and through its numpy original
  (alternating blocks in the same run, so machine load spreads over both), and the paper method;
- per obstacle over the generated version-2 corpus (out/generated: every family, UR5 and Panda; made
  by bench/generate.py if missing) and the labelled corpus, per robot, kernel and numpy interleaved over
  the corpus (cold caches) and the kernel with each obstacle's checks back to back (a node's regime);
- the exact reference (bench/reference.py: coal distances on 2 ms steps) against ours, scenario by
  scenario in turns (`against_reference`): its time per obstacle against ours one obstacle at a time,
  and its time per scenario against ours checking the scenario's obstacles in one call (as the node
  does; the reference labels whole scenarios).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from bench.common import CORPUS, GENERATED, REPO, check_path, load_corpus, write
from paci_watchdog.check import kernels
from paci_watchdog.check.watchdog import Watchdog, WatchdogSettings
from paci_watchdog.core.obstacles import make_obstacle
from paci_watchdog.core.plan import make_plan
from paci_watchdog.tools.scenario import cached_robot

MODES = ("numpy", "kernel")
# the previous release (README of issue 12's first round: version-2 semantics, compiled narrow phase only)
PREVIOUS = {"near (collision)": "0.56 / 1.00", "passing (clear)": "0.41 / 0.82", "ten people": "2.9 / 4.2",
            "corpus ur5": "0.48 / 0.95", "corpus panda": "0.59 / 1.18", "build 100": "3.3"}


def smooth_plan(robot, waypoints: int = 100, duration: float = 5.0, seed: int = 0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, duration, waypoints)
    base = np.array([0.0, -1.2, 1.4, -1.0, -1.57, 0.0])
    amp = rng.uniform(0.3, 1.0, 6)
    phase = rng.uniform(0, np.pi, 6)
    q = base + amp * np.sin(2 * np.pi * t[:, None] / duration + phase)
    return make_plan(robot, robot.joint_names, t, q)


def person(offset_y: float, name: str = "person", speed: float = 1.2, duration: float = 5.0):
    """A 0.45 x 1.7 x 0.3 m person walking along x, predicted at 10 Hz with growing uncertainty."""
    t = np.arange(0.0, duration + 1e-9, 0.1)
    x = -2.5 + speed * t
    pos = np.column_stack([x, np.full_like(x, offset_y), np.full_like(x, 0.85)])
    return make_obstacle(name, 0.45, 1.7, 0.3, t, pos, growth_rate=0.05)


def summary(samples_ms) -> dict:
    a = np.asarray(samples_ms)
    return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max()),
            "n": len(a)}


def samples_ms(fn, repeat: int) -> list[float]:
    """fn's wall time (ms) `repeat` times in a row, after one warm-up call."""
    fn()
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - start) * 1e3)
    return samples


def distribution(fn, repeat: int) -> dict:
    return summary(samples_ms(fn, repeat))


def compared(fns, repeat: int, block: int = 25) -> dict:
    """Each fn in fns through either path, in alternating blocks: {mode: {"check": summary}}.

    fns: one callable, or several (each block then times every one of them once per repetition)."""
    fns = fns if isinstance(fns, (list, tuple)) else [fns]
    total: dict[str, list[float]] = {m: [] for m in MODES}
    for done in range(0, repeat, block):
        for mode in MODES:
            with check_path(mode):
                for fn in fns:
                    fn()  # warm
                for _ in range(min(block, repeat - done)):
                    for fn in fns:
                        start = time.perf_counter()
                        fn()
                        total[mode].append((time.perf_counter() - start) * 1e3)
    return {m: {"check": summary(total[m])} for m in MODES}


def back_to_back(fns, repeat: int) -> dict:
    """Each fn's compiled check `repeat` times in a row (after one warm-up call), as a node re-checks one
    cached sweep: {"check": summary over every call}. `compared` instead interleaves the whole corpus, so
    each call finds the caches holding other scenarios' sweeps."""
    samples: list[float] = []
    with check_path("kernel"):
        for fn in fns:
            samples += samples_ms(fn, repeat)
    return {"check": summary(samples)}


def ensure_generated(path: Path = GENERATED) -> Path:
    if not (path / "labels.json").exists():
        subprocess.run([sys.executable, "-m", "bench.generate", str(path), "--count", "200", "--seed", "1"], cwd=REPO,
                       check=True)
    return path


def reference_ms(path: Path) -> float:
    """Wall time (ms) of the exact reference labelling one scenario (its robot loaded beforehand)."""
    import reference

    data = reference.read(path)
    reference.robot_of(data, str(path.parent))  # load (and cache) the robot outside the timing
    start = time.perf_counter()
    reference.label_data(data, str(path.parent))
    return (time.perf_counter() - start) * 1e3


def against_reference(corpus: Path, scenarios: list, repeat: int) -> dict:
    """The exact reference and ours on the same scenarios, one scenario after the other: the reference
    labels it, then ours checks it (each obstacle alone, then all of them in one call, as the node does,
    `repeat` times in a row each: a node re-checks one cached sweep), before the next scenario. Timed in
    the same minute, so a machine whose speed drifts by tens of percent between minutes (this one) moves
    both alike; timing the reference in a phase of its own, minutes after ours, gave x611 and x846 in two
    runs of one afternoon."""
    exact: dict[str, float] = {}
    ours: dict[str, list[float]] = {}
    whole: dict[str, float] = {}
    names = [s.name for s in scenarios]
    with check_path("kernel"):
        for scenario in scenarios:
            name = scenario.name
            dog = Watchdog(scenario.robot, WatchdogSettings())
            dog.set_plan(scenario.plan)
            exact[name] = reference_ms(corpus / f"{name}.yaml")
            ours[name] = [float(np.median(samples_ms(lambda d=dog, o=o: d.check([o]), repeat)))
                          for o in scenario.obstacles]
            whole[name] = float(np.median(samples_ms(lambda d=dog, s=scenario: d.check(s.obstacles), repeat)))
    ratios = [exact[n] / sum(ours[n]) for n in names]  # per scenario: its reference time over its obstacles'
    return {
        "timed": "scenario by scenario in turns",  # (results files before this field: in a phase of its own)
        "scenarios": len(names), "obstacles": sum(len(ours[n]) for n in names),
        "reference_ms_per_obstacle_p50": float(np.median([exact[n] / len(ours[n]) for n in names])),
        "ours_ms_per_obstacle_p50": float(np.median([v for n in names for v in ours[n]])),
        "speedup_of_totals": sum(exact.values()) / sum(sum(v) for v in ours.values()),
        "speedup_per_scenario": {"p50": float(np.median(ratios)), "min": float(np.min(ratios)),
                                 "max": float(np.max(ratios))},
        # the reference labels a whole scenario; the node checks all its obstacles in one call
        "ours_ms_per_scenario_p50": float(np.median(list(whole.values()))),
        "speedup_of_totals_whole_scenarios": sum(exact.values()) / sum(whole.values())}


def corpus_per_obstacle(corpus: Path, repeat: int, reference_count: int) -> dict:
    """Re-check of one obstacle at a time, per robot, kernel and numpy; and the exact reference on the
    first reference_count scenarios: its time per obstacle over ours, scenario by scenario."""
    scenarios, _ = load_corpus(corpus)
    by_robot: dict[str, list] = defaultdict(list)
    for scenario in scenarios:
        dog = Watchdog(scenario.robot, WatchdogSettings())
        dog.set_plan(scenario.plan)
        for obstacle in scenario.obstacles:
            by_robot[scenario.robot.name].append(lambda d=dog, o=obstacle: d.check([o]))
    result: dict = {}
    for robot, fns in by_robot.items():
        both = compared(fns, repeat, block=5)
        again = back_to_back(fns, repeat)
        result[robot] = {"obstacles": len(fns), "numpy": both["numpy"], "kernel": both["kernel"],
                         "kernel_back_to_back": again["check"]}
    if reference_count:
        chosen = sorted(scenarios, key=lambda s: s.name)[:reference_count]
        result["exact_reference"] = against_reference(corpus, chosen, repeat)
    return result


def _cell(r: dict) -> str:
    return f"{r['p50_ms']:.3f} / {r['p99_ms']:.3f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference-scenarios", type=int, default=200,
                        help="scenarios of the generated corpus also timed through the exact reference (0: none)")
    parser.add_argument("--repeat", type=int, default=400)
    args = parser.parse_args()
    if not kernels.ready():
        raise SystemExit(f"the compiled kernel is unavailable: {kernels.compile_error}")
    robot = cached_robot("ur5", None, ())
    plan = smooth_plan(robot)
    cases = {"near (collision)": [person(0.3)], "passing (clear)": [person(1.2)],
             "ten people": [person(0.3 + 0.25 * i, f"p{i}") for i in range(10)]}
    rows = []
    for method, settings in (("conservative", WatchdogSettings()),
                             ("paper r=15 8x8", WatchdogSettings(method="paper", resolution=15)),
                             ("paper r=50 8x8", WatchdogSettings(method="paper", resolution=50))):
        dog = Watchdog(robot, settings)
        build = distribution(lambda dog=dog: dog.set_plan(plan), 50)
        dog.set_plan(plan)
        row = {"method": method, "resolution": dog.resolution, "sweep_build": build}
        if hasattr(dog.sweep, "nbytes"):
            row["sweep_bytes"] = dog.sweep.nbytes
        else:
            row["sweep_bytes"] = int(dog.sweep.points.nbytes + dog.sweep.sorted_keys.nbytes * 3)
        for label, obstacles in cases.items():
            verdict = dog.check(obstacles)
            if method == "conservative":
                both = compared(lambda obs=obstacles, dog=dog: dog.check(obs), args.repeat)
                row[label] = {**both["kernel"]["check"], "collision": verdict.collision,
                              "by_path": {m: both[m] for m in MODES}}
            else:
                row[label] = {**distribution(lambda obs=obstacles, dog=dog: dog.check(obs), 60),
                              "collision": verdict.collision}
        rows.append(row)
    generated = corpus_per_obstacle(ensure_generated(), 20, args.reference_scenarios)
    labelled = corpus_per_obstacle(CORPUS, 20, 0)
    print("UR5, 100-waypoint plan over 5 s (targets: re-check per obstacle p50 <= 0.2 ms, p99 <= 0.5 ms; "
          "ten people p50 <= 1 ms; build of a 100-waypoint plan <= 2 ms)")
    print(f"{'method':<16} {'res':>5} {'build p50':>9} {'near p50/p99':>14} {'clear p50/p99':>14} "
          f"{'ten p50/p99':>14} {'sweep KiB':>9}")
    for r in rows:
        near, clear, ten = (f"{r[key]['p50_ms']:.2f}/{r[key]['p99_ms']:.2f}" for key in cases)
        print(f"{r['method']:<16} {r['resolution']:>5} {r['sweep_build']['p50_ms']:>9.2f} {near:>14} {clear:>14} "
              f"{ten:>14} {r['sweep_bytes'] / 1024:>9.0f}")
    print(f"{'  previous':<16} {'':>5} {PREVIOUS['build 100']:>9} "
          + " ".join(f"{PREVIOUS[key].replace(' ', ''):>14}" for key in cases))
    print("conservative re-check p50 / p99 ms: compiled kernel | numpy original (same run) | previous release")
    for label in cases:
        both = rows[0][label]["by_path"]
        print(f"  {label:<26} {_cell(both['kernel']['check'])} | {_cell(both['numpy']['check'])} | {PREVIOUS[label]}")
    for name, corpus in (("generated", generated), ("labelled", labelled)):
        for robot_name, result in corpus.items():
            if robot_name == "exact_reference":
                continue
            print(f"  {name} corpus, {robot_name:<10} {_cell(result['kernel']['check'])} | "
                  f"{_cell(result['numpy']['check'])} | {PREVIOUS.get(f'corpus {robot_name}', '-')}   "
                  f"({result['obstacles']} obstacles, one at a time)")
            print(f"  {name} corpus, {robot_name:<10} {_cell(result['kernel_back_to_back'])} compiled, each obstacle's "
                  "checks back to back (as a node re-checks one sweep)")
    exact = generated.get("exact_reference")
    if exact:
        print(f"exact reference on {exact['scenarios']} generated scenarios ({exact['obstacles']} obstacles), each "
              f"scenario's reference and ours in turn: {exact['reference_ms_per_obstacle_p50']:.1f} ms per obstacle "
              f"(p50) against {exact['ours_ms_per_obstacle_p50']:.3f} ms (each obstacle's checks back to back): "
              f"x{exact['speedup_of_totals']:.0f} in total, per scenario x{exact['speedup_per_scenario']['p50']:.0f} "
              f"p50 (x{exact['speedup_per_scenario']['min']:.0f}-x{exact['speedup_per_scenario']['max']:.0f}); "
              "target x1000")
        print(f"  the same scenarios checked whole (all their obstacles in one call, as the node does; the reference "
              f"labels whole scenarios): {exact['ours_ms_per_scenario_p50']:.3f} ms per scenario (p50), "
              f"x{exact['speedup_of_totals_whole_scenarios']:.0f} in total")
    path = write("timing", {"plan": "UR5, 100 waypoints, 5 s", "rows": rows, "previous": PREVIOUS,
                            "corpus_per_obstacle": labelled, "generated_per_obstacle": generated})
    print(f"written {path}")


if __name__ == "__main__":
    main()
