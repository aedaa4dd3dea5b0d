"""Scenario files are read strictly: a key the format does not define where it stands is refused, naming its
path and the nearest known key, instead of being ignored (a misspelt `velocities:` once turned the overshoot
of s107_0029_panda_overshoot, a labelled collision, into linear segments judged clear)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from bench import reference  # the exact reference, independent of the product
from paci_watchdog.core import yaml_keys
from paci_watchdog.core.errors import InputError
from paci_watchdog.tools import cli
from paci_watchdog.tools.scenario import load_scenario

from ..conftest import SCENARIOS

OVERSHOOT = SCENARIOS / "s107_0029_panda_overshoot.yaml"  # velocities on every point, a labelled collision
SIZES = SCENARIOS / "s104_0004_ur5_sizes.yaml"  # accelerations on every point, a size on every sample
LIVE = SCENARIOS / "live" / "s105_0002_ur5_sizes_exec.yaml"  # an execution block

# (file, path to the key as YAML nodes, the misspelling, the path the error names, the key it suggests)
TYPOS = [
    (OVERSHOOT, ("plan", "points", 0, "velocities"), "velocites", "plan.points[0].velocites", "velocities"),
    (OVERSHOOT, ("plan", "points", 2, "velocities"), "Velocities", "plan.points[2].Velocities", "velocities"),
    (SIZES, ("plan", "points", 1, "accelerations"), "acceleratons", "plan.points[1].acceleratons",
     "accelerations"),
    (OVERSHOOT, ("obstacles", 0, "size", "depth"), "dept", "obstacles[0].size.dept", "depth"),
    (OVERSHOOT, ("obstacles", 0, "growth_rate"), "growth_rte", "obstacles[0].growth_rte", "growth_rate"),
    (OVERSHOOT, ("obstacles", 0, "roll"), "rol", "obstacles[0].rol", "roll"),
    (OVERSHOOT, ("robot", "model"), "modle", "robot.modle", "model"),
    (OVERSHOOT, ("robot", "fixed_joints"), "fixed_joint", "robot.fixed_joint", "fixed_joints"),
    (LIVE, ("execution", "start_delay"), "start_dely", "execution.start_dely", "start_delay"),
    (LIVE, ("execution", "speed_scale"), "speedscale", "execution.speedscale", "speed_scale"),
    (OVERSHOOT, ("obstacles", 0, "samples", 3, "position"), "positon", "obstacles[0].samples[3].positon",
     "position"),
    (SIZES, ("obstacles", 0, "samples", 2, "size"), "sizes", "obstacles[0].samples[2].sizes", "size"),
    (LIVE, ("obstacles", 0, "samples", 1, "size", "height"), "heigth", "obstacles[0].samples[1].size.heigth",
     "height"),
    (OVERSHOOT, ("plan", "joint_names"), "joints_names", "plan.joints_names", "joint_names"),
    (OVERSHOOT, ("obstacles",), "obstacle", "obstacle", "obstacles"),
]


def _renamed(source: Path, path: tuple, new: str) -> dict:
    data = yaml.safe_load(source.read_text())
    node = data
    for key in path[:-1]:
        node = node[key]
    assert path[-1] in node, (source.name, path)  # the scenario carries the key being misspelt
    # rebuilt in the same order, so the misspelt key stands where the original stood
    items = [(new if k == path[-1] else k, v) for k, v in node.items()]
    node.clear()
    node.update(items)
    return data


@pytest.mark.parametrize("source,path,new,where,near", TYPOS, ids=[t[3] for t in TYPOS])
def test_a_misspelt_key_is_refused_naming_its_path_and_the_known_key(tmp_path, source, path, new, where, near):
    bad = tmp_path / source.name
    bad.write_text(yaml.safe_dump(_renamed(source, path, new), sort_keys=False))
    with pytest.raises(InputError) as caught:
        load_scenario(str(bad))
    assert str(caught.value) == f"{bad}: unknown key '{where}' (did you mean '{near}'?)"


@pytest.mark.parametrize("source,path,new,where,near", TYPOS, ids=[t[3] for t in TYPOS])
def test_the_reference_refuses_the_same_misspelt_keys_by_its_own_check(source, path, new, where, near):
    """The labels' truth must not read a misspelt key as absent either (it would label the default)."""
    with pytest.raises(ValueError, match=f"unknown key '{new}'"):
        reference.label_data(_renamed(source, path, new))


def test_the_check_command_refuses_a_misspelt_key_in_one_line_exit_2(tmp_path, capsys):
    """The reviewer's case: velocities misspelt on every point of a labelled collision. Read leniently it was
    judged as linear segments, clear, exit 0."""
    bad = tmp_path / OVERSHOOT.name
    bad.write_text(OVERSHOOT.read_text().replace("velocities:", "velocites:"))
    assert cli.main(["check", str(bad)]) == cli.EXIT_BAD_INPUT
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == (f"paci-watchdog: error: {bad}: unknown key 'plan.points[0].velocites' "
                            f"(did you mean 'velocities'?)\n")
    assert cli.main(["check", str(OVERSHOOT)]) == 1  # as written: the labelled collision
    assert "COLLISION" in capsys.readouterr().out


