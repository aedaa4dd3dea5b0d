"""What a fail-safe verdict flags: every segment the robot may still move through, whichever plan it runs.

Truth comes from outside the code under test: the labelled scenario's at-risk segments, the controller's
rules (the Jazzy joint_trajectory_controller refuses an empty trajectory, unknown joints and times that do
not increase, and keeps running the trajectory it has: validate_trajectory_msg), and where a robot that
runs late truly is (its measured positions, made here from the plan at a known delay).
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
import re

import numpy as np
import pytest
from nav_msgs.msg import Path
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.obstacles import make_obstacle
from paci_watchdog.core.plan import make_plan
from paci_watchdog.ros.build import obstacles_to_markers, plan_msg_from_arrays, plan_to_msg, to_stamp
from paci_watchdog.session.session import ERROR, OK, WARN, Judgement, SessionConfig, WatchdogSession
from test.feeding import described, edge

from ..conftest import SCENARIOS
from ..ros_harness import offline
from .test_session_inputs import _path

NOW = 1_800_000_000 * 1_000_000_000
S = 1_000_000_000
COLLIDING = SCENARIOS / "s101_0002_ur5_time_shift.yaml"
HOME = np.array([0.0, -0.6, 1.2, -0.6, 0.0, 0.0])


@pytest.fixture(scope="module")
def colliding():
    return offline(COLLIDING)


def _assert_fails_safe(j: Judgement) -> None:
    """An ERROR never publishes the numbers of "clear", whatever it flags."""
    assert j.level == ERROR, j.message
    assert j.time_to_collision == 0.0 and j.min_separation == -math.inf


def _refused_plans(joints: list[str], stamp_ns: int) -> dict[str, object]:
    empty = JointTrajectory(joint_names=joints)
    empty.header.stamp = to_stamp(stamp_ns)
    q = np.zeros((2, len(joints)))
    unknown = plan_msg_from_arrays([*joints[:-1], "no_such_joint"], np.array([0.0, 1.0]), q, stamp_ns)
    backwards = plan_msg_from_arrays(joints, np.array([1.0, 0.5]), q, stamp_ns)
    return {"empty": empty, "empty, bytes": serialize_message(empty), "unknown joint": serialize_message(unknown),
            "times backwards": serialize_message(backwards), "cut short": serialize_message(backwards)[:40]}


@pytest.mark.parametrize("case", ["empty", "empty, bytes", "unknown joint", "times backwards", "cut short"])
def test_a_plan_the_controller_refuses_leaves_the_running_plan_flagged(ur5, colliding, case):
    """A plan that cannot be judged replaces the judged one in the watchdog, but the controller refuses such a
    plan and keeps running the old one: ERROR, and every segment the labels say is at risk stays flagged
    (with time to collision 0). A plan judged afterwards is judged on its own again."""
    scenario, expected = colliding
    start = NOW + 2 * S
    session = WatchdogSession(ur5, SessionConfig(uncertainty_growth_rate=scenario.obstacles[0].growth_rate))
    edge(session).on_plan(plan_to_msg(scenario.plan, start), NOW)
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, start), NOW)
    assert session.judge(NOW).at_risk_segments == expected.at_risk_segments
    edge(session).on_plan(_refused_plans(list(scenario.plan.joint_names), start)[case], NOW)
    j = session.judge(NOW)
    _assert_fails_safe(j)
    assert set(expected.at_risk_segments) <= set(j.at_risk_segments), j.at_risk_segments
    edge(session).on_plan(_refused_plans(list(scenario.plan.joint_names), start)["empty"], NOW)  # refused again
    assert set(expected.at_risk_segments) <= set(session.judge(NOW).at_risk_segments)
    edge(session).on_plan(plan_to_msg(scenario.plan, start), NOW)
    j = session.judge(NOW)
    assert j.level == WARN and j.at_risk_segments == expected.at_risk_segments


def test_an_error_without_a_plan_flags_the_motion_to_the_next_plan_and_publishes_no_clear_numbers(ur5):
    """Segment -1 (the approach: the motion to whatever plan comes), never [], which on ~/at_risk_segments reads
    as clear to a consumer that does not read /diagnostics."""
    session = WatchdogSession(ur5, SessionConfig())
    session.internal_errors["test"] = "a bug"
    j = session.judge(NOW)
    _assert_fails_safe(j)
    assert j.at_risk_segments == [-1]


def _swing(ur5, first: float = 0.0):
    """A 9-point UR5 plan over 4 s from `first` (segment k: plan times first + 0.5 k .. first + 0.5 (k + 1))."""
    q = np.repeat(HOME[None, :], 9, axis=0)
    q[:, 0] = np.linspace(-1.0, 1.0, 9)
    return make_plan(ur5, list(ur5.joint_names[:6]), np.linspace(first, first + 4.0, 9), q)


def _joint_states(ur5, positions: np.ndarray, stamp_ns: int) -> JointState:
    msg = JointState(name=list(ur5.joint_names[:6]), position=[float(v) for v in positions])
    msg.header.stamp = to_stamp(stamp_ns)
    return msg


def _far_person() -> MarkerArray:
    return obstacles_to_markers([make_obstacle("p", 0.1, 0.1, 0.1, [0.0], [[3.0, 3.0, 3.0]])], NOW)


@pytest.mark.parametrize("cause", ["sweep rebuilt", "joint_states refused"])
def test_a_late_robot_stays_flagged_when_its_progress_on_the_plan_is_not_known(ur5, cause):
    """The robot runs 1.5 s late, measured by joint_states. The watchdog then fails safe after a parameter
    change rebuilt the sweep (the plan's motion unchanged: its measured progress carries over) or while every
    joint_states message was refused (no progress known: flagged from the plan's start): the segment where the
    robot truly is (from the delay) stays flagged, never dropped by the nominal clock."""
    plan, delay = _swing(ur5), 1.5
    session = WatchdogSession(ur5, SessionConfig(joint_states_timeout=0.2, prediction_timeout=100.0))
    edge(session).on_plan(plan_to_msg(plan, NOW), NOW - S // 2)
    for t in np.arange(-0.3, 2.5, 0.05):
        ns = NOW + int(t * S)
        positions = plan.positions_at(np.array([max(t - delay, 0.0)]))[0, :6]
        if cause == "joint_states refused":
            positions = positions.copy()
            positions[5] = math.nan
        edge(session).on_joint_states(_joint_states(ur5, positions, ns), ns)
        edge(session).on_obstacles(_far_person(), ns)
        j = session.judge(ns)
    if cause == "sweep rebuilt":
        assert j.level == OK, j.message  # measured, late, clear
        cfg = session.config
        session.set_config(dataclasses.replace(cfg, settings=dataclasses.replace(
            cfg.settings, safety_margin=cfg.settings.safety_margin + 0.01)))
    now = 3.0
    edge(session).on_obstacles(_far_person(), NOW + int(now * S))
    j = session.judge(NOW + int(now * S))  # joint_states stopped (or refused): fail safe
    _assert_fails_safe(j)
    truly_in = int((now - delay) / 0.5)  # the robot's segment at plan time now - delay
    assert truly_in in j.at_risk_segments, j.at_risk_segments
    if cause == "sweep rebuilt":  # the same motion: its measured progress stands (the first segment was passed)
        assert j.at_risk_segments == list(range(1, 8)), j.at_risk_segments


def test_a_clock_jump_keeps_the_approach_of_a_plan_that_starts_ahead_flagged(ur5):
    """A plan whose first point lies 1.5 s after its stamp: the robot moves there from where it stands
    (segment -1). After the clock jumps back, the fail-safe still flags that approach."""
    plan = _swing(ur5, first=1.5)
    session = WatchdogSession(ur5, SessionConfig(prediction_timeout=100.0))
    stand = HOME.copy()
    stand[0] = -1.6
    edge(session).on_joint_states(_joint_states(ur5, stand, NOW - S // 10), NOW - S // 10)
    edge(session).on_obstacles(_far_person(), NOW - S // 10)
    edge(session).on_plan(plan_to_msg(plan, NOW), NOW - S // 10)
    edge(session).on_joint_states(_joint_states(ur5, stand, NOW + S // 2), NOW + S // 2)
    assert session.judge(NOW + S // 2).level == OK
    j = session.judge(NOW - S // 2)  # the clock jumped back by 1 s
    _assert_fails_safe(j)
    assert j.at_risk_segments == [-1, *range(8)]


@pytest.mark.parametrize("steps, reason", [((-30.0, -29.9), "stale: the newest step of 'other' is 3"),
                                           ((3600.0, 3600.1), "future-dated: 'other' starts 3")])
def test_each_obstacle_must_be_current_not_just_one_of_them(ur5, steps, reason):
    """A prediction 30 s old (or an hour ahead) fails safe on its own; beside a fresh obstacle in the same
    snapshot it must too, naming it."""
    plan, now = _swing(ur5), NOW + 2 * S
    fresh = make_obstacle("fresh", 0.3, 1.7, 0.3, [1.9, 2.0, 2.5], [[3.0, 3.0, 0.8]] * 3)
    other = make_obstacle("other", 0.3, 1.7, 0.3, list(steps), [[4.0, -3.0, 0.8]] * 2)
    for obstacles in ([fresh], [other], [other, fresh], [fresh, other]):
        session = WatchdogSession(ur5, SessionConfig(prediction_timeout=0.5, require_joint_states=False))
        edge(session).on_plan(plan_to_msg(plan, NOW), NOW)
        edge(session).on_obstacles(obstacles_to_markers(obstacles, NOW), now)
        j = session.judge(now)
        if obstacles == [fresh]:
            assert j.level == OK, j.message
        else:
            _assert_fails_safe(j)
            assert reason in j.message, j.message


# ------------------------------------------------ configuration and sources that could leave a person unwatched
@pytest.mark.parametrize("sizes", [(0.0,), (0.6, 0.8), (0.6, 0.8, 0.0), (0.6, 0.8, 0.8, 0.5)])
def test_a_path_topic_without_its_size_is_refused_not_left_unwatched(sizes):
    """A path obstacle needs a positive width, height and depth per topic: anything else is refused when the
    configuration is made (the node cannot start with it), never a path topic silently not subscribed."""
    with pytest.raises(InputError, match="path_sizes needs a positive width, height and depth for each of the 1"):
        SessionConfig(path_topics=("person_path",), path_sizes=sizes)
    SessionConfig(path_topics=("person_path",), path_sizes=(0.6, 0.8, 0.8))  # the right count: taken


@pytest.mark.parametrize("arguments,reason", [
    (["-p", "path_topics:=[person_path]", "-p", "path_sizes:=[0.6, 0.8]"], "cannot start: path_sizes needs a positive"),
    (["-p", "safety_margin:=0"], "cannot start: parameter 'safety_margin'"),  # an integer for a double: rclpy refuses
    (["-p", "check_rate:=0.0"], "cannot start: parameter 'check_rate'"),  # outside the declared range
    (["-p", "path_sizes:=[]"], "write [__none__] for none"),  # an empty list: ROS cannot type it
    (["--params-file", "/nonexistent/paci.yaml"], "cannot start: failed to initialize rcl: Couldn't parse params "
     "file: '--params-file /nonexistent/paci.yaml'. Error: Error opening YAML file\n"),  # rcl's, its sources cut
    (["-p", "qos_overrides./plan.subscription.durability:=transient_lokal"],
     "cannot start: QoS override of 'plan': Unexpected QoS override for policy `durability`: `transient_lokal`"),
    (["-p", "qos_overrides./obstacles.subscription.depth:=5.0"], "cannot start: QoS override of 'obstacles': "),
    (["-p", "qos_overrides./plan.subscription.depth:=-1"], "cannot start: QoS override of 'plan': "),  # rcl refuses
    (["-p", "max_slabs:=5.0"], "expecting type 'INTEGER': max_slabs\n"),  # no "decimal point" hint for an integer
    # a path topic rclpy cannot subscribe to: was its traceback and exit code 1
    (["-p", "path_topics:=[person path]", "-p", "path_sizes:=[0.6, 0.8, 0.8]"],
     "cannot start: parameter 'path_topics': 'person path' is not a valid topic name: failed to resolve name: topic "
     "name must not contain characters other than alphanumerics"),
    (["-p", "path_topics:=['~/{person}']", "-p", "path_sizes:=[0.6, 0.8, 0.8]"],
     "cannot start: parameter 'path_topics': '~/{person}' is not a valid topic name: failed to resolve name: unknown "
     "substitution: {person}"),
])
def test_the_node_does_not_start_with_parameters_it_cannot_use(arguments, reason):
    """One line naming the problem and exit code 2, no traceback (ros2 run shows it; launch respawn sees it)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).with_name("paci_watchdog")
    env = dict(os.environ, ROS_DOMAIN_ID="77", ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.run([str(exe), "--ros-args", *arguments], env=env, capture_output=True, text=True, timeout=120)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out
    assert reason in out and "Traceback" not in out, out


def test_every_configured_path_topic_must_have_spoken_before_clear(ur5):
    """require_predictions: a path topic that never published could hold the person; an empty snapshot on
    /obstacles and one path topic heard from do not make the other one's silence "clear"."""
    scenario, expected = offline(COLLIDING)
    start = NOW + 2 * S
    session = WatchdogSession(ur5, SessionConfig(path_topics=("person_a", "person_b"),
                                                 path_sizes=(0.6, 0.8, 0.8) * 2, uncertainty_growth_rate=0.02,
                                                 prediction_timeout=30.0))
    edge(session).on_plan(plan_to_msg(scenario.plan, start), NOW)
    edge(session).on_obstacles(MarkerArray(), NOW)
    edge(session).on_path("person_a", np.array([0.6, 0.8, 0.8]), Path(), NOW)  # nobody on person_a
    j = session.judge(NOW)
    _assert_fails_safe(j)
    assert "no predictions yet on the path topics ['person_b']" in j.message, j.message
    edge(session).on_path("person_b", np.array([0.6, 0.8, 0.8]), _path(scenario.obstacles[0], start), NOW)
    j = session.judge(NOW)
    assert j.level == WARN and j.at_risk_segments == expected.at_risk_segments


def test_a_sweep_that_cannot_be_built_fails_safe_with_its_reason(ur5, colliding, monkeypatch):
    """A paper sweep too large to allocate (every size within its range) is refused before allocating, and
    any other failure while building a sweep (MemoryError, a bug) makes the plan not judgeable: ERROR with the
    reason and the plan flagged, never an exception out of the parameter callback."""
    scenario, expected = colliding
    start = NOW + 2 * S
    session = WatchdogSession(ur5, SessionConfig(uncertainty_growth_rate=scenario.obstacles[0].growth_rate))
    edge(session).on_plan(plan_to_msg(scenario.plan, start), NOW)
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, start), NOW)
    cfg = session.config
    session.set_config(dataclasses.replace(cfg, settings=dataclasses.replace(
        cfg.settings, method="paper", resolution=10000, mesh=(1000, 1000))))
    j = session.judge(NOW)
    _assert_fails_safe(j)
    assert "the paper sweep needs" in j.message and "refusing rather than allocating" in j.message, j.message
    assert set(expected.at_risk_segments) <= set(j.at_risk_segments)
    from paci_watchdog.check import watchdog

    def out_of_memory(*args, **kwargs):
        raise MemoryError("simulated")

    monkeypatch.setattr(watchdog.Watchdog, "set_plan", out_of_memory)
    session.set_config(cfg)
    j = session.judge(NOW)
    _assert_fails_safe(j)
    assert "the plan's sweep could not be built: MemoryError('simulated')" in j.message, j.message
    monkeypatch.undo()
    edge(session).on_plan(plan_to_msg(scenario.plan, start), NOW)  # sent again: built, judged
    assert session.judge(NOW).at_risk_segments == expected.at_risk_segments


