"""`check` on the labelled scenarios of the example-robot-data arms of issue 29 (test/scenarios/arms): moving starts
and wrapped continuous joints on Kinova and Bravo7, moving starts on UR10, UR3, Z1, xArm7 and TALOS's arm.

Truth is the exact reference's labels (bench/reference.py: dense 2 ms steps, coal distances, the controller's
sampling), stored in labels.json when the files were generated (bench/generate.py, README.md there), never the
product's own output. The set was picked so that its labels depend on the version-3 start state: a checker that
took the robot at rest misses labelled collisions in it (the last test shows it does).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ARMS_DIR = Path(__file__).resolve().parents[1] / "scenarios" / "arms"
STEP = 0.002  # the labels' time step
CLEAR_MARGIN = 0.05  # a labelled min_distance above this makes a reported collision a false alarm
ARMS = {"kinova", "bravo7_no_ee", "ur10", "ur3", "z1", "xarm7", "talos_arm"}


def _check(files: list[Path]) -> dict[str, dict]:
    """`paci-watchdog check --json` on the files: scenario -> obstacle id -> its verdict."""
    proc = subprocess.run([sys.executable, "-m", "paci_watchdog", "check", "--json", *map(str, files)],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode in (0, 1), proc.stderr[-2000:]
    lines = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    return {line["scenario"]: {o["id"]: o for o in line["obstacles"]} for line in lines}


@pytest.fixture(scope="module")
def labels() -> dict:
    return json.loads((ARMS_DIR / "labels.json").read_text())


@pytest.fixture(scope="module")
def files(labels) -> list[Path]:
    found = sorted(ARMS_DIR.glob("*.yaml"))
    assert sorted(p.stem for p in found) == sorted(labels)
    return found


@pytest.fixture(scope="module")
def verdicts(files) -> dict[str, dict]:
    return _check(files)


def test_the_set_covers_every_arm_with_moving_starts_and_wrapped_continuous_joints(files, labels):
    robots: dict[str, int] = {}
    for path in files:
        data = yaml.safe_load(path.read_text())
        robots[data["robot"]["model"]] = robots.get(data["robot"]["model"], 0) + 1
    assert set(robots) == ARMS and min(robots.values()) >= 2, robots
    names = list(labels)
    assert sum(n.endswith("_moving") for n in names) >= 5 and sum(n.endswith("_wrap") for n in names) >= 2
    outcomes = [o["collision"] for found in labels.values() for o in found]
    clear = [o for found in labels.values() for o in found if not o["collision"] and o["min_distance"] > CLEAR_MARGIN]
    assert sum(outcomes) >= 10 and len(clear) >= 5


def test_check_misses_nothing_is_never_late_and_flags_every_labelled_segment(verdicts, labels):
    misses, late, segments = [], [], []
    for name, expected in labels.items():
        for label in expected:
            got = verdicts[name][label["id"]]
            if not label["collision"]:
                continue
            if not got["collision"]:
                misses.append((name, label["id"]))
                continue
            if got["first_collision_time"] > label["first_collision_time"] + STEP + 1e-9:
                late.append((name, label["id"], got["first_collision_time"], label["first_collision_time"]))
            if not set(label["at_risk_segments"]) <= set(got["at_risk_segments"]):
                segments.append((name, label["id"]))
    assert misses == [] and late == [] and segments == []


def test_false_alarms_stay_within_five_percent_of_the_clear_obstacles(verdicts, labels):
    clear = [(n, o["id"]) for n, found in labels.items() for o in found
             if not o["collision"] and o["min_distance"] > CLEAR_MARGIN]
    alarms = [c for c in clear if verdicts[c[0]][c[1]]["collision"]]
    assert len(alarms) <= 0.05 * len(clear), alarms


def test_the_labels_depend_on_the_start_state(tmp_path, files, labels):
    """The same files with the start's velocities and accelerations removed (the robot taken at rest, as before
    version 3): `check` then misses labelled collisions, so the test above fails for a checker that ignores them."""
    stripped = []
    for path in files:
        data = yaml.safe_load(path.read_text())
        data["robot"].pop("initial_velocities", None)
        data["robot"].pop("initial_accelerations", None)
        out = tmp_path / path.name
        out.write_text(yaml.safe_dump(data, sort_keys=False))
        stripped.append(out)
    verdicts = _check(stripped)
    misses = [(n, o["id"]) for n, found in labels.items() for o in found
              if o["collision"] and not verdicts[n][o["id"]]["collision"]]
    assert misses, "no labelled collision depends on the moving start: the set would not catch a checker at rest"
