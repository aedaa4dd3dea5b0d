"""The labelled corpus in test/scenarios: correctness of the default method, shape of `check --json`."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from paci_watchdog.check.watchdog import Watchdog, WatchdogSettings
from paci_watchdog.tools.scenario import load_scenario

CLEAR_MARGIN = 0.05  # a labelled min_distance above this makes a reported collision a false alarm
STEP = 0.002  # the labels' time step


@pytest.fixture(scope="module")
def default_verdicts(corpus_files):
    out = {}
    for path in corpus_files:
        scenario = load_scenario(str(path))
        dog = Watchdog(scenario.robot, WatchdogSettings())
        dog.set_plan(scenario.plan)
        out[scenario.name] = {o.id: o for o in dog.check(scenario.obstacles).obstacles}
    return out


FAMILIES = {"normal", "time_shift", "standing", "static_robot", "spline", "overshoot", "approach", "short_horizon",
            "sizes", "moving", "wrap", "advice"}  # the name's last word (test/scenarios/README.md): v1, v2, v3


def test_default_method_misses_nothing_in_any_family_and_keeps_false_alarms_under_two_percent(default_verdicts,
                                                                                              labels):
    misses, false_alarms, clear, collisions = [], [], 0, dict.fromkeys(FAMILIES, 0)
    for name, expected in labels.items():
        family = next((f for f in FAMILIES if name.endswith(f)), None)
        assert family is not None, f"{name}: a family this test does not know (test/scenarios/README.md)"
        for label in expected:
            got = default_verdicts[name][label["id"]]
            collisions[family] += label["collision"]
            if label["collision"] and not got.collision:
                misses.append((name, label["id"]))
            if not label["collision"] and label["min_distance"] > CLEAR_MARGIN:
                clear += 1
                if got.collision:
                    false_alarms.append((name, label["id"]))
    assert all(collisions.values()), collisions  # every family of semantics v3 is exercised
    assert misses == []
    assert clear > 0 and len(false_alarms) <= 0.02 * clear, false_alarms


def test_default_method_is_early_complete_and_a_lower_bound(default_verdicts, labels):
    for name, expected in labels.items():
        for label in expected:
            got = default_verdicts[name][label["id"]]
            # the reported separation never exceeds the true one (the labels sample every 2 ms)
            assert got.min_separation <= label["min_distance"] + 1e-9, (name, label["id"])
            if label["collision"]:
                assert got.first_collision_time <= label["first_collision_time"] + STEP + 1e-9, (name, label["id"])
                assert set(label["at_risk_segments"]) <= set(got.at_risk_segments), (name, label["id"])


def test_check_json_has_one_well_formed_line_per_scenario_with_the_paper_method(corpus_files):
    proc = subprocess.run([sys.executable, "-m", "paci_watchdog", "check", "--method", "paper", "--json",
                           *map(str, corpus_files)], capture_output=True, text=True, timeout=600)
    assert proc.returncode in (0, 1), proc.stderr
    lines = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [line["scenario"] for line in lines] == [p.stem for p in corpus_files]
    for line in lines:
        assert isinstance(line["collision"], bool)
        assert line["collision"] == any(o["collision"] for o in line["obstacles"])
        assert set(line["timing_ms"]) == {"sweep", "check"}
        for o in line["obstacles"]:
            assert set(o) >= {"id", "collision", "first_collision_time", "at_risk_segments"}
            assert (o["first_collision_time"] is None) == (not o["collision"])
            assert o["at_risk_segments"] == sorted(o["at_risk_segments"])
    assert proc.returncode == (1 if any(line["collision"] for line in lines) else 0)


def test_check_exit_codes_and_errors(tmp_path, corpus_files, labels):
    bad = tmp_path / "bad.yaml"
    bad.write_text("plan: {joint_names: [a], points: [{t: 0, positions: [0]}]\n")
    proc = subprocess.run([sys.executable, "-m", "paci_watchdog", "check", str(bad)], capture_output=True,
                          text=True)
    assert proc.returncode == 2 and "malformed YAML" in proc.stderr and "Traceback" not in proc.stderr
    missing = tmp_path / "missing.yaml"
    missing.write_text("name: x\nrobot: {model: ur5}\nplan: {joint_names: [shoulder_pan_joint]}\n")
    proc = subprocess.run([sys.executable, "-m", "paci_watchdog", "check", str(missing)], capture_output=True,
                          text=True)
    assert proc.returncode == 2 and "plan.points" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "paci_watchdog", "check", str(corpus_files[0])],
                          capture_output=True, text=True)
    expected = labels[corpus_files[0].stem]
    assert proc.returncode in ((1,) if any(o["collision"] for o in expected) else (0, 1)), proc  # 1: collision
    assert corpus_files[0].stem in proc.stdout and all(o["id"] in proc.stdout for o in expected), proc.stdout


def test_plot_command_and_check_plot_write_pictures(tmp_path, corpus_files):
    out = tmp_path / "fig.png"
    proc = subprocess.run([sys.executable, "-m", "paci_watchdog", "plot", str(corpus_files[1]), "-o", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert out.exists() and out.stat().st_size > 10_000
    out2 = tmp_path / "check.png"
    proc = subprocess.run([sys.executable, "-m", "paci_watchdog", "check", str(corpus_files[1]), "--method",
                           "paper", "--plot", str(out2)], capture_output=True, text=True, timeout=300)
    assert proc.returncode in (0, 1) and out2.exists()