@pytest.mark.parametrize("duration, value", [(1e9, 1.0), (2.0, 9e5)])
def test_a_plan_whose_motion_is_too_large_to_measure_is_refused_by_its_slab_count(ur5, duration, value):
    """A plan that lasts 1e9 s (time_from_start holds up to 2**31 s), or moves a joint by 9e5 rad in 1 s, needs
    far more slabs than max_slabs: refused as any such plan is (slab counts are floats until then, so no count
    can wrap round into an error that names numpy's repeat), saying how large its numbers are."""
    q = np.repeat(HOME[None, :], 3, axis=0)
    q[1, 0] = value
    msg = plan_msg_from_arrays(list(ur5.joint_names[:6]), np.array([0.0, 0.5, 1.0]) * duration, q, NOW)
    session = WatchdogSession(ur5, SessionConfig())
    edge(session).on_plan(serialize_message(msg), NOW)
    edge(session).on_obstacles(_far_person(), NOW)
    j = session.judge(NOW)
    _assert_fails_safe(j)
    assert j.at_risk_segments == [0, 1]
    needed = re.search(r"invalid plan: plan needs (\d+) slabs at interpolation_tolerance", j.message)
    assert needed and int(needed.group(1)) > 200000 and "the limit is max_slabs=200000" in j.message, j.message
    assert f"its largest position, velocity or acceleration is {max(value, np.abs(HOME).max()):.3g}" in j.message
    assert f"its duration {duration:.3g} s" in j.message and "repeats" not in j.message


