"""Property-based fuzzing of the inputs: plans, obstacle snapshots, scenario files.

Properties: nothing raises; bad input gives ERROR with a reason and every remaining segment flagged;
a later valid message is judged exactly as the offline check judges it.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Duration
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.core.errors import InputError
from paci_watchdog.ros.build import plan_msg_from_arrays, to_stamp
from paci_watchdog.ros.decode import stamp_ns
from paci_watchdog.session.records import stamp_text
from paci_watchdog.session.session import ERROR, OK, SessionConfig, WatchdogSession
from paci_watchdog.tools.scenario import parse_scenario
from test.feeding import edge

from ..conftest import SCENARIOS
from ..ros_harness import offline, scenario_inputs

NOW = 1_800_000_000 * 1_000_000_000
UR5 = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
REFERENCE = SCENARIOS / "s101_0002_ur5_time_shift.yaml"
FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                      HealthCheck.function_scoped_fixture])

floats = st.one_of(st.floats(-4, 4), st.sampled_from([math.nan, math.inf, -math.inf, 0.0, 1e300]))
stamps = st.one_of(st.just(0), st.integers(NOW - 10**12, NOW + 10**12), st.sampled_from([1, NOW, 2**62]))


@st.composite
def plans(draw) -> JointTrajectory:
    names = draw(st.one_of(st.just(UR5), st.lists(st.sampled_from(UR5 + ["nope", "", "elbow"]), max_size=8)))
    count = draw(st.integers(0, 12))
    msg = JointTrajectory(joint_names=list(names))
    msg.header.stamp = to_stamp(draw(stamps))
    msg.header.frame_id = draw(st.sampled_from(["", "world", "/world", "camera"]))
    t = 0
    for _ in range(count):
        t += draw(st.integers(-200_000_000, 400_000_000))
        t = max(t, 0)
        width = draw(st.one_of(st.just(len(names)), st.integers(0, 9)))
        msg.points.append(JointTrajectoryPoint(positions=[draw(floats) for _ in range(width)],
                                               time_from_start=Duration(sec=t // 10**9, nanosec=t % 10**9)))
    return msg


@st.composite
def snapshots(draw, start_ns: int) -> MarkerArray:
    markers = []
    for _ in range(draw(st.integers(0, 12))):
        m = Marker(ns=draw(st.sampled_from(["a", "b", ""])), id=draw(st.integers(0, 5)),
                   type=draw(st.sampled_from([Marker.SPHERE, Marker.CUBE, Marker.CYLINDER, Marker.ARROW,
                                              Marker.TEXT_VIEW_FACING])),
                   action=draw(st.sampled_from([Marker.ADD, Marker.ADD, Marker.DELETE, Marker.DELETEALL])))
        m.header.stamp = to_stamp(max(draw(st.one_of(st.integers(start_ns - 10**9, start_ns + 5 * 10**9),
                                                          stamps)), 0))
        m.header.frame_id = draw(st.sampled_from(["", "world", "base_link"]))
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (draw(floats) for _ in range(3))
        m.scale.x, m.scale.y, m.scale.z = (draw(st.one_of(st.floats(-1, 2), st.just(math.nan))) for _ in range(3))
        m.pose.orientation.w = 1.0
        m.text = draw(st.sampled_from(["", "growth_rate=0.1", "growth_rate=-1", "growth_rate=x"]))
        markers.append(m)
    return MarkerArray(markers=markers)


@pytest.fixture(scope="module")
def reference():
    return offline(REFERENCE)


def _assert_fail_safe_or_judged(session, judgement, now, plan_msg):
    """plan_msg: the JointTrajectory the session was given (the truth for the segments to flag)."""
    state = session.plan_state
    assert judgement.level in (0, 1, 2)
    if judgement.level == ERROR:
        assert judgement.message.startswith("cannot judge: ") and len(judgement.message) > 20
        if state is not None:
            # a first point in the future means an approach from an unknown state: segment -1 too, as does a
            # lone point (the controller goes there from wherever the robot is, at once at time 0)
            points = plan_msg.points
            first_t = points[0].time_from_start.sec + points[0].time_from_start.nanosec * 1e-9 if points else 0.0
            t_now = (now - state.start_ns) * 1e-9
            if state.plan is None:
                approach = first_t > 0 or state.point_count == 1
                expected = [-1] * int(approach) + list(range(max(state.point_count - 1, 0)))
            else:
                times = state.plan.times
                current = int(np.clip(np.searchsorted(times, t_now, side="right") - 1, 0, len(times) - 2))
                expected = [-1] * int(bool(times[0] > 0 and t_now < times[0])) + list(range(current, len(times) - 1))
            assert judgement.at_risk_segments == expected
    else:
        assert state is None or state.plan is not None  # OK/WARN only for a plan that was built


def _assert_recovers(session, scenario, expected, now):
    plan_msg, markers = scenario_inputs(scenario, now + 20 * 10**9)
    edge(session).on_plan(plan_msg, now)
    edge(session).on_obstacles(markers, now)
    judgement = session.judge(now)
    assert judgement.level == 1 and judgement.at_risk_segments == expected.at_risk_segments


@FUZZ
@given(msg=plans(), offset=st.integers(-10**10, 10**10), as_bytes=st.booleans())
def test_fuzzed_plans_never_raise_and_fail_safe(ur5, reference, msg, offset, as_bytes):
    """As message objects (the bag path before) and as CDR bytes (the node's raw subscription)."""
    scenario, expected = reference
    session = WatchdogSession(ur5, SessionConfig(max_prediction_lead=60.0))  # predictions for plans 20 s ahead
    now = NOW + offset
    edge(session).on_obstacles(MarkerArray(), now)  # an empty world: a valid plan is judged, not refused for lack of it
    edge(session).on_plan(serialize_message(msg) if as_bytes else msg, now)
    _assert_fail_safe_or_judged(session, session.judge(now), now, msg)
    _assert_recovers(session, scenario, expected, now + 10**9)


@FUZZ
@given(data=st.data())
def test_fuzzed_obstacle_snapshots_never_raise_and_fail_safe(ur5, reference, data):
    scenario, expected = reference
    session = WatchdogSession(ur5, SessionConfig(max_prediction_lead=60.0))  # predictions for plans 20 s ahead
    start = NOW + 20 * 10**9
    plan_msg, _ = scenario_inputs(scenario, start)
    edge(session).on_plan(plan_msg, NOW)
    edge(session).on_obstacles(data.draw(snapshots(start)), NOW)
    judgement = session.judge(NOW)
    _assert_fail_safe_or_judged(session, judgement, NOW, plan_msg)
    if judgement.level == ERROR:
        assert judgement.at_risk_segments == list(range(scenario.plan.segment_count))
    _assert_recovers(session, scenario, expected, NOW + 10**9)


def test_huge_plan_and_many_obstacles_are_judged_or_refused_clearly(ur5):
    count = 100_000
    t = np.arange(count) * 0.01
    q = np.zeros((count, 6)) + 0.3 * np.sin(t[:, None] * 0.5)
    msg = plan_msg_from_arrays(UR5, t, q, NOW + 10**9)
    session = WatchdogSession(ur5, SessionConfig.from_values({"uncertainty_growth_rate": 0.0}))
    edge(session).on_plan(msg, NOW)
    markers = MarkerArray()
    for i in range(1000):
        for step in range(2):
            m = Marker(ns=f"o{i}", id=step, type=Marker.SPHERE, action=Marker.ADD)
            m.header.stamp = to_stamp(NOW + step * 10**9)
            m.pose.position.x, m.pose.position.y = 3.0 + 0.01 * i, 2.0
            m.scale.x = m.scale.y = m.scale.z = 0.3
            markers.markers.append(m)
    edge(session).on_obstacles(markers, NOW)
    judgement = session.judge(NOW)
    # every obstacle stands 3 m or more from the UR5's base (it reaches 0.85 m): judged clear
    assert judgement.level == OK and judgement.at_risk_segments == [], judgement.message
    assert judgement.values["obstacles"] == "1000" and judgement.min_separation > 1.5
    # growing at 0.05 m/s (never vanishing), they reach the arm after about a minute of the 1000 s plan:
    # judged as a collision that late, or refused as too large a check, never clear
    growing = WatchdogSession(ur5, SessionConfig())
    edge(growing).on_plan(msg, NOW)
    edge(growing).on_obstacles(markers, NOW)
    judgement = growing.judge(NOW)
    assert (judgement.level == 1 and judgement.time_to_collision > 40.0) or (
        judgement.level == ERROR and "robot-obstacle pairs" in judgement.message and judgement.at_risk_segments)
    small = WatchdogSession(ur5, SessionConfig(settings=SessionConfig().settings.__class__(max_slabs=1000)))
    edge(small).on_plan(msg, NOW)
    refused = small.judge(NOW)
    assert refused.level == ERROR and "max_slabs" in refused.message
    assert refused.at_risk_segments == list(range(count - 1))


def _mutations(base: dict):
    """Scenario dicts with one field broken: removed, retyped, NaN, negative or emptied."""
    paths = [("plan",), ("plan", "joint_names"), ("plan", "points"), ("robot",), ("robot", "model"),
             ("obstacles",), ("obstacles", 0, "size"), ("obstacles", 0, "size", "width"), ("obstacles", 0, "samples"),
             ("obstacles", 0, "growth_rate"), ("obstacles", 0, "id"), ("plan", "points", 0, "t"),
             ("plan", "points", 1, "positions"), ("obstacles", 0, "samples", 0, "position")]
    values = st.sampled_from([None, "text", -1.0, math.nan, [], {}, [1, 2], 0, True, "__delete__"])
    return st.tuples(st.sampled_from(paths), values)


@FUZZ
@given(change=_mutations({}))
def test_fuzzed_scenario_files_give_input_errors_only(change):
    base = yaml.safe_load(REFERENCE.read_text())
    data = copy.deepcopy(base)
    path, value = change
    node = data
    for key in path[:-1]:
        node = node[key]
    if value == "__delete__":
        del node[path[-1]]
    else:
        node[path[-1]] = value
    try:
        scenario = parse_scenario(data)
    except InputError as exc:
        assert str(exc)
        return
    dog = Watchdog(scenario.robot)
    dog.set_plan(scenario.plan)
    verdict = dog.check(scenario.obstacles)  # a mutation that is still valid must still be judged
    assert [o.id for o in verdict.obstacles] == [o.id for o in scenario.obstacles]
    for o in verdict.obstacles:
        assert (o.first_collision_time is not None) == o.collision
        assert set(o.at_risk_segments) <= set(scenario.plan.segments)
        assert o.collision == (o.min_separation <= 0.0)


@pytest.fixture(scope="module")
def live():
    from ..ros_harness import Harness

    h = Harness(prediction_timeout=30.0, check_rate=5.0, publish_markers=False)
    h.wait_connected()
    yield h
    h.close()


@settings(max_examples=12, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_fuzzed_messages_through_dds_keep_the_node_up_and_it_recovers(live, reference, data):
    scenario, expected = reference
    start = live.now_ns() + 20 * 10**9
    if data.draw(st.booleans()):
        live.plan_pub.publish(data.draw(plans()))
    else:
        plan_msg, _ = scenario_inputs(scenario, start)
        live.plan_pub.publish(plan_msg)
        drawn = data.draw(snapshots(NOW))  # drawn on a fixed clock (hypothesis replays draws), then moved
        for m in drawn.markers:
            ns = stamp_ns(m.header.stamp)
            m.header.stamp = to_stamp(ns + (start - NOW) if ns > 10**12 else ns)
        live.obstacles_pub.publish(drawn)
    live.spin(0.15)
    judgement = live.judgement()
    assert judgement is not None
    state = live.node.session.plan_state
    if judgement.level == ERROR and state is not None and state.point_count >= 2:
        assert judgement.at_risk_segments  # flagged, never clear
    plan_msg, markers = scenario_inputs(scenario, start)
    live.plan_pub.publish(plan_msg)
    live.obstacles_pub.publish(markers)
    live.settle(lambda j: j.level == 1 and j.values.get("plan stamp") == stamp_text(start)
                and j.values.get("obstacles") == "1" and j.at_risk_segments == expected.at_risk_segments)


def test_cli_rejects_broken_files_with_exit_2_and_no_traceback(tmp_path):
    import subprocess
    import sys

    base = yaml.safe_load(REFERENCE.read_text())
    cases = {"nan_width": ("obstacles", 0, "size", "width", math.nan), "no_plan": ("plan", None),
             "bad_joint": ("plan", "joint_names", 0, "no_such_joint"), "text": None}
    for name, change in cases.items():
        path = tmp_path / f"{name}.yaml"
        if change is None:
            path.write_text("{{{ not yaml")
        else:
            data = copy.deepcopy(base)
            node = data
            for key in change[:-2]:
                node = node[key]
            if change[-1] is None:
                del node[change[-2]]
            else:
                node[change[-2]] = change[-1]
            path.write_text(yaml.safe_dump(data))
        proc = subprocess.run([sys.executable, "-m", "paci_watchdog", "check", str(path)], capture_output=True,
                              text=True)
        assert proc.returncode == 2, (name, proc.stdout, proc.stderr)
        assert "error:" in proc.stderr and "Traceback" not in proc.stderr, name
