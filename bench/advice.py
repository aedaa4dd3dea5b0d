"""Speed advice: accuracy against the exact reference's per-scale labels, and cost beside a plain re-check.

Accuracy (targets of issue 30): never unsafe (no advised scale labelled colliding), the advice equals the
labelled safe speed scale in >= 90 %, and where only a slower scale is clear a positive scale is advised in
>= 2/3. Cost: per scenario, the best of REPEATS calls of a plain re-check (`Watchdog.check`, nominal) and of
the advice over the whole ladder (`complete`, as `check --json`) and stopping at the first clear scale (what
a switching logic needs), per obstacle; target: advice <= 2x a re-check. With --baseline REV, the advice module
as it was at git revision REV is timed too, in the same run (`baseline_*` columns: before/after side by side).

usage: .venv/bin/python bench/advice.py [DIR] [--out bench/results/advice.json] [--baseline REV]
       (DIR: test/scenarios/advice)
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
import types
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


def baseline_module(revision: str) -> types.ModuleType:
    """check/advice.py as it was at a git revision, as a module of its own (it imports the package as it is now)."""
    source = subprocess.run(["git", "-C", str(REPO), "show", f"{revision}:paci_watchdog/check/advice.py"],
                            check=True, capture_output=True, text=True).stdout
    module = types.ModuleType("paci_watchdog.check._advice_baseline")
    sys.modules[module.__name__] = module  # dataclasses look their module up
    exec(compile(source, f"advice.py@{revision}", "exec"), module.__dict__)
    return module


def run(folder: Path, baseline: types.ModuleType | None = None) -> dict:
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
        if baseline is not None:
            before = baseline.advise(dog, scenario.obstacles, ladder)
            rows[-1].update({
                "baseline_advised": before.safe_speed_scale,
                "baseline_clear": {repr(v.scale): v.clear for v in before.scales},
                "baseline_advice_ms": _best_ms(lambda o=obstacles, d=dog: baseline.advise(d, o, ladder)),
                "baseline_advice_first_clear_ms": _best_ms(lambda o=obstacles, d=dog: baseline.advise(
                    d, o, ladder, complete=False))})
    return summarise(rows, ladder)


def summarise(rows: list[dict], ladder: tuple[float, ...]) -> dict:
    slower = [r for r in rows if 0 < r["label"] < 1]
    timed = [k for k in ("recheck_ms", "advice_ms", "advice_first_clear_ms", "baseline_advice_ms",
                         "baseline_advice_first_clear_ms") if k in rows[0]]
    per_obstacle = {key: float(np.median([r[key] / r["obstacles"] for r in rows])) for key in timed}
    ratio = {key: float(np.median([r[key] / r["recheck_ms"] for r in rows])) for key in timed if key != "recheck_ms"}
    wrong_clear = sum(1 for r in rows for v in r["per_scale"].values() if v["clear"] and not v["label_clear"])
    return {"ladder": list(ladder), "scenarios": len(rows),
            "unsafe": sum(r["unsafe"] for r in rows),
            "equal": sum(r["advised"] == r["label"] for r in rows),
            "equal_fraction": sum(r["advised"] == r["label"] for r in rows) / len(rows),
            "only_slower_clear": len(slower), "only_slower_clear_positive": sum(r["advised"] > 0 for r in slower),
            "scales_judged_clear_but_labelled_colliding": wrong_clear,
            "per_obstacle_p50_ms": per_obstacle, "ratio_to_recheck_p50": ratio,
            "total_ms": {key: float(sum(r[key] for r in rows)) for key in timed},
            **({"baseline_same_advice": sum(r["advised"] == r["baseline_advised"] for r in rows),
                "baseline_same_per_scale_clear": sum(r["baseline_clear"] == {k: v["clear"] for k, v in
                                                                              r["per_scale"].items()} for r in rows)}
               if "baseline_advised" in rows[0] else {}),
            "rows": rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", nargs="?", default=str(REPO / "test" / "scenarios" / "advice"))
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "advice.json"))
    ap.add_argument("--baseline", help="git revision whose check/advice.py is timed beside (before/after)")
    args = ap.parse_args()
    result = run(Path(args.folder), baseline_module(args.baseline) if args.baseline else None)
    if args.baseline:
        result["baseline"] = args.baseline
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    shown = {k: v for k, v in result.items() if k != "rows"}
    print(json.dumps(shown, indent=1))


if __name__ == "__main__":
    main()