@pytest.mark.parametrize("field, value", [("positions", 1e100), ("positions", -2e6), ("velocities", 1e300),
                                          ("velocities", 1.7e308), ("accelerations", 1e7)])
@pytest.mark.parametrize("method", ["conservative", "paper"])
def test_a_plan_value_no_robot_reaches_is_refused_naming_it(ur5, field, value, method):
    """A position of 1e100 rad or a velocity of 1e300 rad/s is no motion: the paper method judged such a plan
    "clear" (its poses at cos(1e300) are noise), and the conservative one refused it only by its slab count."""
    q, v, a = np.repeat(HOME[None, :], 3, axis=0), np.zeros((3, 6)), np.zeros((3, 6))
    {"positions": q, "velocities": v, "accelerations": a}[field][1, 2] = value
    msg = plan_msg_from_arrays(list(ur5.joint_names[:6]), np.array([0.0, 1.0, 2.0]), q, NOW, velocities=v,
                                    accelerations=a)
    session = WatchdogSession(ur5, SessionConfig.from_values({"method": method}))
    edge(session).on_plan(serialize_message(msg), NOW)
    edge(session).on_obstacles(_far_person(), NOW)
    j = session.judge(NOW)
    _assert_fails_safe(j)
    assert j.at_risk_segments == [0, 1]
    what = {"positions": "position", "velocities": "velocity", "accelerations": "acceleration"}[field]
    assert f"plan point 1 has a {what} of {value:.3g} for joint '{ur5.joint_names[2]}': beyond 1e+06" in j.message


