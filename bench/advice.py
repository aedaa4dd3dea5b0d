"""Speed advice: accuracy against the exact reference's per-scale labels, and cost beside a plain re-check.

Accuracy (targets of issue 30): never unsafe (no advised scale labelled colliding), the advice equals the
labelled safe speed scale in >= 90 %, and where only a slower scale is clear a positive scale is advised in
>= 2/3. Cost: per scenario, the best of REPEATS calls of a plain re-check (`Watchdog.check`, nominal) and of
the advice over the whole ladder (`complete`, as `check --json`) and stopping at the first clear scale (what
a switching logic needs), per obstacle; target: advice <= 2x a re-check.

usage: .venv/bin/python bench/advice.py [DIR] [--out bench/results/advice.json]   (DIR: test/scenarios/advice)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from paci_watchdog.check import advice, kernels
from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.tools.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]
REPEATS = 200


def _best_ms(call, repeats: int = REPEATS) -> float:
    call()
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        best = min(best, time.perf_counter() - start)
    return best * 1e3


def run(folder: Path) -> dict:
    labels = json.loads((folder / "advice.json").read_text())
    ladder = tuple(labels["ladder"])
    kernels.ready()
    rows = []
    for name in sorted(labels["scenarios"]):
        truth = labels["scenarios"][name]
        scenario = load_scenario(str(folder / f"{name}.yaml"))
        dog = Watchdog(scenario.robot)
        dog.set_plan(scenario.plan)
        found = advice.advise(dog, scenario.obstacles, ladder)
        safe = found.safe_speed_scale
        per_scale = {repr(v.scale): {"clear": v.clear, "label_clear": truth["per_scale"][repr(v.scale)]["clear"],
                                     "min_separation": v.min_separation,
                                     "label_min_distance": truth["per_scale"][repr(v.scale)]["min_distance"]}
                     for v in found.scales}
        obstacles = scenario.obstacles
        rows.append({"scenario": name, "obstacles": len(obstacles), "label": truth["safe_speed_scale"],
                     "advised": safe, "unsafe": safe >= 0 and not truth["per_scale"][repr(safe)]["clear"],
                     "per_scale": per_scale,
                     "recheck_ms": _best_ms(lambda o=obstacles, d=dog: d.check(o)),
                     "advice_ms": _best_ms(lambda o=obstacles, d=dog: advice.advise(d, o, ladder)),
                     "advice_first_clear_ms": _best_ms(lambda o=obstacles, d=dog: advice.advise(d, o, ladder,
                                                                                       complete=False))})
    return summarise(rows, ladder)


def summarise(rows: list[dict], ladder: tuple[float, ...]) -> dict:
    slower = [r for r in rows if 0 < r["label"] < 1]
    per_obstacle = {key: float(np.median([r[key] / r["obstacles"] for r in rows]))
                    for key in ("recheck_ms", "advice_ms", "advice_first_clear_ms")}
    ratio = {key: float(np.median([r[key] / r["recheck_ms"] for r in rows]))
             for key in ("advice_ms", "advice_first_clear_ms")}
    wrong_clear = sum(1 for r in rows for v in r["per_scale"].values() if v["clear"] and not v["label_clear"])
    return {"ladder": list(ladder), "scenarios": len(rows),
            "unsafe": sum(r["unsafe"] for r in rows),
            "equal": sum(r["advised"] == r["label"] for r in rows),
            "equal_fraction": sum(r["advised"] == r["label"] for r in rows) / len(rows),
            "only_slower_clear": len(slower), "only_slower_clear_positive": sum(r["advised"] > 0 for r in slower),
            "scales_judged_clear_but_labelled_colliding": wrong_clear,
            "per_obstacle_p50_ms": per_obstacle, "ratio_to_recheck_p50": ratio,
            "total_ms": {key: float(sum(r[key] for r in rows))
                         for key in ("recheck_ms", "advice_ms", "advice_first_clear_ms")},
            "rows": rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", nargs="?", default=str(REPO / "test" / "scenarios" / "advice"))
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "advice.json"))
    args = ap.parse_args()
    result = run(Path(args.folder))
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    shown = {k: v for k, v in result.items() if k != "rows"}
    print(json.dumps(shown, indent=1))


if __name__ == "__main__":
    main()
