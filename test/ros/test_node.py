"""The node in-process: its own Context, a peer node over DDS on loopback, bounded spins."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from paci_watchdog.check.watchdog import Watchdog, WatchdogSettings
from paci_watchdog.ros.build import (
    DIAGNOSTIC_NAME,
    obstacles_to_markers,
    path_to_msg,
    plan_msg_from_arrays,
    plan_to_msg,
    to_stamp,
)
from paci_watchdog.ros.decode import stamp_ns
from paci_watchdog.ros.node import ERROR, OK, WARN
from paci_watchdog.session.records import stamp_text
from paci_watchdog.tools.scenario import load_scenario

from ..conftest import SCENARIOS
from ..ros_harness import DOMAIN_ID, Harness, offline

COLLIDING = SCENARIOS / "s101_0002_ur5_time_shift.yaml"
CLEAR = SCENARIOS / "s101_0000_ur5_normal.yaml"
LEAD_S = 20.0  # plans start this far ahead, so no segment is executed while the test runs


@pytest.fixture()
def harness():
    h = Harness(prediction_timeout=5.0, check_rate=10.0, publish_markers=True, markers_period=0.0)
    h.wait_connected()
    yield h
    h.close()


def _send(h: Harness, scenario, start_ns: int, obstacles: bool = True) -> None:
    plan = scenario.plan
    h.plan_pub.publish(plan_to_msg(plan, start_ns))
    h.spin_until(lambda: h.node.session.plan_state is not None and h.node.session.plan_state.start_ns == start_ns, 5.0)
    if obstacles:
        h.obstacles_pub.publish(obstacles_to_markers(scenario.obstacles, start_ns))


def test_plan_and_obstacles_give_the_offline_verdict_on_every_output(harness):
    scenario, expected = offline(COLLIDING)
    assert expected.collision
    start = harness.now_ns() + int(LEAD_S * 1e9)
    _send(harness, scenario, start)
    j = harness.settle(lambda j: j.level == WARN)
    assert j.at_risk_segments == expected.at_risk_segments
    assert j.time_to_collision == pytest.approx(LEAD_S + expected.first_collision_time, abs=0.5)
    assert j.min_separation == pytest.approx(expected.min_separation, abs=1e-9)
    assert harness.spin_until(lambda: harness.at_risk and harness.at_risk[-1] == expected.at_risk_segments)
    assert harness.spin_until(lambda: harness.last_status() is not None
                              and harness.last_status().level == DiagnosticStatus.WARN)
    status = harness.last_status()
    assert status.name == DIAGNOSTIC_NAME
    keys = {kv.key: kv.value for kv in status.values}
    for key in ("plan stamp", "at-risk segments", "time to first collision (s)", "min separation (m)",
                "closest obstacle", "method", "resolution", "last check latency (ms)"):
        assert key in keys
    assert keys["method"] == "conservative" and keys["closest obstacle"] == "obstacle_0"
    # time to collision counts down on the timer, without new input (the topics arrive in any order: wait for
    # this verdict's, not the 0 of the fail-safe judgements before the obstacles came)
    assert harness.spin_until(lambda: harness.ttc and 0.0 < harness.ttc[-1] < math.inf)
    first_ttc = harness.ttc[-1]
    harness.spin(0.5)
    assert harness.ttc[-1] < first_ttc


def test_a_new_plan_replaces_the_old_and_deleteall_clears(harness):
    colliding, _ = offline(COLLIDING)
    clear, expected_clear = offline(CLEAR)
    assert not expected_clear.collision
    start = harness.now_ns() + int(LEAD_S * 1e9)
    _send(harness, colliding, start)
    harness.settle(lambda j: j.level == WARN)
    start2 = harness.now_ns() + int(LEAD_S * 1e9)
    _send(harness, clear, start2)
    j = harness.settle(lambda j: j.level == OK and j.values["plan stamp"] == stamp_text(start2))
    assert j.at_risk_segments == [] and math.isinf(j.time_to_collision)
    # back to the colliding plan, then DELETEALL: the predictions are gone, so the plan is clear
    _send(harness, colliding, start)
    harness.settle(lambda j: j.level == WARN)
    harness.obstacles_pub.publish(MarkerArray(markers=[Marker(action=Marker.DELETEALL)]))
    j = harness.settle(lambda j: j.level == OK)
    assert j.at_risk_segments == []
    assert harness.spin_until(lambda: harness.at_risk[-1] == [])


def test_stale_predictions_fail_safe_then_recover():
    h = Harness(prediction_timeout=0.3, check_rate=20.0, publish_markers=False)
    try:
        h.wait_connected()
        scenario, _ = offline(CLEAR)
        start = h.now_ns() + int(LEAD_S * 1e9)
        _send(h, scenario, start)
        h.settle(lambda j: j.level == OK and "no obstacle" not in j.message)
        j = h.settle(lambda j: j.level == ERROR, timeout=3.0)  # the predictor went quiet
        assert "stale" in j.message
        assert j.at_risk_segments == list(range(scenario.plan.segment_count))
        h.obstacles_pub.publish(obstacles_to_markers(scenario.obstacles, start))
        h.settle(lambda j: j.level == OK)
    finally:
        h.close()


def _plan_msg(names, times, rows, start):
    return plan_msg_from_arrays(names, np.array(times, dtype=float), np.array(rows, dtype=float), start)


BAD_PLANS = {
    "unknown joint": lambda s: _plan_msg(["nope"] * 1, [0.0, 1.0], [[0.0], [0.0]], s),
    "NaN position": lambda s: _plan_msg(["shoulder_pan_joint"], [0.0, 1.0], [[0.0], [math.nan]], s),
    "times not increasing": lambda s: _plan_msg(["shoulder_pan_joint"], [0.0, 1.0, 0.5], [[0.0], [0.1], [0.2]], s),
    "one point": lambda s: _plan_msg(["shoulder_pan_joint"], [0.0], [[0.0]], s),
    "empty": lambda s: _plan_msg(["shoulder_pan_joint"], [], np.zeros((0, 1)), s),
}


@pytest.mark.parametrize("case", sorted(BAD_PLANS))
def test_bad_plans_fail_safe_with_every_segment_flagged_then_recover(harness, case):
    start = harness.now_ns() + int(LEAD_S * 1e9)
    msg = BAD_PLANS[case](start)
    harness.plan_pub.publish(msg)
    j = harness.settle(lambda j: j.level == ERROR)
    # every segment; a lone point is the motion to it (-1); an empty plan is refused and nothing runs
    assert j.at_risk_segments == ([-1] if len(msg.points) == 1 else list(range(max(len(msg.points) - 1, 0))))
    assert "invalid plan" in j.message
    status = harness.last_status() if harness.spin_until(
        lambda: harness.last_status() is not None and harness.last_status().level == DiagnosticStatus.ERROR) else None
    assert status is not None
    scenario, expected = offline(COLLIDING)
    _send(harness, scenario, start)
    j = harness.settle(lambda j: j.level == WARN)
    assert j.at_risk_segments == expected.at_risk_segments


def _markers(scenario, start, **changes):
    msg = obstacles_to_markers(scenario.obstacles, start)
    for key, value in changes.items():
        if key == "frame":
            msg.markers[0].header.frame_id = value
        elif key == "scale":
            msg.markers[0].scale.x = value
        elif key == "nan":
            msg.markers[1].pose.position.y = math.nan
        elif key == "duplicate_stamp":
            msg.markers[1].header.stamp = msg.markers[0].header.stamp
        elif key == "future":
            for m in msg.markers:
                m.header.stamp = to_stamp(stamp_ns(m.header.stamp) + int(1e12))
    return msg


@pytest.mark.parametrize("change,reason", [
    ({"frame": "camera_link"}, "frame"), ({"scale": 0.0}, "scale"), ({"nan": True}, "NaN"),
    ({"duplicate_stamp": True}, "same stamp"), ({"future": True}, "future-dated"),
])
def test_bad_obstacles_fail_safe_then_recover(harness, change, reason):
    scenario, _ = offline(CLEAR)
    start = harness.now_ns() + int(LEAD_S * 1e9)
    _send(harness, scenario, start, obstacles=False)
    harness.obstacles_pub.publish(MarkerArray())  # an empty world first: the ERROR below is the bad snapshot's
    harness.settle(lambda j: j.level == OK)
    harness.obstacles_pub.publish(_markers(scenario, start, **change))
    j = harness.settle(lambda j: j.level == ERROR)
    assert reason in j.message
    assert j.at_risk_segments == list(range(scenario.plan.segment_count))
    harness.obstacles_pub.publish(_markers(scenario, start))
    harness.settle(lambda j: j.level == OK)


def test_no_predictions_yet_fails_safe_until_a_snapshot_arrives(harness):
    scenario, _ = offline(CLEAR)
    start = harness.now_ns() + int(LEAD_S * 1e9)
    _send(harness, scenario, start, obstacles=False)
    j = harness.settle(lambda j: j.values["plan stamp"] == stamp_text(start))
    assert j.level == ERROR and j.message == "cannot judge: no predictions yet"
    assert j.at_risk_segments == list(range(scenario.plan.segment_count))
    assert harness.spin_until(lambda: harness.at_risk and harness.at_risk[-1] == j.at_risk_segments)
    harness.obstacles_pub.publish(MarkerArray())
    j = harness.settle(lambda j: j.level == OK)
    assert j.at_risk_segments == [] and j.message == "clear (no obstacle predictions)"


def test_other_marker_types_are_ignored(harness):
    scenario, _ = offline(CLEAR)
    start = harness.now_ns() + int(LEAD_S * 1e9)
    _send(harness, scenario, start, obstacles=False)
    msg = _markers(scenario, start)
    msg.markers.append(Marker(ns="text", type=Marker.TEXT_VIEW_FACING, action=Marker.ADD))
    harness.obstacles_pub.publish(msg)
    j = harness.settle(lambda j: j.level == OK and j.values.get("obstacles") == "1")
    assert j.at_risk_segments == []


def test_parameters_are_validated_and_live_changes_take_effect(harness):
    node = harness.node
    for name, value in (("method", "bogus"), ("resolution", 1), ("mesh", [8]), ("grid", -1.0)):
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, name
    assert node.get_parameter("method").value == "conservative"
    result = node.set_parameters([Parameter("robot_model", value="panda")])[0]
    assert not result.successful  # read-only
    scenario, expected = offline(CLEAR)
    start = harness.now_ns() + int(LEAD_S * 1e9)
    _send(harness, scenario, start)
    j = harness.settle(lambda j: j.level == OK and "no obstacle" not in j.message)
    base = j.min_separation
    assert base == pytest.approx(expected.min_separation, abs=1e-9)
    assert node.set_parameters([Parameter("safety_margin", value=0.1)])[0].successful
    j = harness.settle(lambda j: j.min_separation < base - 0.05)
    assert j.min_separation == pytest.approx(base - 0.1, abs=1e-6)
    assert node.set_parameters([Parameter("method", value="paper")])[0].successful
    j = harness.settle(lambda j: j.values["method"] == "paper")
    paper = Watchdog(scenario.robot, WatchdogSettings(method="paper"))
    paper.set_plan(scenario.plan)
    offline_paper = paper.check(scenario.obstacles)
    assert j.level == (WARN if offline_paper.collision else OK)
    assert j.at_risk_segments == offline_paper.at_risk_segments


def test_robot_description_replaces_the_model_and_garbage_fails_safe(harness, panda):
    harness.description_pub.publish(_string("<robot name='broken'><link"))
    j = harness.settle(lambda j: "waiting" in j.message or j.level == ERROR)
    assert harness.node.session.robot_error and "robot_description rejected" in harness.node.session.robot_error
    harness.description_pub.publish(_string(panda.urdf_xml))
    assert harness.spin_until(lambda: harness.node.robot.name != "ur5" and harness.node.session.robot_error is None,
                              20.0)
    assert len(harness.node.robot.joint_names) == 9
    panda_scenario = load_scenario(str(SCENARIOS / "s101_0001_panda_normal.yaml"))
    start = harness.now_ns() + int(LEAD_S * 1e9)
    _send(harness, panda_scenario, start)
    j = harness.settle(lambda j: j.level == WARN)
    dog = Watchdog(panda_scenario.robot)
    dog.set_plan(panda_scenario.plan)
    assert j.at_risk_segments == dog.check(panda_scenario.obstacles).at_risk_segments


def _string(text):
    from std_msgs.msg import String

    return String(data=text)


def _resend_plan(harness, scenario, start) -> None:
    harness.plan_pub.publish(plan_to_msg(scenario.plan, start))


def _resend_obstacles(harness, scenario, start) -> None:
    harness.obstacles_pub.publish(obstacles_to_markers(scenario.obstacles, start))


@pytest.mark.parametrize("broken_name, resend", [
    ("plan_from_record", _resend_plan),  # a callback fails: the plan's
    ("diagnostics_cdr", _resend_obstacles),  # an output fails after the callback (the executor never sees it)
])
def test_a_bug_fails_safe_and_the_node_recovers(harness, monkeypatch, broken_name, resend):
    """A bug in a callback or in building an output: ERROR, the at-risk segments (published first) flag every
    segment, on every judgement while the bug stays, the node keeps running; once it is gone the verdict
    recovers."""
    scenario, expected = offline(COLLIDING)
    start = harness.now_ns() + int(LEAD_S * 1e9)
    _send(harness, scenario, start)
    harness.settle(lambda j: j.level == WARN)
    from paci_watchdog.ros import build
    from paci_watchdog.session import plans

    def broken(*args, **kwargs):
        raise RuntimeError("simulated bug")

    monkeypatch.setattr(plans if broken_name == "plan_from_record" else build, broken_name, broken)
    every_segment = list(range(scenario.plan.segment_count))
    harness.at_risk.clear()
    resend(harness, scenario, start)
    j = harness.settle(lambda j: j.level == ERROR and "simulated bug" in j.message)
    assert j.at_risk_segments == every_segment
    assert harness.spin_until(lambda: every_segment in harness.at_risk)
    harness.at_risk.clear()
    for _ in range(3):  # new predictions while the bug stays: still ERROR, still every segment
        _resend_obstacles(harness, scenario, start)
        harness.spin(0.3)
        assert harness.judgement().level == ERROR and "simulated bug" in harness.judgement().message
    assert harness.at_risk and all(segments == every_segment for segments in harness.at_risk)
    monkeypatch.undo()
    resend(harness, scenario, start)
    j = harness.settle(lambda j: j.level == WARN)
    assert j.at_risk_segments == expected.at_risk_segments


def test_markers_show_sweeps_and_collisions_in_red(harness):
    received = []
    harness.peer.create_subscription(MarkerArray, "paci_watchdog/markers", received.append, 10)
    scenario, _ = offline(COLLIDING)
    start = harness.now_ns() + int(LEAD_S * 1e9)
    _send(harness, scenario, start)
    harness.settle(lambda j: j.level == WARN)

    def with_collisions():
        return any(m.ns == "collisions" and m.points for msg in received for m in msg.markers)

    assert harness.spin_until(with_collisions, 5.0)
    msg = next(msg for msg in reversed(received) if any(m.ns == "collisions" and m.points for m in msg.markers))
    by_ns = {m.ns: m for m in msg.markers if m.action == Marker.ADD}
    assert msg.markers[0].action == Marker.DELETEALL
    assert {"robot_sweep", "obstacle_sweeps", "collisions"} <= set(by_ns)
    assert len(by_ns["robot_sweep"].points) == len(by_ns["robot_sweep"].colors) > 0
    red = by_ns["collisions"].color
    assert (red.r, red.g, red.b) == (1.0, 0.0, 0.0)
    assert all(m.header.frame_id == "world" for m in by_ns.values())


def test_path_topics_are_obstacles_too():
    from nav_msgs.msg import Path

    h = Harness(path_topics=["person_path"], path_sizes=[0.6, 0.8, 0.8], uncertainty_growth_rate=0.02,
                prediction_timeout=30.0, publish_markers=False)
    try:
        h.wait_connected()
        scenario, expected = offline(COLLIDING)
        start = h.now_ns() + int(LEAD_S * 1e9)
        h.plan_pub.publish(plan_to_msg(scenario.plan, start))
        path_pub = h.peer.create_publisher(Path, "person_path", 10)
        assert h.spin_until(lambda: path_pub.get_subscription_count() > 0, 10.0)
        ob = scenario.obstacles[0]
        assert (ob.width, ob.height, ob.depth, ob.growth_rate, ob.roll) == (0.6, 0.8, 0.8, 0.02, 0.0)
        path_pub.publish(path_to_msg(ob.times, ob.positions, start))
        j = h.settle(lambda j: j.level == WARN)
        assert j.at_risk_segments == expected.at_risk_segments
        assert j.values["closest obstacle"] == "person_path"
    finally:
        h.close()


def test_a_plan_that_arrives_before_joint_states_is_judged_when_they_come():
    """Its approach (points[0] 1 s ahead) starts where the robot is: flagged while that is unknown, and
    cleared by the joint_states that bring it, not by the next snapshot or timer tick (here 10 s away)."""
    from sensor_msgs.msg import JointState

    from paci_watchdog.core.plan import APPROACH, make_plan

    h = Harness(prediction_timeout=60.0, check_rate=0.1)
    try:
        h.wait_connected()
        # messages ready together are taken in subscription order: a plan after the state and the predictions
        assert [s.topic_name for s in h.node.subscriptions][:3] == ["/joint_states", "/obstacles", "/plan"]
        scenario, _ = offline(CLEAR)
        plan = scenario.plan
        names = list(plan.joint_names)
        ahead = make_plan(scenario.robot, names, plan.times + 1.0, plan.positions)  # an approach of 1 s
        start = h.now_ns() + int(LEAD_S * 1e9)
        h.plan_pub.publish(plan_to_msg(ahead, start))
        h.obstacles_pub.publish(obstacles_to_markers(scenario.obstacles, start))
        j = h.settle(lambda j: j.values["plan stamp"] == stamp_text(start) and "approach" in j.message)
        assert j.level == WARN and j.at_risk_segments == [APPROACH]
        assert h.spin_until(lambda: h.at_risk and h.at_risk[-1] == [APPROACH])
        states = h.peer.create_publisher(JointState, "joint_states", 10)
        h.spin_until(lambda: states.get_subscription_count() > 0, 5.0)
        msg = JointState(name=names, position=[float(v) for v in plan.positions[0]])
        msg.header.stamp = h.node.get_clock().now().to_msg()
        states.publish(msg)
        j = h.settle(lambda j: j.level != WARN, timeout=3.0)  # the timer would judge again only after 10 s
        assert j.level == OK and j.at_risk_segments == [], j.message
        assert h.spin_until(lambda: h.at_risk[-1] == [], 3.0)
    finally:
        h.close()


def test_a_parameter_change_that_fails_to_apply_fails_safe_and_never_escapes(harness, monkeypatch):
    """A change that passes validation but fails while it is applied (a bug, memory): ERROR naming it, every
    segment flagged, the node still spinning; a later change that applies recovers."""
    scenario, expected = offline(COLLIDING)
    start = harness.now_ns() + int(LEAD_S * 1e9)
    _send(harness, scenario, start)
    harness.settle(lambda j: j.level == WARN)
    session = harness.node.session
    original = session.set_config

    def broken(config):
        raise RuntimeError("simulated failure applying parameters")

    monkeypatch.setattr(session, "set_config", broken)
    assert harness.node.set_parameters([Parameter("safety_margin", value=0.05)])[0].successful
    j = harness.settle(lambda j: j.level == ERROR and "parameters callback" in j.message)
    assert j.at_risk_segments == list(range(scenario.plan.segment_count))
    monkeypatch.setattr(session, "set_config", original)
    assert harness.node.set_parameters([Parameter("safety_margin", value=0.0)])[0].successful
    j = harness.settle(lambda j: j.level == WARN)
    assert j.at_risk_segments == expected.at_risk_segments


def test_a_plan_publisher_the_watchdog_cannot_hear_fails_safe_until_it_is_gone(harness):
    """A second planner whose plan publisher is BEST_EFFORT matches nothing on the watchdog's RELIABLE plan
    subscription: its plans would run unseen. ERROR naming the topic and the policy, the running plan's
    segments flagged; back to the plan's own verdict when that publisher is gone."""
    scenario, _ = offline(CLEAR)
    start = harness.now_ns() + int(LEAD_S * 1e9)
    _send(harness, scenario, start)
    harness.settle(lambda j: j.level == OK and "no obstacle" not in j.message)
    best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    unheard = harness.peer.create_publisher(JointTrajectory, "plan", best_effort)
    j = harness.settle(lambda j: j.level == ERROR, timeout=5.0)
    assert "'/plan'" in j.message and "paci_test_peer" in j.message and "BEST_EFFORT" in j.message
    assert j.at_risk_segments == list(range(scenario.plan.segment_count))
    harness.peer.destroy_publisher(unheard)
    # gone, but a plan it sent may still be running: ERROR until a plan arrives from a publisher the node hears
    j = harness.settle(lambda j: j.level == ERROR and "gone now" in j.message, timeout=5.0)
    harness.spin(1.5)
    assert harness.judgement().level == ERROR and harness.judgement().at_risk_segments == j.at_risk_segments
    harness.plan_pub.publish(plan_to_msg(scenario.plan, start))
    harness.settle(lambda j: j.level == OK and "no obstacle" not in j.message, timeout=5.0)