def test_points_too_close_for_their_polynomial_are_refused(ur5):
    """Points 1e-300 s apart: the cubic's coefficients (1/T^3) overflow to inf; refused, not swept as NaN."""
    names = list(ur5.joint_names[:6])
    q = np.repeat(HOME[None, :], 3, axis=0)
    q[1, 0] += 0.1
    with pytest.raises(InputError, match=r"plan segment 0 cannot be evaluated: its polynomial overflows over its "
                                         r"1e-300 s"):
        make_plan(ur5, names, [0.0, 1e-300, 1.0], q, velocities=np.zeros((3, 6)))


def test_a_start_state_no_robot_reaches_is_refused_naming_its_joint(ur5):
    """The measured start state the approach (segment -1) starts from is held to the plan's bound too: a joint
    measured at -3e6 rad is named, not swept from (no test caught the check's loss)."""
    names = list(ur5.joint_names[:6])
    start = HOME.copy()
    start[3] = -3e6
    with pytest.raises(InputError, match=rf"initial position of joint '{names[3]}' is -3e\+06: beyond 1e\+06"):
        make_plan(ur5, names, [1.0, 2.0], np.repeat(HOME[None, :], 2, axis=0), initial_positions=start)
    assert make_plan(ur5, names, [1.0, 2.0], np.repeat(HOME[None, :], 2, axis=0),
                     initial_positions=HOME).piece_segment[0] == -1


