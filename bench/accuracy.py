"""Accuracy against the labels: the paper method (resolutions 5-100, 8x8 and 16x16), the conservative
method, and the baseline users would pick instead: exact geometry at the plan's waypoints only
("multiple interference detection", what a plan re-check at the waypoints does).

usage: .venv/bin/python bench/accuracy.py [CORPUS_DIR ...]   (default: ../shared/scenarios and, when
generated, out/generated; writes bench/results/accuracy.json)
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from types import SimpleNamespace

from common import CORPUS, GENERATED, load_corpus, score, write
from reference import label_loaded

from paci_watchdog.watchdog import Watchdog, WatchdogSettings

RESOLUTIONS = (5, 10, 15, 20, 30, 50, 100)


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
    out.update({"sweep_ms_mean": sum(sweep_ms) / len(sweep_ms), "check_ms_mean": sum(check_ms) / len(check_ms)})
    return out


def run_waypoints(scenarios, labels) -> dict:
    verdicts, ms = {}, []
    for sc in scenarios:
        start = time.perf_counter()
        found = label_loaded(sc, waypoints_only=True)
        ms.append((time.perf_counter() - start) * 1e3)
        verdicts[sc.name] = {o["id"]: SimpleNamespace(collision=o["collision"],
                                                      first_collision_time=o["first_collision_time"],
                                                      at_risk_segments=o["at_risk_segments"]) for o in found}
    out = score(verdicts, labels)
    out.update({"sweep_ms_mean": 0.0, "check_ms_mean": sum(ms) / len(ms)})
    return out


def table(corpus: Path) -> list[dict]:
    scenarios, labels = load_corpus(corpus)
    rows = []
    for mesh in ((8, 8), (16, 16)):
        for resolution in RESOLUTIONS:
            r = run(scenarios, labels, WatchdogSettings(method="paper", resolution=resolution, mesh=mesh))
            rows.append({"method": "paper", "resolution": resolution, "mesh": f"{mesh[0]}x{mesh[1]}", **r})
    rows.append({"method": "waypoints", "resolution": "plan", "mesh": "exact", **run_waypoints(scenarios, labels)})
    rows.append({"method": "conservative", "resolution": "adaptive", "mesh": "-",
                 **run(scenarios, labels, WatchdogSettings())})
    return rows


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
    corpora = [Path(p) for p in sys.argv[1:]] or [CORPUS] + ([GENERATED] if (GENERATED / "labels.json").exists()
                                                            else [])
    start = time.perf_counter()
    results = {}
    for corpus in corpora:
        rows = table(corpus)
        show(str(corpus), rows)
        results[corpus.name] = rows
    path = write("accuracy", {"corpora": results})
    print(f"\n({time.perf_counter() - start:.0f} s) written {path}")


if __name__ == "__main__":
    main()
