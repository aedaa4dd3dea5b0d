"""Speed advice: accuracy against the exact reference's per-scale labels, and cost beside a plain re-check.

Accuracy (targets of issue 30): never unsafe (no advised scale labelled colliding), the advice equals the
labelled safe speed scale in >= 90 %, and where only a slower scale is clear a positive scale is advised in
>= 2/3. Cost: per scenario, the best of REPEATS calls of a plain re-check (`Watchdog.check`, nominal) and of
the advice over the whole ladder (`complete`, as `check --json`) and stopping at the first clear scale (what
a switching logic needs), per obstacle; target: advice <= 2x a re-check. With --baseline REV, the advice module
as it was at git revision REV is timed too, in the same run (`baseline_*` columns: before/after side by side). Only
check/advice.py is taken from REV: it runs over today's kernels and conservative.py (their entries it calls are
kept for it), so a cut made there speeds up both columns and the pair understates it (for the whole of REV, run
this file from a checkout of REV).

--live: the node's side. Per scenario, a check every LIVE_STEP s (joint_states at 100 Hz) over the plan's window with
the progress moving as measured (a `Timing` from the measured progress, the session's defaults of min_speed_scale,
timing_tolerance and speed_change_time), each check's advice once (complete=False, as session/advice.py asks it)
beside `Watchdog.check` with the same Timing, and with --baseline the old module's advice at the same Timing, the
three in turns (their order rotating per check). Not best-of-N: every check's times differ, which is the point (the
stop's held slabs change with the progress). Also per check: the advice equal to the baseline's or not.

usage: .venv/bin/python bench/advice.py [DIR ...] [--out bench/results/advice.json] [--baseline REV]
       .venv/bin/python bench/advice.py --live [DIR] [--out bench/results/advice_live.json] [--baseline REV]
       (DIR: test/scenarios/advice)
The generated result (bench/results/advice_generated.json) is 400 crossings, four seeds of 100:
  for s in 30 31 32 33; do .venv/bin/python -m bench.generate --advice out/advice_crossings/seed$s --count 100 \
      --seed $s; done
  .venv/bin/python -m bench.advice out/advice_crossings/seed3{0,1,2,3} --out bench/results/advice_generated.json \
      --baseline 967cb94
"""

from __future__ import annotations

import argparse
import functools
import json
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np

from paci_watchdog.check import advice, kernels
from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.core.settings import SessionConfig
from paci_watchdog.core.timing import Timing
from paci_watchdog.tools.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]
REPEATS = 200
LIVE_STEP = 0.01  # s between checks (joint_states at 100 Hz)
LIVE_AGE = 0.004  # s: how old the joint_states sample is at the check
LIVE_SPREAD = 0.01  # s: the measured progress interval's half width (about the tracker's sample step)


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


def run(folders: list[Path], baseline: types.ModuleType | None = None) -> dict:
    """Every scenario of the folders (one ladder), summed; with several folders their accuracy apart too
    (`by_folder`: a set of 100 is a small sample of the "only a slower scale is clear" cases)."""
    rows, ladder, by_folder = [], None, {}
    for folder in folders:
        labels = json.loads((folder / "advice.json").read_text())
        if ladder is not None and tuple(labels["ladder"]) != ladder:
            raise SystemExit(f"{folder}: ladder {labels['ladder']} is not the first folder's {list(ladder)}")
        ladder = tuple(labels["ladder"])
        mine = _run_folder(folder, labels, ladder, baseline)
        by_folder[str(folder)] = {k: v for k, v in summarise(mine, ladder).items()
                                  if k in ("scenarios", "unsafe", "equal", "only_slower_clear",
                                           "only_slower_clear_positive")}
        rows += mine
    assert ladder is not None
    return {**summarise(rows, ladder), **({"by_folder": by_folder} if len(folders) > 1 else {})}


def _run_folder(folder: Path, labels: dict, ladder: tuple[float, ...],
                baseline: types.ModuleType | None) -> list[dict]:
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
    return rows


def live_timings(window: tuple[float, float], config: SessionConfig, step: float = LIVE_STEP) -> list[Timing]:
    """The node's Timing at each check over the window: the robot on schedule, measured LIVE_AGE before the check,
    its progress known to within LIVE_SPREAD (session/execution.py's Timing from the tracker's interval)."""
    out = []
    for now in np.arange(window[0], window[1], step):
        at = float(now) - LIVE_AGE
        lo = min(max(at - LIVE_SPREAD, window[0]), window[1])
        hi = min(max(at + LIVE_SPREAD, window[0]), window[1])
        out.append(Timing(float(now), lo, hi, config.min_speed_scale, config.timing_tolerance, at))
    return out


def _timed(call) -> tuple[float, object]:
    start = time.perf_counter()
    result = call()
    return (time.perf_counter() - start) * 1e3, result


