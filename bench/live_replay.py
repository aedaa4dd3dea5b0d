"""The live cell, replayed deterministically: choose the timing model's defaults by measurement.

Each live scenario (an `execution` block: the controller starts late and runs slower) is written as a
bag the way a cell records it (`scenario-to-bag`: /joint_states at 100 Hz following the execution,
a predictor snapshot every 0.1 s from that instant on) and replayed through the node's own decision
code for every (min_speed_scale, timing_tolerance) pair. Scored as the live cell scores a node: a
miss is an executed collision whose latest verdict `--warn` s before contact is empty; a false alarm
is a scenario whose executed truth is clear by more than 0.10 m and that is ever flagged. No wall
clock, no DDS: the same answer on every run, unlike the real-time cell.

usage: .venv/bin/python -m bench.live_replay [LIVE_DIR ...] [--warn 0.3] [--out live_replay]
       (default test/scenarios/live and, when generated, out/generated_live*; writes bench/results/OUT.json)
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from bench.common import REPO, write
from paci_watchdog.core.settings import SessionConfig
from paci_watchdog.tools import bag
from paci_watchdog.tools.scenario import load_scenario

GRID = [(0.5, 0.1), (0.5, 0.05), (0.6, 0.1), (0.7, 0.1), (0.8, 0.1), (0.9, 0.1), (1.0, 0.0)]
CLEAR = 0.10


def score(path: Path, labels: dict, pairs: list[tuple[float, float]], warn: float, work: Path) -> dict:
    """Per parameter pair: missed, warned, flagged-clear and clear counts for one scenario."""
    scenario = load_scenario(str(path))
    truth = labels[scenario.name]
    out = work / scenario.name
    bag.scenario_to_bag(scenario, str(out))
    start = bag.BAG_EPOCH_NS + int(round(1.0 * 1e9))  # plan clock 0, lead 1 s
    hits = [t["first_collision_time"] for t in truth if t["collision"]]
    clear = not hits and min(t["min_distance"] for t in truth) > CLEAR
    result = {}
    for scale, tolerance in pairs:
        config = SessionConfig.from_values({"uncertainty_growth_rate": 0.0, "min_speed_scale": scale,
                                            "timing_tolerance": tolerance})
        verdicts = list(bag.replay(str(out), scenario.robot, config))
        row = {"collision": bool(hits), "clear": clear, "missed": False, "flagged": False, "lead": None}
        if hits:
            at = start + int(round((min(hits) - warn) * 1e9))
            before = [v for v in verdicts if v.stamp_ns <= at]
            row["missed"] = not before or not before[-1].at_risk_segments
            contact = start + int(round(min(hits) * 1e9))
            flagged = [v.stamp_ns for v in verdicts if v.stamp_ns <= contact and v.at_risk_segments]
            row["lead"] = (contact - flagged[0]) * 1e-9 if flagged else 0.0
        elif clear:
            row["flagged"] = any(v.at_risk_segments for v in verdicts if v.stamp_ns >= start - 800_000_000)
        result[f"{scale}/{tolerance}"] = row
    return result


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dirs", nargs="*", type=Path)
    ap.add_argument("--warn", type=float, default=0.3)
    ap.add_argument("--out", default="live_replay", help="results file name in bench/results (without .json)")
    args = ap.parse_args()
    dirs = [d.resolve() for d in args.dirs] or [REPO / "test" / "scenarios" / "live",
                                                *sorted((REPO / "out").glob("generated_live*"))]
    began = time.time()
    per_scenario = {}
    with tempfile.TemporaryDirectory() as tmp:
        for folder in dirs:
            labels = json.loads((folder / "labels.json").read_text())
            for path in sorted(folder.glob("*.yaml")):
                per_scenario[f"{folder.name}/{path.stem}"] = score(path, labels, GRID, args.warn, Path(tmp))
    rows = []
    print(f"{len(per_scenario)} live scenarios from {', '.join(d.name for d in dirs)}; warn {args.warn} s ahead")
    print(f"{'min_speed_scale':>15} {'tolerance':>9}  {'misses':>8}  {'false alarms':>12}  {'mean lead (s)':>13}")
    for scale, tolerance in GRID:
        key = f"{scale}/{tolerance}"
        cells = [s[key] for s in per_scenario.values()]
        collisions = [c for c in cells if c["collision"]]
        clears = [c for c in cells if c["clear"]]
        missed = sum(c["missed"] for c in collisions)
        flagged = sum(c["flagged"] for c in clears)
        lead = sum(c["lead"] for c in collisions) / max(len(collisions), 1)
        rows.append({"min_speed_scale": scale, "timing_tolerance": tolerance, "misses": missed,
                     "collisions": len(collisions), "false_alarms": flagged, "clear": len(clears),
                     "mean_warning_lead_s": lead})
        print(f"{scale:>15} {tolerance:>9}  {missed:>3}/{len(collisions):<4}  {flagged:>5}/{len(clears):<6}  "
              f"{lead:>13.2f}")
    corpora = [str(d.relative_to(REPO)) if d.is_relative_to(REPO) else str(d) for d in dirs]
    path = write(args.out, {"warn_s": args.warn, "corpora": corpora, "grid": rows, "scenarios": per_scenario,
                            "seconds": time.time() - began})
    print(f"({time.time() - began:.0f} s) written {path}")


if __name__ == "__main__":
    main()
