"""The start state the controller takes (issue 29): a moving start (version-3 scenario keys), continuous joints'
wrap-around read from the scenario's robot, a replacing plan starting from the running plan's commanded state,
the plans `check` must refuse, and the segment reported at a knot.

Truth is computed here: the approach's boundary values are the given numbers, wrapped starts by arithmetic on the
angles, commanded velocities and accelerations by finite differences of positions_at (not the derivative formula
under test), the knot convention from the plan's own times.
"""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.plan import APPROACH, make_plan
from paci_watchdog.tools import cli
from paci_watchdog.tools.scenario import load_scenario

UR5 = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
KINOVA = [f"j2s6s200_joint_{i}" for i in range(1, 7)]


def _scenario(tmp_path: Path, robot: dict, points: list[dict], name: str = "s") -> Path:
    data = {"name": name, "robot": robot, "plan": {"joint_names": UR5 if robot.get("model", "ur5") == "ur5" else KINOVA,
                                                   "points": points},
            "obstacles": [{"id": "far", "size": {"width": 0.1, "height": 0.1},
                           "samples": [{"t": 0.0, "position": [5.0, 5.0, 5.0]}]}]}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _check(*argv: str) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = cli.main(["check", *argv])
    return code, err.getvalue()


def _derivatives(plan, names, robot, t: float, h: float = 1e-5) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration at t by central differences of the sampled positions (one-sided at t = 0)."""
    idx = [robot.idx_q[n] for n in names]
    q = plan.positions_at(np.array([t, t + h, t + 2 * h, t - h]))[:, idx]
    if t - h < plan.window[0]:
        return (-3 * q[0] + 4 * q[1] - q[2]) / (2 * h), (q[0] - 2 * q[1] + q[2]) / h**2
    return (q[1] - q[3]) / (2 * h), (q[1] - 2 * q[0] + q[3]) / h**2


def test_a_moving_start_from_the_scenario_file_starts_the_approach_with_its_velocity(tmp_path, ur5):
    start_v = [0.4, -0.3, 0.2, 0.0, 0.1, -0.5]
    start_a = [1.0, 0.5, -0.5, 0.2, 0.0, 0.3]
    path = _scenario(tmp_path, {"model": "ur5", "initial_positions": [0.0] * 6, "initial_velocities": start_v,
                                "initial_accelerations": start_a},
                     [{"t": 1.0, "positions": [0.5] * 6, "velocities": [0.0] * 6, "accelerations": [0.0] * 6},
                      {"t": 2.0, "positions": [1.0] * 6, "velocities": [0.0] * 6, "accelerations": [0.0] * 6}])
    scenario = load_scenario(str(path))
    v, a = _derivatives(scenario.plan, UR5, ur5, 0.0)
    np.testing.assert_allclose(v, start_v, atol=1e-4)
    np.testing.assert_allclose(a, start_a, atol=1e-3)
    # and at rest without the keys (version 2 files unchanged)
    data = yaml.safe_load(path.read_text())
    del data["robot"]["initial_velocities"], data["robot"]["initial_accelerations"]
    path.write_text(yaml.safe_dump(data))
    v, a = _derivatives(load_scenario(str(path)).plan, UR5, ur5, 0.0)
    np.testing.assert_allclose(v, 0.0, atol=1e-4)
    np.testing.assert_allclose(a, 0.0, atol=1e-3)


def test_a_scenario_wraps_the_continuous_joints_of_its_robot_only(tmp_path):
    """Kinova joints 1, 4, 6 are continuous: their start moves by whole turns to within pi of points[0]."""
    start = [-2.77, 1.24, 1.84, -4.32, 2.01, 5.0]
    first = [2.29, 1.84, 1.88, -0.51, 2.37, -1.49]
    path = _scenario(tmp_path, {"model": "kinova", "initial_positions": start},
                     [{"t": 0.6, "positions": first}, {"t": 1.2, "positions": first}])
    scenario = load_scenario(str(path))
    robot = scenario.robot
    got = scenario.plan.positions_at(np.array([0.0]))[0, [robot.idx_q[n] for n in KINOVA]]
    want = list(start)
    for j in (0, 3, 5):  # the nearest start a whole number of turns away
        turns = round((first[j] - start[j]) / (2 * math.pi))
        want[j] = start[j] + 2 * math.pi * turns
        assert abs(want[j] - first[j]) < math.pi
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert want[0] != start[0] and want[3] != start[3] and want[5] != start[5]  # each really wrapped


@pytest.mark.parametrize("robot,message", [
    ({"model": "ur5", "initial_velocities": [0.0] * 6}, "needs 'robot.initial_positions'"),
    ({"model": "ur5", "initial_positions": [0.0] * 6, "initial_velocities": [0.0] * 5},
     "'robot.initial_velocities' must have 6 numbers"),
    ({"model": "ur5", "initial_positions": [0.0] * 6, "initial_velocites": [0.0] * 6},
     "unknown key 'robot.initial_velocites' \\(did you mean 'initial_velocities'\\?\\)"),
    ({"model": "ur5", "initial_positions": [0.0] * 6, "initial_accelerations": [0.0, 0.0, 0.0, 0.0, 0.0, 2e6]},
     "initial acceleration of joint 'wrist_3_joint' is 2e\\+06"),
])
def test_a_malformed_start_state_is_refused_naming_it(tmp_path, robot, message):
    path = _scenario(tmp_path, robot, [{"t": 1.0, "positions": [0.5] * 6}, {"t": 2.0, "positions": [1.0] * 6}])
    with pytest.raises(InputError, match=message):
        load_scenario(str(path))


def test_check_refuses_a_plan_the_controller_does_not_interpolate_with_exit_2(tmp_path):
    bad = _scenario(tmp_path, {"model": "ur5"}, [
        {"t": 0.0, "positions": [0.0] * 6, "velocities": [0.0] * 6, "accelerations": [0.0] * 6},
        {"t": 1.0, "positions": [0.5] * 6, "accelerations": [0.0] * 6},
        {"t": 2.0, "positions": [1.0] * 6}], name="quirk")
    good = _scenario(tmp_path, {"model": "ur5"}, [{"t": 0.0, "positions": [0.0] * 6},
                                                  {"t": 1.0, "positions": [0.5] * 6}], name="good")
    code, err = _check(str(bad))
    assert code == cli.EXIT_BAD_INPUT
    assert "plan segment 0 (points 0 to 1) cannot be executed" in err and "point 1 has no velocities" in err
    assert len(err.strip().splitlines()) == 1
    assert _check(str(good))[0] == cli.EXIT_CLEAR


def test_a_replacing_plan_starts_from_the_running_plans_commanded_state(ur5):
    """The open-loop controller's start for a new plan is its last command: the running plan's commanded state at
    the switch, mapped by joint name. The replacing plan's approach starts there, with that velocity."""
    rng = np.random.default_rng(5)
    running = make_plan(ur5, UR5, [0.0, 0.7, 1.5, 2.2], rng.uniform(-1, 1, (4, 6)), None,
                        rng.uniform(-1, 1, (4, 6)), rng.uniform(-2, 2, (4, 6)))
    switch = 1.1
    state = running.commanded_state(switch)
    v, a = _derivatives(running, UR5, ur5, switch)
    np.testing.assert_allclose(state.velocities, v, atol=1e-5)
    np.testing.assert_allclose(state.accelerations, a, atol=1e-3)
    order = UR5[::-1]  # the new plan names the joints in another order
    start = state.for_joints(order)
    new = make_plan(ur5, order, [0.8, 1.6], rng.uniform(-1, 1, (2, 6)), None, [[0.0] * 6] * 2, [[0.0] * 6] * 2,
                    start.positions, initial_velocities=start.velocities, initial_accelerations=start.accelerations)
    idx = [ur5.idx_q[n] for n in UR5]
    np.testing.assert_allclose(new.positions_at(np.array([0.0]))[0, idx],
                               running.positions_at(np.array([switch]))[0, idx], atol=1e-12)
    v_new, a_new = _derivatives(new, UR5, ur5, 0.0)
    np.testing.assert_allclose(v_new, v, atol=1e-4)
    np.testing.assert_allclose(a_new, a, atol=2e-3)
    assert new.segment_at(np.array([0.0]))[0] == APPROACH
    with pytest.raises(InputError, match="no value for joints"):
        state.for_joints(["not_a_joint"])


