"""The README's main command, headless: the demo plays its situations over DDS and draws them."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

from ..ros_harness import DOMAIN_ID


def _executed_distance(run: dict, person: dict) -> float:
    """The least true distance of a run as the demo's controller executed it (its published joint positions) to the
    person's actual motion, by the exact reference (bench/reference.py: pinocchio FK, coal), not the demo's code."""
    import numpy as np

    from bench import reference

    robot = reference.load_robot("ur5")
    q = robot.configurations({}, run["joint_names"], np.array(run["positions"]))
    rot, pos = robot.placements(q)
    contact, best = reference._distances(robot, rot, pos, *reference.obstacle_of(person).at(np.array(run["t"])))
    assert bool(contact.any()) == (best <= 0.0)
    return best


def test_demo_runs_every_situation_as_expected_and_writes_pictures(tmp_path, ur5):
    # a cache of its own, empty: as on a fresh install, the demo's first check must not compile mid-situation
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID + 2), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               MPLBACKEND="Agg", NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    proc = subprocess.run([sys.executable, "-m", "paci_watchdog", "demo", "--out", str(tmp_path)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "6 situation(s) as expected, 0 not" in proc.stdout
    assert "loading the compiled check" in proc.stdout
    # D: nominal timing would say clear; following /joint_states of the late controller, the node warns
    late = proc.stdout[proc.stdout.index("=== D_late_controller"):]
    assert "would say: clear" in late and "-> collision predicted (as expected)" in late
    for name in ("A_collision", "B_different_times", "C_collision_after_curve", "D_late_controller",
                 "E_speed_advice"):
        picture = tmp_path / f"{name}.png"
        assert picture.exists() and picture.stat().st_size > 10_000
    # E: the controller applying ~/safe_speed_scale passes behind the person, the one at full speed meets them, by
    # the true distance of the motion it executed; the advice it applied included a slower moving scale
    from paci_watchdog.tools import situations

    from .test_situations_advice import _raw

    person = _raw(situations.crossing_situations(ur5)[0], 1.0)["obstacles"][0]
    runs = json.loads((tmp_path / "E_executed.json").read_text())
    assert _executed_distance(runs["E_speed_advice"], person) > 0.0
    assert _executed_distance(runs["E_without_advice"], person) <= 0.0
    advised = proc.stdout[proc.stdout.index("=== E_speed_advice"):proc.stdout.index("=== E_without_advice")]
    applied = [float(v) for v in re.findall(r"advised speed scale (\S+): applied", advised)]
    assert any(0.0 < v < 1.0 for v in applied), advised
    assert "speed_scaling stopped" not in proc.stdout + proc.stderr
    assert "WARN" in proc.stdout and "at-risk segments" in proc.stdout
    # between situations the simulated robot is placed at the next plan's start as that plan goes out: never
    # judged against the finished plan it left (the node's ERROR "not following the plan", a demo artefact)
    assert "not following the plan" not in proc.stdout + proc.stderr


def test_demo_refuses_a_ros_domain_id_it_cannot_use(monkeypatch, capsys):
    """ROS_DOMAIN_ID=abc ended the demo in int()'s traceback (exit 1, which reads as "not as expected"), an empty
    one too, though rcl reads an empty one as unset; 300 let Fast DDS end the process without a word. A value that
    is no domain id is bad input naming it (exit 2, before anything starts); an empty one is unset."""
    from paci_watchdog.tools import cli, demo

    for value in ("abc", "300", "-1"):
        monkeypatch.setenv("ROS_DOMAIN_ID", value)
        assert cli.main(["demo", "--no-pictures"]) == 2
        err = capsys.readouterr().err
        assert err == (f"paci-watchdog: error: ROS_DOMAIN_ID={value!r} is not a ROS domain id (an integer in "
                       "0..232)\n"), err
    assert 100 <= demo.demo_domain("") <= 200 and demo.demo_domain("232") == 232


def test_demo_names_a_pictures_folder_it_cannot_write_before_the_live_run(tmp_path, capsys):
    """--out naming a file (or a folder it cannot write) was found only when the pictures were drawn, after the
    whole live run: it is named at once, before the node starts, exit 2."""
    from paci_watchdog.tools import cli

    taken = tmp_path / "taken"
    taken.write_text("a file, not a folder")
    assert cli.main(["demo", "--out", str(taken / "pictures")]) == 2
    out, err = capsys.readouterr()
    assert err.startswith(f"paci-watchdog: error: cannot write {taken / 'pictures'}: ") and err.count("\n") == 1
    assert "starting the watchdog node" not in out  # nothing ran


def test_an_interrupted_demo_does_not_report_every_situation_as_expected(monkeypatch, capsys):
    """A Ctrl-C during situation B ended with "demo finished: 4 situation(s) as expected, 0 not" and exit 0, though
    B, C and D were never played (and one before the first situation was an UnboundLocalError). It says how many
    were played and exits 130, as any interrupted command does."""
    from paci_watchdog.tools import demo

    from ..ros_harness import DOMAIN_ID

    played = []

    def play(situation, *args, **kwargs):
        if played:
            raise KeyboardInterrupt
        played.append(situation.name)
        return {"warned": situation.expect_collision, "segments": set(), "first_ttc": 1.0}

    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN_ID + 3))
    monkeypatch.setattr(demo, "_play", play)
    assert demo.run_demo(pictures=False) == 130
    out = capsys.readouterr().out
    assert "4 situation(s) as expected" not in out, out
    assert out.splitlines()[-1] == ("demo interrupted: 1 situation(s) played to the end (1 as expected, 0 not), the "
                                    "rest not played"), out


def test_a_demo_interrupted_while_drawing_says_every_situation_was_played(monkeypatch, capsys, tmp_path):
    """A Ctrl-C while the pictures were drawn, every situation played, ended with "..., the rest not played":
    there was no rest. It says the situations were all played and the pictures not all drawn (exit 130)."""
    from paci_watchdog.tools import demo, plot

    from ..ros_harness import DOMAIN_ID

    def play(situation, *args, **kwargs):
        return {"warned": situation.expect_collision, "segments": set(), "first_ttc": 1.0}

    def draw(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN_ID + 3))
    monkeypatch.setattr(demo, "_play", play)
    monkeypatch.setattr(plot, "plot_judgement", draw)
    assert demo.run_demo(str(tmp_path / "pictures"), pictures=True) == 130
    out = capsys.readouterr().out
    count = out.count("\n=== ") or out.count("  -> ")
    assert count >= 2 and "the rest not played" not in out, out
    assert out.splitlines()[-1] == (f"demo interrupted: {count} situation(s) played to the end ({count} as expected, "
                                    "0 not), not all pictures drawn"), out


def test_the_pictures_folder_check_takes_the_folder_the_pictures_go_to(tmp_path, monkeypatch):
    """--out '' puts the pictures in the current folder (plot_judgement writes to os.path.join('', name)): the
    check before the live run refused it ("cannot write : No such file or directory"), and it leaves nothing."""
    from paci_watchdog.tools import demo

    monkeypatch.chdir(tmp_path)
    demo.writable_folder("")
    demo.writable_folder(str(tmp_path / "new" / "pictures"))
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == ["new", "new/pictures"]