def test_a_publisher_of_another_type_on_an_input_topic_fails_safe_until_it_is_gone():
    """Another participant publishing std_msgs/String on 'obstacles' (a predictor wired to the wrong topic):
    ERROR naming both types, with no plan known yet (the robot may run one this watchdog never sees): segment -1
    flagged, the motion to whatever plan comes. Once it is gone, the next snapshot the node hears clears it."""
    h = Harness(publish_markers=False, require_predictions=False)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    other = rclpy.create_node("wrongly_wired_predictor", context=context)
    try:
        h.wait_connected()
        h.settle(lambda j: j.level == OK)  # waiting for a plan
        publisher = other.create_publisher(String, "obstacles", 1)
        j = h.settle(lambda j: j.level == ERROR, timeout=10.0)
        assert "'/obstacles'" in j.message
        assert "std_msgs/msg/String" in j.message and "visualization_msgs/msg/MarkerArray" in j.message
        assert j.at_risk_segments == [-1]
        # the publisher's node is named once discovery has brought its name (the first ERROR may say "its node
        # not discovered yet": seen under load)
        j = h.settle(lambda j: j.level == ERROR and "wrongly_wired_predictor" in j.message, timeout=10.0)
        assert j.at_risk_segments == [-1]
        other.destroy_publisher(publisher)
        h.settle(lambda j: j.level == ERROR and "gone now" in j.message, timeout=10.0)
        h.obstacles_pub.publish(MarkerArray())
        h.settle(lambda j: j.level == OK, timeout=10.0)
    finally:
        other.destroy_node()
        rclpy.try_shutdown(context=context)
        h.close()