def test_the_paper_method_refuses_a_sweep_beyond_its_grid_keys(ur5):
    """Grid keys hold plan time in 15 bits: a sweep that leaves that range would go unchecked (its cells can
    match no obstacle key), so it is refused (fail safe) instead."""
    from paci_watchdog.check.watchdog import Watchdog
    from paci_watchdog.core.errors import InputError as Refused
    from paci_watchdog.core.settings import WatchdogSettings

    plan = _swing(ur5, first=20.0)
    dog = Watchdog(ur5, WatchdogSettings(method="paper", time_step=0.05))
    dog.set_plan(plan)  # within range: built
    with pytest.raises(Refused, match="leaves the grid keys' range"):
        Watchdog(ur5, WatchdogSettings(method="paper", time_step=0.001)).set_plan(plan)


@pytest.mark.parametrize("settings, duration, width", [({}, 100.0, 1e5),
                                                      ({"grid": 1e-4, "time_step": 1e-4}, 1.5, 100.0)])
def test_the_paper_method_refuses_an_obstacle_cloud_too_large_to_allocate(ur5, settings, duration, width):
    """The paper method's obstacle cloud (a perimeter of 2 pi r / grid points at every time step) had no bound: a
    100 km wide obstacle (the largest a snapshot may hold) over a 100 s plan at the default grid and time step, or
    a 100 m one at grid and time_step 1e-4, asked for tens of billions of points: a MemoryError (or, some sizes
    smaller, the node's memory exhausted). Refused before allocating, naming the obstacle (fail safe: ERROR,
    every segment flagged); the same plan against a person of usual size is judged."""
    q = np.repeat(HOME[None, :], 4, axis=0)
    q[:, 0] = np.linspace(-1.0, 1.0, 4)
    msg = plan_msg_from_arrays(list(ur5.joint_names[:6]), np.linspace(0.0, duration, 4), q, NOW)
    session = WatchdogSession(ur5, SessionConfig.from_values({"method": "paper", **settings,
                                                             "prediction_timeout": 3600.0}))
    edge(session).on_plan(msg, NOW)
    huge = make_obstacle("huge", width, 1.8, 0.4, [0.0, duration], [[0.5, 0.0, 0.5]] * 2)
    edge(session).on_obstacles(obstacles_to_markers([huge], NOW), NOW)
    j = session.judge(NOW)
    _assert_fails_safe(j)
    assert j.at_risk_segments == [0, 1, 2]
    assert "the paper method's cloud of obstacle 'huge' needs" in j.message, j.message
    assert "refusing rather than allocating it" in j.message and "MemoryError" not in j.message, j.message
    person = make_obstacle("person", 0.6, 1.8, 0.4, [0.0, duration], [[3.0, 3.0, 0.5]] * 2)
    edge(session).on_obstacles(obstacles_to_markers([person], NOW), NOW)
    if not settings:  # a usual person at the usual grid: judged (a 1e-4 m grid makes even them too large)
        j = session.judge(NOW)
        assert (j.level, j.message) == (OK, "clear"), j.message


def test_a_plan_the_watchdog_could_not_judge_stays_flagged_when_a_refused_one_follows(ur5):
    """A judged plan, then one in another frame (the controller ignores frame_id: it may run it, the watchdog
    cannot judge it), then an empty one (refused: the controller keeps what it runs): every segment of the
    frame-error plan stays flagged beside the first plan's remaining ones."""
    session = WatchdogSession(ur5, SessionConfig(prediction_timeout=100.0))
    edge(session).on_obstacles(_far_person(), NOW)
    q = np.repeat(HOME[None, :], 3, axis=0)
    q[:, 0] = [-1.0, -0.9, -0.8]
    short = make_plan(ur5, list(ur5.joint_names[:6]), np.array([0.0, 0.5, 1.0]), q)  # segments 0 and 1
    edge(session).on_plan(plan_to_msg(short, NOW + S), NOW)
    assert session.judge(NOW).level == OK
    edge(session).on_plan(plan_to_msg(_swing(ur5), NOW + S, "map"), NOW)
    assert session.judge(NOW).at_risk_segments == list(range(8))
    edge(session).on_plan(_refused_plans(list(short.joint_names), NOW + S)["empty"], NOW)
    j = session.judge(NOW)
    _assert_fails_safe(j)
    assert j.at_risk_segments == list(range(8)), j.at_risk_segments


