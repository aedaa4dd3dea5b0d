"""Accuracy against the labels: the paper method (resolutions 5-100, 8x8 and 16x16), the conservative
method, and the baseline users would pick instead: exact geometry at the plan's waypoints only
("multiple interference detection", what a plan re-check at the waypoints does).

usage: .venv/bin/python -m bench.accuracy [CORPUS_DIR ...] [--name accuracy]   (default: test/scenarios and,
when generated, out/generated; writes bench/results/NAME.json)
       .venv/bin/python -m bench.accuracy out/gen_arms --name accuracy_generated_arms
Every corpus is scored as a whole, per family (the scenario name's last word: normal, time_shift,
standing, static_robot, spline, overshoot, approach, short_horizon, sizes, moving, wrap, advice) and per
robot (the model the scenario names, as the product loads it). Scenarios the product's loader rejects
are left out of the scores and counted per family. The labels of a corpus with
`execution` blocks (test/scenarios/live) are in executed wall time: that corpus is for live tests, not
for this offline check.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from types import SimpleNamespace

from bench.common import CORPUS, GENERATED, family, family_cell, load_corpus, score, score_by_family, write
from bench.reference import label_data, read, waypoint_times
from paci_watchdog.check import kernels
from paci_watchdog.check.watchdog import Watchdog, WatchdogSettings

RESOLUTIONS = (5, 10, 15, 20, 30, 50, 100)


def score_by_robot(verdicts: dict, labels: dict, robots: dict[str, str]) -> dict:
    """score() for each robot's scenarios separately: robot -> score (plus `scenarios`); robots: scenario -> model."""
    groups: dict[str, dict] = {}
    for name, expected in labels.items():
        groups.setdefault(robots[name], {})[name] = expected
    return {robot: {"scenarios": len(group), **score(verdicts, group)} for robot, group in sorted(groups.items())}


def run(scenarios, labels, settings: WatchdogSettings) -> dict:
    verdicts, sweep_ms, check_ms = {}, [], []
    for sc in scenarios:
        dog = Watchdog(sc.robot, settings)
        dog.set_plan(sc.plan)
        v = dog.check(sc.obstacles)
        sweep_ms.append(dog.sweep_ms)
        check_ms.append(v.check_ms)
        verdicts[sc.name] = {o.id: o for o in v.obstacles}
    out = score(verdicts, labels)
    out.update({"sweep_ms_mean": sum(sweep_ms) / len(sweep_ms), "check_ms_mean": sum(check_ms) / len(check_ms),
                "families": score_by_family(verdicts, labels),
                "robots": score_by_robot(verdicts, labels, {sc.name: sc.robot.name for sc in scenarios})})
    return out


def run_waypoints(corpus: Path, labels, robots: dict[str, str]) -> dict:
    """Exact geometry (the reference's) at the window's start and the plan's points only."""
    verdicts, ms = {}, []
    for name in labels:
        data = read(corpus / f"{name}.yaml")
        start = time.perf_counter()
        found = label_data(data, str(corpus), check_times=waypoint_times(data))
        ms.append((time.perf_counter() - start) * 1e3)
        verdicts[name] = {o["id"]: SimpleNamespace(collision=o["collision"],
                                                   first_collision_time=o["first_collision_time"],
                                                   at_risk_segments=o["at_risk_segments"]) for o in found}
    out = score(verdicts, labels)
    out.update({"sweep_ms_mean": 0.0, "check_ms_mean": sum(ms) / len(ms), "families": score_by_family(verdicts,
                                                                                                     labels),
                "robots": score_by_robot(verdicts, labels, robots)})
    return out


