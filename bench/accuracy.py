"""Accuracy on the labelled corpus: the paper method at resolutions 5-100 (8x8, 16x16) vs conservative.

usage: .venv/bin/python bench/accuracy.py     (writes bench/results/accuracy.json)
"""

from __future__ import annotations

import time

from common import load_corpus, score, write

from paci_watchdog.watchdog import Watchdog, WatchdogSettings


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


def main() -> None:
    scenarios, labels = load_corpus()
    rows = []
    start = time.perf_counter()
    for mesh in ((8, 8), (16, 16)):
        for resolution in (5, 10, 15, 20, 30, 50, 100):
            r = run(scenarios, labels, WatchdogSettings(method="paper", resolution=resolution, mesh=mesh))
            rows.append({"method": "paper", "resolution": resolution, "mesh": f"{mesh[0]}x{mesh[1]}", **r})
    rows.append({"method": "conservative", "resolution": "adaptive", "mesh": "-",
                 **run(scenarios, labels, WatchdogSettings())})
    print(f"{'method':<13} {'res':>8} {'mesh':>6} {'misses':>9} {'false al.':>9} {'near':>5} {'late':>5} "
          f"{'seg rec':>7} {'sweep ms':>9} {'check ms':>9}")
    for r in rows:
        print(f"{r['method']:<13} {r['resolution']!s:>8} {r['mesh']:>6} {r['misses']:>4}/{r['collisions']:<4} "
              f"{r['false_alarms']:>4}/{r['clear']:<4} {r['near_miss_alarms']:>5} {r['late_first']:>5} "
              f"{r['seg_recall']:>7.3f} {r['sweep_ms_mean']:>9.2f} {r['check_ms_mean']:>9.2f}")
    path = write("accuracy", {"corpus": "shared/scenarios", "rows": rows})
    print(f"({time.perf_counter() - start:.0f} s) written {path}")


if __name__ == "__main__":
    main()