@pytest.mark.parametrize("plan", ["undecodable", "another frame, first point ahead"])
def test_a_clock_jump_keeps_every_segment_of_a_plan_never_judged_flagged(ur5, plan):
    """A plan that was never judged flags all its segments (an undecodable one: -1 to 999; one whose first point
    lies ahead: its approach -1 too); after the clock jumps back it still does."""
    session = WatchdogSession(ur5, SessionConfig(prediction_timeout=100.0))
    edge(session).on_obstacles(_far_person(), NOW)
    if plan == "undecodable":
        edge(session).on_plan(b"\x00\x01\x00\x00garbage", NOW)
        expected = [-1, *range(1000)]
    else:
        edge(session).on_plan(plan_to_msg(_swing(ur5, first=1.5), NOW, "map"), NOW)
        expected = [-1, *range(8)]
    assert session.judge(NOW + S // 2).at_risk_segments == expected
    j = session.judge(NOW - S // 2)  # the clock jumped back by 1 s
    _assert_fails_safe(j)
    assert j.at_risk_segments == expected, j.at_risk_segments


def test_links_drawn_without_collision_geometry_are_named_in_diagnostics():
    """A link with <visual> but no <collision> is never checked (the claim assumes the collision geometry
    contains the robot): the model names it, and so do the diagnostics of every judgement."""
    from pathlib import Path

    from paci_watchdog.core.model import load_robot

    xml = (Path(__file__).parents[1] / "urdf" / "unaligned.urdf").read_text()
    assert load_robot(urdf=xml).links_without_collision == []
    collision = '<collision><origin xyz="0.05 0 0.05"/><geometry><sphere radius="0.05"/></geometry></collision>'
    drawn = xml.replace(f'<link name="link3">\n    {collision}',
                        '<link name="link3">\n    <visual><geometry><sphere radius="0.05"/></geometry></visual>')
    assert drawn != xml
    robot = load_robot(urdf=drawn)
    assert robot.links_without_collision == ["link3"]
    j = WatchdogSession(robot, SessionConfig()).judge(NOW)
    assert j.values["links without collision geometry"] == "link3"


CHAIN_JOINTS = ["lift", "turn", "telescope", "pitch", "plunge"]


def _chain_urdf() -> str:
    from pathlib import Path

    return (Path(__file__).parents[1] / "urdf" / "prismatic_chain.urdf").read_text()


def _judged_after_robot_description(xml: str) -> tuple[str | None, Judgement]:
    """A prismatic_chain session judging a turn of its turntable against a person touching its mast (radius
    0.05 m, on the z axis from 0.1 to 0.5 m: the person's centre 0.08 m from that axis, 0.05 m in radius): WARN
    with its own URDF; then the robot_description `xml` arrives, and the same plan and person are judged."""
    from paci_watchdog.core.model import load_robot

    session = WatchdogSession(load_robot(urdf=_chain_urdf()), SessionConfig(uncertainty_growth_rate=0.0))
    q = np.zeros((3, 5))
    q[:, 1] = [0.0, 0.5, 1.0]
    edge(session).on_plan(plan_msg_from_arrays(CHAIN_JOINTS, np.array([0.0, 1.0, 2.0]), q, NOW + S), NOW)
    edge(session).on_obstacles(obstacles_to_markers([make_obstacle("p", 0.1, 0.1, 0.1, [0.0], [[0.08, 0.0, 0.3]])],
                                                   NOW), NOW)
    j = session.judge(NOW)
    assert j.level == WARN and j.at_risk_segments == [0, 1], j
    error = described(session, xml)
    return error, session.judge(NOW)


def test_a_joint_axis_of_zero_is_refused_not_judged_clear():
    """<axis xyz="0 0 0"/> loads (urdfdom and pinocchio take it), but normalising it gives NaN, every distance
    NaN, and the verdict "clear" with separation +inf. The robot_description is refused naming the joint, and
    the plan fails safe with every segment flagged."""
    xml = _chain_urdf().replace('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>')
    error, j = _judged_after_robot_description(xml)
    assert error is not None and "joint 'pitch' has a zero or non-finite axis" in error, error
    _assert_fails_safe(j)
    assert "joint 'pitch' has a zero or non-finite axis" in j.message and j.at_risk_segments == [0, 1]


@pytest.mark.parametrize("old, new, reason", [
    ('<cylinder radius="0.05" length="0.4"/>', '<cylinder radius="-0.05" length="0.4"/>',
     "collision geometry 'mast_0' has a negative, non-finite or huge size (capsule radius -0.05"),
    ('<sphere radius="0.04"/>', '<sphere radius="-0.3"/>',
     "collision geometry 'wrist_0' has a negative, non-finite or huge size (capsule radius -0.3"),
    ('<origin xyz="0 0 0.4"/>', '<origin xyz="1e300 0 0.4"/>',
     "joint 'turn' has a non-finite or far-off origin [1e+300, 0.0, 0.4] (the limit is 100000 m)"),
])
def test_collision_geometry_of_negative_or_huge_size_is_refused(old, new, reason):
    """urdfdom takes a negative radius: the capsule's radius became -0.05, the mast thinner than its axis, and
    the person touching it was judged clear. An origin 1e300 m away made squared distances overflow (and the
    plan's refusal blame the plan). The robot_description is refused naming the geometry or joint, and the plan
    fails safe with every segment flagged."""
    xml = _chain_urdf().replace(old, new)
    assert xml != _chain_urdf()
    error, j = _judged_after_robot_description(xml)
    assert error is not None and reason in error, error
    _assert_fails_safe(j)
    assert reason in j.message and j.at_risk_segments == [0, 1]


@pytest.mark.parametrize("old, new, link", [
    ('<cylinder radius="0.05" length="0.4"/>', '<cylinder radius="nan" length="0.4"/>', "mast"),
    ('<cylinder radius="0.05" length="0.4"/>', '<cylinder radius="0.05cm" length="0.4"/>', "mast"),
    ('<box size="0.3 0.3 0.1"/>', '<box size="0.3 0.3"/>', "base"),
])
def test_a_collision_element_the_urdf_parser_drops_is_refused_not_left_unchecked(old, new, link):
    """urdfdom drops a <collision> it cannot read (a radius "nan", a size with two numbers) with a line on stderr
    and loads the rest: the mast had no geometry and the person touching it was judged clear. The
    robot_description is refused naming the link, and the plan fails safe with every segment flagged."""
    xml = _chain_urdf().replace(old, new)
    assert xml != _chain_urdf()
    error, j = _judged_after_robot_description(xml)
    reason = f"the URDF parser could not read the <collision> geometry of links {link} (1 of 1)"
    assert error is not None and reason in error, error
    _assert_fails_safe(j)
    assert reason in j.message and j.at_risk_segments == [0, 1]


def test_a_refused_robot_description_fails_safe_before_any_plan_arrives(ur5):
    """A robot_description that cannot be used leaves the watchdog unable to judge whatever plan comes: ERROR
    naming it and segment -1 flagged (the motion to that plan), not OK "waiting for a plan" with the empty list
    that reads as clear; a usable one clears it."""
    session = WatchdogSession(ur5, SessionConfig())
    assert session.judge(NOW).level == OK
    error = described(session, _chain_urdf().replace('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'))
    assert error is not None
    j = session.judge(NOW)
    _assert_fails_safe(j)
    assert j.message == f"cannot judge: {error}" and j.at_risk_segments == [-1]
    assert described(session, _chain_urdf()) is None
    j = session.judge(NOW)
    assert j.level == OK and j.message == "waiting for a plan" and j.at_risk_segments == []


@pytest.mark.parametrize("data, reason", [
    ("", "robot_description rejected: it is not URDF XML: empty"),
    ("  \n", "robot_description rejected: it is not URDF XML: empty"),
    ("hello", "robot_description rejected: it is not URDF XML: 'hello'"),
    (str(pathlib.Path(__file__).parents[1] / "urdf" / "prismatic_chain.urdf"),
     "robot_description rejected: it is not URDF XML: "),
])
def test_a_robot_description_that_is_not_xml_is_named_so_and_never_opened_as_a_file(ur5, data, reason):
    """robot_description carries the URDF itself: an empty one was reported as "URDF file not found: " and any
    other text was opened as a file path on the watchdog's machine (a URDF file there replaced the model)."""
    session = WatchdogSession(ur5, SessionConfig(require_predictions=False))
    msg = plan_msg_from_arrays(list(ur5.joint_names), np.array([0.0, 1.0]), np.repeat(HOME[None, :], 2, axis=0),
                                    NOW)
    edge(session).on_plan(serialize_message(msg), NOW)
    error = described(session, data)
    assert error is not None and error.startswith(reason), error
    assert session.robot is ur5
    j = session.judge(NOW)
    _assert_fails_safe(j)
    assert j.message == f"cannot judge: {error}" and j.at_risk_segments == [0]


def test_joint_states_naming_a_joint_twice_name_that_joint(ur5):
    """Which joint a driver reports twice is what there is to fix: the refusal names it ("name a joint twice"
    did not), and every segment of the plan stays flagged."""
    plan = _swing(ur5)
    session = WatchdogSession(ur5, SessionConfig())
    edge(session).on_plan(plan_to_msg(plan, NOW), NOW)
    edge(session).on_obstacles(_far_person(), NOW)
    names = list(ur5.joint_names[:6])
    msg = JointState(name=[*names, "elbow_joint"], position=[*plan.positions[0].tolist(), 0.3])
    msg.header.stamp = to_stamp(NOW)
    edge(session).on_joint_states(msg, NOW)
    j = session.judge(NOW)
    _assert_fails_safe(j)
    assert "joint_states rejected: joint_states name the joints ['elbow_joint'] more than once" in j.message
    assert j.at_risk_segments == list(range(plan.segment_count))


@pytest.mark.parametrize("t0", [0.0, 2.0])
def test_a_lone_point_plan_the_watchdog_refuses_flags_the_motion_to_it(ur5, t0):
    """A one-point trajectory is a motion whenever its point lies: the controller goes there from wherever
    the robot stands (at once for time_from_start 0). Without a start state the watchdog cannot judge it, and
    its fail-safe must flag that motion (segment -1), not publish the empty list that means "clear"."""
    session = WatchdogSession(ur5, SessionConfig(require_predictions=False))
    msg = plan_msg_from_arrays(list(ur5.joint_names), np.array([t0]), HOME[None, :], NOW)
    edge(session).on_plan(serialize_message(msg), NOW)
    j = session.judge(NOW)
    _assert_fails_safe(j)
    assert j.at_risk_segments == [-1]


def test_a_clock_that_reads_zero_cannot_place_anything_on_the_plan(ur5, colliding):
    """ROS time 0 is use_sim_time before the first /clock: a plan stamped 0 would start "now" = 0 and, once the
    clock runs, look long finished. Judged at 0: ERROR, the plan's segments flagged, never clear."""
    scenario, expected = colliding
    session = WatchdogSession(ur5, SessionConfig(require_predictions=False))
    edge(session).on_plan(plan_to_msg(scenario.plan, 0), 0)
    j = session.judge(0)
    _assert_fails_safe(j)
    assert "clock reads 0" in j.message and set(expected.at_risk_segments) <= set(j.at_risk_segments)


def test_a_coarse_sim_clock_is_not_a_jump_but_a_leap_the_predictions_cannot_outlive_is(ur5, colliding):
    """A sim clock stepping 1 s per /clock message (a bag played fast) is a clock, not a jump: judged as before.
    A step longer than prediction_timeout (2 s here) would leave every prediction stale at once: a jump, the
    old timeline discarded, the plan's segments flagged."""
    scenario, expected = colliding
    config = SessionConfig(uncertainty_growth_rate=scenario.obstacles[0].growth_rate, prediction_timeout=2.0,
                           max_prediction_lead=60.0)  # predictions on the plan's clock, 10 s ahead
    session = WatchdogSession(ur5, config)
    start = NOW + 10 * S
    edge(session).on_plan(plan_to_msg(scenario.plan, start), NOW)
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, start), NOW)
    for step in (1 * S, 2 * S):
        session.clock_jumped_forward(step, NOW + step)
        assert session.judge(NOW + step).at_risk_segments == expected.at_risk_segments
    session.clock_jumped_forward(2 * S + 1, NOW + 4 * S + 1)
    j = session.judge(NOW + 4 * S + 1)
    _assert_fails_safe(j)
    assert "jumped forward" in j.message and j.at_risk_segments == list(range(scenario.plan.segment_count))


