"""The benchmarks' exact reference (bench/reference.py) reproduces the shared labels (format version 2)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench import reference

from ..conftest import SCENARIOS

LIVE = SCENARIOS / "live"


def _subset(folder, per_group: int = 1) -> list[str]:
    """The first file of every family and robot in a corpus folder (sorted names)."""
    groups: dict[tuple[str, str], list[str]] = {}
    for path in sorted(folder.glob("*.yaml")):
        words = path.stem.split("_")
        robot = words[2] if len(words) > 3 else ""
        groups.setdefault((reference.family(path.stem), robot), []).append(path.stem)
    return sorted(name for names in groups.values() for name in names[:per_group])


SUBSET = [("main", n) for n in _subset(SCENARIOS)] + [("live", n) for n in _subset(LIVE)]


@pytest.fixture(scope="module")
def all_labels():
    out = {"main": json.loads((SCENARIOS / "labels.json").read_text())}
    out["live"] = json.loads((LIVE / "labels.json").read_text()) if (LIVE / "labels.json").exists() else {}
    return out


def test_the_subset_covers_every_family():
    families = {reference.family(n) for _, n in SUBSET}
    assert {"normal", "time_shift", "standing", "static_robot", "spline", "overshoot", "approach", "short_horizon",
            "sizes"} <= families
    assert any(corpus == "live" for corpus, _ in SUBSET)


@pytest.mark.parametrize(("corpus", "name"), SUBSET)
def test_reference_reproduces_the_labels(corpus, name, all_labels):
    folder = LIVE if corpus == "live" else SCENARIOS
    got_name, got = reference.label_file(folder / f"{name}.yaml")
    assert got_name == name
    assert reference.mismatches(got, all_labels[corpus][name]) == []


def test_segments_meet_their_boundary_conditions():
    rng = np.random.default_rng(0)
    p0, v0, a0, p1, v1, a1 = rng.normal(size=(6, 4))
    T = 0.7
    powers = np.arange(6)
    for kind, (va0, va1, aa0, aa1) in {"linear": (None, v1, None, None), "cubic": (v0, v1, a0, None),
                                       "quintic": (v0, v1, a0, a1)}.items():
        c = reference._segment(p0, va0, aa0, p1, va1, aa1, T)
        at = [T**powers @ c, (powers[1:] * T ** (powers[1:] - 1)) @ c[1:],
              (powers[2:] * (powers[2:] - 1) * T ** (powers[2:] - 2)) @ c[2:]]
        assert np.allclose(c[0], p0) and np.allclose(at[0], p1), kind
        if kind != "linear":
            assert np.allclose(c[1], v0) and np.allclose(at[1], v1), kind
        if kind == "quintic":
            assert np.allclose(2 * c[2], a0) and np.allclose(at[2], a1), kind


def test_approach_starts_at_rest_and_execution_maps_wall_time():
    data = {"robot": {"model": "ur5", "initial_positions": [0.0, 0.0]},
            "plan": {"joint_names": ["a", "b"], "points": [
                {"t": 1.0, "positions": [1.0, 2.0], "velocities": [0.5, 0.5]},
                {"t": 2.0, "positions": [2.0, 2.0], "velocities": [0.0, 0.0]}]},
            "execution": {"start_delay": 0.3, "speed_scale": 0.5}}
    m = reference.motion_of(data)
    assert list(m.index) == [-1, 0] and m.w0 == 0.0 and m.w1 == 2.0
    eps = 1e-6
    slope = (m.positions(np.array([eps])) - m.positions(np.array([0.0]))) / eps
    assert np.allclose(slope, 0.0, atol=1e-4)  # at rest at t = 0
    assert np.allclose(m.positions(np.array([1.0])), [[1.0, 2.0]])
    assert m.tau(np.array([0.2, 0.3, 1.3]))[0] == 0.0 and m.tau(np.array([1.3]))[0] == pytest.approx(0.5)
    assert m.wall_end == pytest.approx(0.3 + 2.0 / 0.5)
    assert m.segments(1.0) == [-1, 0]


def test_obstacles_are_held_and_keep_growing():
    spec = {"id": "o", "size": {"width": 0.2, "height": 0.4, "depth": 0.1}, "growth_rate": 0.1,
            "samples": [{"t": 1.0, "position": [0, 0, 0], "size": {"width": 0.2, "height": 0.4, "depth": 0.1}},
                        {"t": 2.0, "position": [1, 0, 0], "size": {"width": 0.4, "height": 0.4, "depth": 0.3}}]}
    frames, centres, semi = reference.obstacle_of(spec).at(np.array([0.0, 1.5, 3.0]))
    assert np.allclose(centres, [[0, 0, 0], [0.5, 0, 0], [1, 0, 0]])
    assert np.allclose(semi, [[0.05, 0.1, 0.2], [0.1 + 0.05, 0.15 + 0.05, 0.2 + 0.05], [0.15 + 0.2, 0.2 + 0.2,
                                                                                       0.2 + 0.2]])
    assert np.allclose(frames[0], np.column_stack([[1, 0, 0], [0, 1, 0], [0, 0, 1]]))
    single = reference.obstacle_of({"id": "s", "size": {"width": 0.2, "height": 0.2}, "samples": [
        {"t": 0.5, "position": [1, 2, 3]}]})
    frames, centres, semi = single.at(np.array([0.0, 9.0]))
    assert np.allclose(centres, [[1, 2, 3]] * 2) and np.allclose(semi, 0.1)


def test_generator_is_seeded_and_labels_with_the_reference(tmp_path):
    from bench.generate import generate

    first = generate(tmp_path / "a", 3, seed=7)
    second = generate(tmp_path / "b", 3, seed=7)
    assert first == second
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == sorted(p.name for p in (tmp_path / "b").iterdir())
    assert all(set(o) == {"id", "collision", "first_collision_time", "at_risk_segments", "min_distance"}
               for labels in first.values() for o in labels)


def test_live_generator_writes_execution_blocks_labelled_in_wall_time(tmp_path):
    from bench.generate import generate

    labels = generate(tmp_path, 2, seed=3, live=True)
    for name, found in labels.items():
        assert name.endswith("_exec")
        data = reference.read(tmp_path / f"{name}.yaml")
        ex = data["execution"]
        assert 0.0 <= ex["start_delay"] <= 0.6 and 0.7 <= ex["speed_scale"] <= 1.0
        assert reference.mismatches(reference.label_data(data), found) == []


def _standing_ur5(obstacle: dict) -> dict:
    """A UR5 standing for 1 s and one obstacle: a scenario both checkers read from the same dict."""
    pose = [0.0, -1.2, 1.0, -1.4, -1.57, 0.0]
    return {"name": "edge", "robot": {"model": "ur5"},
            "plan": {"joint_names": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                                     "wrist_2_joint", "wrist_3_joint"],
                     "points": [{"t": 0.0, "positions": pose}, {"t": 1.0, "positions": pose}]},
            "obstacles": [obstacle]}


# Corners of the semantics where the check once read a scenario otherwise than the reference (review 2026-12-17):
EDGE_OBSTACLES = {
    # a sample's size that gives only width and height: its depth is the obstacle's (0.6), not min(w, h)
    "partial sample size": {"id": "o", "size": {"width": 0.1, "height": 0.1, "depth": 0.6}, "samples": [
        {"t": 0.0, "position": [0.92794, 0.11100, 0.50178], "size": {"width": 0.1, "height": 0.1}},
        {"t": 1.0, "position": [0.92894, 0.11100, 0.50178], "size": {"width": 0.1, "height": 0.1}}]},
    # a standing obstacle whose second sample moved 0.5 nm: standing (+x frame), not turned to +y
    "sub-nanometre step": {"id": "o", "size": {"width": 1.5, "height": 0.05, "depth": 0.05}, "samples": [
        {"t": 0.0, "position": [0.01614857417, 0.7044473316431046, 0.14127088196]},
        {"t": 1.0, "position": [0.01614857417, 0.7044473321431046, 0.14127088196]}]},
}


@pytest.mark.parametrize("case", sorted(EDGE_OBSTACLES))
def test_the_check_reads_edge_scenarios_as_the_reference_does(case):
    """The reference's exact distance is the truth: both cases touch the robot; the check must flag them and
    its separation bound must not exceed the reference's distance."""
    from paci_watchdog.check.watchdog import Watchdog
    from paci_watchdog.tools.scenario import parse_scenario

    data = _standing_ur5(EDGE_OBSTACLES[case])
    (truth,) = reference.label_data(data)
    assert truth["collision"], truth
    scenario = parse_scenario(data)
    dog = Watchdog(scenario.robot)
    dog.set_plan(scenario.plan)
    (got,) = dog.check(scenario.obstacles).obstacles
    assert got.collision and got.min_separation <= truth["min_distance"] + 1e-9, (got, truth)