def _live_rows(name: str, dog: Watchdog, obstacles: list, ladder: tuple[float, ...], change: float,
               baseline: types.ModuleType | None, timings: list[Timing]) -> list[dict]:
    """One scenario's checks: the re-check, the advice (and the baseline's) per Timing, in rotating order."""
    calls = {"recheck": lambda t: dog.check(obstacles, t),
             "advice": lambda t: advice.advise(dog, obstacles, ladder, t, change, complete=False)}
    if baseline is not None:
        calls["baseline_advice"] = lambda t: baseline.advise(dog, obstacles, ladder, t, change, complete=False)
    for c in calls.values():  # warm: compiled inputs of the plan's sweep, first calls
        c(timings[0])
    order, rows = list(calls), []
    for i, timing in enumerate(timings):
        turn = order[i % len(order):] + order[:i % len(order)]
        found = {key: _timed(functools.partial(calls[key], timing)) for key in turn}
        row = {"scenario": name, "obstacles": len(obstacles), "now": timing.now,
               "flagged": found["recheck"][1].collision, **{f"{k}_ms": found[k][0] for k in calls}}
        if baseline is not None:
            now_, before = found["advice"][1], found["baseline_advice"][1]
            row["same_as_baseline"] = (now_.safe_speed_scale == before.safe_speed_scale
                                       and [v.clear for v in now_.scales] == [v.clear for v in before.scales])
        rows.append(row)
    return rows


def live(folder: Path, baseline: types.ModuleType | None = None, step: float = LIVE_STEP) -> dict:
    """advise() per check with the progress moving (the node's path: complete=False, the session's timing) beside
    Watchdog.check at the same Timing, and the baseline's advise; medians per obstacle over every check and over
    the flagged ones (the node advises only those: a clear check advises 1 without the ladder)."""
    labels = json.loads((folder / "advice.json").read_text())
    ladder = tuple(labels["ladder"])
    config = SessionConfig()
    change = config.speed_change_time
    kernels.ready()
    rows = []
    for name in sorted(labels["scenarios"]):
        scenario = load_scenario(str(folder / f"{name}.yaml"))
        dog = Watchdog(scenario.robot)
        dog.set_plan(scenario.plan)
        rows.extend(_live_rows(name, dog, scenario.obstacles, ladder, change, baseline,
                               live_timings(scenario.plan.window, config, step)))
    timed = [k for k in ("recheck_ms", "advice_ms", "baseline_advice_ms") if k in rows[0]]

    def stats(subset: list[dict]) -> dict:
        if not subset:
            return {"checks": 0}
        return {"checks": len(subset),
                "per_obstacle_p50_ms": {k: float(np.median([r[k] / r["obstacles"] for r in subset])) for k in timed},
                "per_obstacle_p90_ms": {k: float(np.percentile([r[k] / r["obstacles"] for r in subset], 90))
                                        for k in timed},
                "ratio_to_recheck_p50": {k: float(np.median([r[k] / r["recheck_ms"] for r in subset]))
                                         for k in timed if k != "recheck_ms"},
                "total_ms": {k: float(sum(r[k] for r in subset)) for k in timed}}

    out = {"ladder": list(ladder), "scenarios": len(labels["scenarios"]), "step_s": step,
           "speed_change_time": change, "min_speed_scale": config.min_speed_scale,
           "timing_tolerance": config.timing_tolerance, "all": stats(rows),
           "flagged": stats([r for r in rows if r["flagged"]])}
    if baseline is not None:
        out["same_as_baseline"] = sum(r["same_as_baseline"] for r in rows)
    return out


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
    ap.add_argument("folders", nargs="*", default=[str(REPO / "test" / "scenarios" / "advice")],
                    help="scenario folders with their advice.json (several: summed, and by_folder; --live: one)")
    ap.add_argument("--out", help="default bench/results/advice.json (--live: advice_live.json)")
    ap.add_argument("--baseline", help="git revision whose check/advice.py is timed beside (before/after)")
    ap.add_argument("--live", action="store_true", help="the node's side: a check per 10 ms with the progress moving")
    args = ap.parse_args()
    before = baseline_module(args.baseline) if args.baseline else None
    if args.live and len(args.folders) > 1:
        raise SystemExit("--live takes one folder")
    result = live(Path(args.folders[0]), before) if args.live else run([Path(f) for f in args.folders], before)
    if args.baseline:
        result["baseline"] = args.baseline
    out = args.out or str(REPO / "bench" / "results" / ("advice_live.json" if args.live else "advice.json"))
    Path(out).write_text(json.dumps(result, indent=1) + "\n")
    shown = {k: v for k, v in result.items() if k != "rows"}
    print(json.dumps(shown, indent=1))


if __name__ == "__main__":
    main()