def test_a_sweep_max_slabs_allows_but_memory_cannot_hold_is_refused(ur5):
    """max_slabs takes values up to 1e8, and a sweep holds about 1.6 kB per UR5 slab: at max_slabs 1e8 a plan of
    4e6 slabs (400 s at max_slab_duration 1e-4 s) was built (6 GB, half a minute, in the plan callback), one of
    1e8 would have taken 160 GB (the node's end, without a word). A sweep beyond MAX_SLAB_CAPSULES capsule-slabs is
    refused before allocating, naming its size (fail safe: ERROR, the plan flagged); a smaller one is built."""
    from paci_watchdog.check import conservative

    q = np.repeat(HOME[None, :], 2, axis=0)
    q[1, 0] += 0.1
    values = {"max_slabs": 100_000_000, "max_slab_duration": 1e-4, "prediction_timeout": 3600.0}
    for duration, built in ((400.0, False), (1.0, True)):
        session = WatchdogSession(ur5, SessionConfig.from_values(values))
        edge(session).on_plan(plan_msg_from_arrays(list(ur5.joint_names[:6]), np.array([0.0, duration]), q, NOW), NOW)
        edge(session).on_obstacles(_far_person(), NOW)
        j = session.judge(NOW)
        if built:
            assert (j.level, j.message) == (OK, "clear"), j.message
            continue
        _assert_fails_safe(j)
        assert j.at_risk_segments == [0]
        assert (f"plan needs 4000000 slabs x {len(ur5.capsules)} capsules" in j.message
                and f"the limit is {conservative.MAX_SLAB_CAPSULES} whatever max_slabs (100000000) allows" in j.message
                and "refusing rather than allocating it" in j.message), j.message