def test_a_key_unlike_any_known_one_lists_the_known_keys(tmp_path):
    data = yaml.safe_load(OVERSHOOT.read_text())
    data["obstacles"][0]["colour"] = "red"
    data["plan"]["points"][0] = {**data["plan"]["points"][0], 7: 1}  # never reached: the first key is named
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(InputError, match=r"unknown key 'plan\.points\[0\]\.7' \(known keys here: t, positions, "
                                         r"velocities, accelerations\)"):
        load_scenario(str(bad))
    del data["plan"]["points"][0][7]
    bad.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(InputError, match=r"unknown key 'obstacles\[0\]\.colour' \(known keys here: id, size, "
                                         r"growth_rate, roll, samples\)"):
        load_scenario(str(bad))


SHIPPED = sorted(SCENARIOS.glob("*.yaml")) + sorted((SCENARIOS / "live").glob("*.yaml"))


def test_every_shipped_scenario_loads_under_the_strict_reader(tmp_path):
    """Each file of test/scenarios and live/ loads as it is (its informational `name` and the joint names under
    `robot.fixed_joints` accepted), and the same file with one key the format does not define is refused."""
    assert len(SHIPPED) > 100 and any(p.parent.name == "live" for p in SHIPPED)
    extra = tmp_path / "extra.yaml"
    for path in SHIPPED:
        scenario = load_scenario(str(path))
        assert scenario.name == path.stem and scenario.obstacles, path
        if path.parent.name == "live":
            assert scenario.execution is not None, path
        extra.write_text(path.read_text() + "\nnote: reviewed\n")
        with pytest.raises(InputError, match="unknown key 'note'"):
            load_scenario(str(extra))
    assert any(load_scenario(str(p)).fixed_joints for p in SHIPPED[:4])
    for path in SHIPPED:  # and by the reference
        reference.refuse_unknown_keys(reference.read(path))


def test_a_repeated_key_is_refused_naming_its_path_and_both_lines(tmp_path, capsys):
    """YAML keeps the last of a repeated key without a word: the overshoot's second point given zero velocities
    a second time (a pasted line) would be judged as a stop there. Both lines are named, and nothing is judged."""
    lines = OVERSHOOT.read_text().splitlines(keepends=True)
    at = next(i for i, line in enumerate(lines) if line.startswith("    velocities: [1.372283"))
    bad = tmp_path / OVERSHOOT.name
    bad.write_text("".join([*lines[:at + 1], "    velocities: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n",
                            *lines[at + 1:]]))
    assert yaml.safe_load(bad.read_text())["plan"]["points"][1]["velocities"] == [0.0] * 7  # PyYAML: silently
    message = f"{bad}: malformed YAML: key 'plan.points[1].velocities' appears twice (lines {at + 1} and {at + 2}); "
    with pytest.raises(InputError) as caught:
        load_scenario(str(bad))
    assert str(caught.value) == message + "keys must be unique"
    assert cli.main(["check", str(bad)]) == cli.EXIT_BAD_INPUT
    assert capsys.readouterr().out == ""


@pytest.mark.parametrize("text,where", [
    ("a: 1\na: 2\n", "key 'a' appears twice (lines 1 and 2)"),
    ("a: {b: 1, b: 2}\n", "key 'a.b' appears twice (line 1)"),
    ("a:\n  - {x: 1}\n  - {x: 2, y: 3, x: 4}\n", "key 'a[1].x' appears twice (line 3)"),
    ("plan: {}\nobstacles: []\nplan: {}\n", "key 'plan' appears twice (lines 1 and 3)"),
])
def test_repeated_keys_anywhere_are_named(tmp_path, text, where):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(InputError, match=re.escape(where)):
        load_scenario(str(bad))


def test_merge_keys_and_aliases_are_not_repeats():
    """`<<` overrides what it merges by design; an alias repeats its anchor's keys; a recursive alias ends."""
    data, keys = yaml_keys.load("base: &b {x: 1, y: 2}\nother:\n  <<: *b\n  x: 3\nagain: *b\nloop: &l [*l]\n")
    assert data["other"] == {"x": 3, "y": 2} and data["again"] == {"x": 1, "y": 2}
    assert yaml_keys.first_repeated(keys) is None
    assert [k.path for k in keys] == [("base",), ("base", "x"), ("base", "y"), ("other",), ("other", "x"),
                                      ("again",), ("loop",)]


def test_the_keyed_reader_gives_the_data_pyyaml_gives():
    """The strict reader parses with libyaml where PyYAML has it: the data of every shipped scenario is what
    PyYAML's own safe_load gives."""
    for path in SHIPPED:
        text = path.read_text()
        assert yaml_keys.load(text)[0] == yaml.load(text, Loader=yaml.SafeLoader), path