def test_parameters_the_node_does_not_declare_are_named_with_the_one_meant():
    """A misspelled parameter (or QoS override policy) is ignored by ROS without a word: the node names it, with
    the declared name it resembles, in its log and in every /diagnostics message, and the value meant is unused."""
    h = Harness(publish_markers=False, saftey_margin=0.5,
                **{"qos_overrides./plan.subscription.durabilty": "transient_local"})
    try:
        expected = ("qos_overrides./plan.subscription.durabilty (did you mean qos_overrides./plan.subscription."
                    "durability?), saftey_margin (did you mean safety_margin?)")
        assert h.node.session.ignored_parameters == expected
        assert h.node.config.settings.safety_margin == WatchdogSettings().safety_margin
        h.wait_connected()
        assert h.spin_until(lambda: h.last_status() is not None)
        assert {kv.key: kv.value for kv in h.last_status().values}["ignored parameters"] == expected
    finally:
        h.close()
    clean = Harness(publish_markers=False, safety_margin=0.05)
    try:
        assert clean.node.session.ignored_parameters is None
    finally:
        clean.close()


def test_a_plan_sent_right_after_an_unheard_planner_left_clears_the_error(harness):
    """The unheard publisher's departure is looked up when the next plan arrives, not at the next periodic look
    at the graph: the plan a planner sends once, just after the other one left, is judged, not left flagged."""
    scenario, _ = offline(CLEAR)
    start = harness.now_ns() + int(LEAD_S * 1e9)
    _send(harness, scenario, start)
    harness.settle(lambda j: j.level == OK and "no obstacle" not in j.message)
    unheard = harness.peer.create_publisher(JointTrajectory, "plan",
                                            QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    harness.settle(lambda j: j.level == ERROR, timeout=5.0)
    harness.peer.destroy_publisher(unheard)
    harness.spin(0.05)  # well inside the period of the graph look
    harness.plan_pub.publish(plan_to_msg(scenario.plan, start + 1))  # the replacement, heard
    assert harness.spin_until(lambda: harness.node.session.plan_state.start_ns == start + 1, 3.0)
    harness.spin(2.5)  # past two looks at the graph
    assert harness.judgement().level == OK, harness.judgement().message


def test_an_unheard_robot_description_publisher_that_left_is_not_latched(harness):
    """robot_state_publisher sends the description once, latched: a short-lived publisher the node could not hear
    (a VOLATILE one against its TRANSIENT_LOCAL subscription) is an ERROR while it is there, not forever after."""
    scenario, _ = offline(CLEAR)
    start = harness.now_ns() + int(LEAD_S * 1e9)
    _send(harness, scenario, start)
    harness.settle(lambda j: j.level == OK and "no obstacle" not in j.message)
    volatile = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    unheard = harness.peer.create_publisher(String, "robot_description", volatile)
    j = harness.settle(lambda j: j.level == ERROR, timeout=5.0)
    assert "'/robot_description'" in j.message and "VOLATILE" in j.message
    harness.peer.destroy_publisher(unheard)
    harness.settle(lambda j: j.level == OK and "no obstacle" not in j.message, timeout=5.0)