def test_past_the_end_the_command_is_the_last_point_and_zeros_for_what_it_lacks(ur5):
    plan = make_plan(ur5, UR5, [0.0, 1.0], [[0.0] * 6, [1.0] * 6], None, [[0.0] * 6, [0.5] * 6])
    for t in (1.0, 5.0):
        state = plan.commanded_state(t)
        assert state.positions.tolist() == [1.0] * 6 and state.velocities.tolist() == [0.5] * 6
        assert state.accelerations.tolist() == [0.0] * 6


def test_at_a_knot_the_segment_that_starts_there_counts(ur5):
    """Also for a time that misses the knot by a float rounding (a sum of durations), as the controller's whole
    nanoseconds would not; the approach up to points[0]; the last segment from the end on."""
    durations = [0.1, 0.2, 0.3, 0.7]
    times = np.concatenate([[0.3], 0.3 + np.cumsum(durations)])
    plan = make_plan(ur5, UR5, times, np.linspace(0.0, 1.0, 5)[:, None].repeat(6, axis=1), initial_positions=[0.0] * 6)
    assert plan.segment_at(np.array([0.0, 0.299]))[:].tolist() == [APPROACH, APPROACH]
    for i, t in enumerate(times[:-1]):
        below = np.nextafter(t, -np.inf)
        assert plan.segment_at(np.array([t, below, t + 1e-9]))[:].tolist() == [i, i, i]
        assert plan.remaining_segments(float(t))[0] == i
    assert plan.segment_at(np.array([times[-1], times[-1] + 1.0])).tolist() == [3, 3]
    rounded = 0.3 + 0.1 + 0.2  # 0.6000000000000001 vs the stored 0.6
    assert plan.segment_at(np.array([rounded]))[0] == 2