def table(corpus: Path) -> tuple[list[dict], dict]:
    """(rows, {family: scenarios the product's loader rejected})."""
    scenarios, labels, rejected = load_corpus(corpus, skip_unloadable=True)
    unloaded: dict[str, int] = {}
    for name in rejected:
        unloaded[family(name)] = unloaded.get(family(name), 0) + 1
    labels = {n: v for n, v in labels.items() if n not in set(rejected)}
    rows = []
    for mesh in ((8, 8), (16, 16)):
        for resolution in RESOLUTIONS:
            r = run(scenarios, labels, WatchdogSettings(method="paper", resolution=resolution, mesh=mesh))
            rows.append({"method": "paper", "resolution": resolution, "mesh": f"{mesh[0]}x{mesh[1]}", **r})
    robots = {sc.name: sc.robot.name for sc in scenarios}
    rows.append({"method": "waypoints", "resolution": "plan", "mesh": "exact",
                 **run_waypoints(corpus, labels, robots)})
    rows.append({"method": "conservative", "resolution": "adaptive", "mesh": "-",
                 **run(scenarios, labels, WatchdogSettings())})
    return rows, unloaded


FAMILY_METHODS = (("conservative", "adaptive", "-"), ("waypoints", "plan", "exact"), ("paper", 100, "16x16"),
                  ("paper", 20, "16x16"))


def show_families(rows: list[dict], unloaded: dict, by: str = "families") -> None:
    """A row per family (or, by="robots", per robot): its counts, then misses, false alarms and late first times
    of the main methods."""
    picked = [next(r for r in rows if (r["method"], r["resolution"], r["mesh"]) == m) for m in FAMILY_METHODS]
    heads = [f"{m[0][:5]} {m[1]}" if m[0] == "paper" else m[0] for m in FAMILY_METHODS]
    print(f"per {by[:-1] if by == 'robots' else 'family'}: misses/labelled collisions  false alarms/clear  "
          "(seg recall) late")
    print(f"{by[:-1] if by == 'robots' else 'family':<14} {'scen.':>5} {'unld':>4} "
          + " ".join(f"{h:>28}" for h in heads))
    unloaded = unloaded if by == "families" else {}  # rejected files are counted by family only
    for group in sorted(set(picked[0][by]) | set(unloaded)):
        cells = [family_cell(r[by].get(group), "{m} {f} ({r})") + (f" {r[by][group]['late_first']}"
                                                                    if group in r[by] else "") for r in picked]
        count = picked[0][by].get(group, {}).get("scenarios", 0)
        print(f"{group:<14} {count:>5} {unloaded.get(group, 0):>4} " + " ".join(f"{c:>28}" for c in cells))


def show(name: str, rows: list[dict]) -> None:
    print(f"\n{name}: misses / labelled collisions, false alarms / clear obstacles (min_distance > 0.05 m)")
    print(f"{'method':<13} {'res':>8} {'mesh':>6} {'misses':>9} {'false al.':>9} {'near':>5} {'late':>5} "
          f"{'seg rec':>7} {'t err mean':>10} {'sweep ms':>9} {'check ms':>9}")
    for r in rows:
        err = "-" if r["first_time_error_mean"] is None else f"{r['first_time_error_mean']:+.3f}"
        print(f"{r['method']:<13} {r['resolution']!s:>8} {r['mesh']:>6} {r['misses']:>4}/{r['collisions']:<4} "
              f"{r['false_alarms']:>4}/{r['clear']:<4} {r['near_miss_alarms']:>5} {r['late_first']:>5} "
              f"{r['seg_recall']:>7.3f} {err:>10} {r['sweep_ms_mean']:>9.2f} {r['check_ms_mean']:>9.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("corpora", nargs="*", help="corpus folders (default: test/scenarios, out/generated if made)")
    ap.add_argument("--name", default="accuracy", help="results file bench/results/NAME.json (default accuracy)")
    args = ap.parse_args()
    corpora = [Path(p) for p in args.corpora] or [CORPUS] + ([GENERATED] if (GENERATED / "labels.json").exists()
                                                             else [])
    kernels.ready()  # load (or compile) the kernel before anything is timed
    start = time.perf_counter()
    results, rejected = {}, {}
    for corpus in corpora:
        rows, unloaded = table(corpus)
        show(str(corpus), rows)
        show_families(rows, unloaded)
        show_families(rows, unloaded, by="robots")
        results[corpus.name] = rows
        rejected[corpus.name] = unloaded
    path = write(args.name, {"corpora": results, "unloaded": rejected})
    print(f"\n({time.perf_counter() - start:.0f} s) written {path}")


if __name__ == "__main__":
    main()