ONE_CAPSULE_URDF = """<robot name="one_capsule"><link name="base"/><link name="arm"><collision>
<origin xyz="0 0 0.25"/><geometry><cylinder radius="0.05" length="0.5"/></geometry></collision></link>
<joint name="swing" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
<limit lower="-3" upper="3" effort="1" velocity="1"/></joint></robot>"""


@pytest.mark.parametrize("share, refused", [(0.85, True), (1.15, False)])
def test_the_slab_capsule_bound_counts_what_a_sweep_of_few_capsules_takes(monkeypatch, share, refused):
    """A slab holds about 190 bytes of its own (times, indices, its robot sphere) beside its capsules' 176 each:
    the bound counted capsules only, at 200 bytes each, so a one-capsule robot's sweep took 366 bytes per
    slab-capsule and one at the limit about 9 GB, not the 5 GB it stands for. The bound is checked against what
    build_sweep really holds at its peak: a sweep a little above it is refused, one a little below it built."""
    import tracemalloc

    from paci_watchdog.check import conservative
    from paci_watchdog.check.watchdog import WatchdogSettings
    from paci_watchdog.core.model import load_robot

    robot = load_robot(urdf=ONE_CAPSULE_URDF)
    assert len(robot.capsules) == 1
    plan = make_plan(robot, ["swing"], [0.0, 5.0], [[0.0], [0.1]])
    settings = WatchdogSettings(max_slabs=1_000_000, max_slab_duration=1e-4)  # 50 000 slabs
    tracemalloc.start()
    try:
        conservative.build_sweep(robot, plan, settings)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    monkeypatch.setattr(conservative, "MAX_SLAB_CAPSULES", int(share * peak / conservative.SLAB_CAPSULE_BYTES))
    if refused:
        with pytest.raises(InputError, match="refusing rather than allocating it"):
            conservative.build_sweep(robot, plan, settings)
    else:
        assert len(conservative.build_sweep(robot, plan, settings).slab_start) == 50_000
