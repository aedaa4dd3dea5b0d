"""Session inputs without a ROS graph: Path obstacles validated like marker snapshots, and no
judgement of "clear" before any prediction arrived (require_predictions)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64, Int32MultiArray
from visualization_msgs.msg import MarkerArray

from paci_watchdog.core.errors import InputError
from paci_watchdog.ros import build
from paci_watchdog.ros.build import obstacles_to_markers, path_to_msg, plan_msg_from_arrays, plan_to_msg, to_stamp
from paci_watchdog.ros.cdr import jazzy_typestore
from paci_watchdog.ros.decode import plan_message
from paci_watchdog.session.records import stamp_text
from paci_watchdog.session.session import ERROR, OK, WARN, SessionConfig, WatchdogSession
from test.feeding import edge

from ..conftest import SCENARIOS
from ..ros_harness import offline

NOW = 1_800_000_000 * 1_000_000_000
COLLIDING = SCENARIOS / "s101_0002_ur5_time_shift.yaml"
TOPIC = "person_path"


@pytest.fixture(scope="module")
def colliding():
    return offline(COLLIDING)


def _path(ob, start_ns: int, frame: str = "", pose_frames: dict[int, str] | None = None) -> Path:
    msg = path_to_msg(ob.times, ob.positions, start_ns, frame)
    for i, pose_frame in (pose_frames or {}).items():
        msg.poses[i].header.frame_id = pose_frame
    return msg


def _session(ur5, scenario, start_ns: int, **config) -> WatchdogSession:
    """A session with the scenario's plan from start_ns; its predictions are sent on the plan's clock, for plans up
    to a minute ahead (the default max_prediction_lead is for a live predictor whose first step is the present)."""
    ob = scenario.obstacles[0]
    config = {"max_prediction_lead": 60.0, **config}
    session = WatchdogSession(ur5, SessionConfig(uncertainty_growth_rate=ob.growth_rate, **config))
    edge(session).on_plan(plan_to_msg(scenario.plan, start_ns), NOW)
    return session


def _size(ob) -> np.ndarray:
    return np.array([ob.width, ob.height, ob.depth])


# --------------------------------------------------------------- Path inputs
def test_a_valid_path_is_judged_as_the_offline_check(ur5, colliding):
    scenario, expected = colliding
    start = NOW + 2 * 10**9
    session = _session(ur5, scenario, start)
    ob = scenario.obstacles[0]
    assert ob.roll == 0.0
    edge(session).on_path(TOPIC, _size(ob), _path(ob, start, frame="world", pose_frames={0: "/world"}), NOW)
    j = session.judge(NOW)
    assert j.level == WARN and j.at_risk_segments == expected.at_risk_segments
    assert j.values["closest obstacle"] == TOPIC


@pytest.mark.parametrize("case,reason", [
    ("header frame", "path 'person_path' is in frame 'camera_link', not the planning frame 'world'"),
    ("pose frame", "path 'person_path' pose 3 is in frame 'camera_link'"),
    ("nan", "path 'person_path' pose 2 has a NaN or infinite position"),
    ("zero stamp", "path 'person_path' pose 0 has a zero or negative stamp"),
    ("repeated stamp", "path 'person_path' pose stamps must increase strictly (pose 1)"),
    ("old", "path 'person_path' is stale: its newest pose is 30"),
    ("future", "path 'person_path' is future-dated: it starts 120.0 s ahead"),
    ("behind", "path 'person_path' is stale: it starts 1.50 s in the past (prediction_timeout 1.0 s)"),
    ("far", "obstacle 'person_path': sample 1 is 1e+155 m from the origin (the limit is 100000 m)"),
])
def test_bad_paths_fail_safe_naming_the_topic_then_recover(ur5, colliding, case, reason):
    scenario, expected = colliding
    start = NOW + 2 * 10**9
    session = _session(ur5, scenario, start)
    ob = scenario.obstacles[0]
    msg = _path(ob, start)
    if case == "header frame":
        msg.header.frame_id = "camera_link"
    elif case == "pose frame":
        msg.poses[3].header.frame_id = "camera_link"
    elif case == "nan":
        msg.poses[2].pose.position.y = math.nan
    elif case == "zero stamp":
        msg.poses[0].header.stamp = to_stamp(0)
    elif case == "repeated stamp":
        msg.poses[1].header.stamp = msg.poses[0].header.stamp
    elif case == "old":  # a prediction from 30 s ago (its last pose too), arriving now
        msg = _path(ob, NOW - 30 * 10**9 - int(ob.times[-1] * 1e9))
    elif case == "future":
        msg = _path(ob, NOW + 120 * 10**9)
    elif case == "behind":  # a predictor clock 1.5 s behind: its first pose long past, its newest still ahead
        msg = _path(ob, NOW - 1_500_000_000 - int(ob.times[0] * 1e9))
    elif case == "far":  # finite, but its squares would overflow the distance bounds
        msg.poses[1].pose.position.x = 1e155
    edge(session).on_path(TOPIC, _size(ob), msg, NOW)
    j = session.judge(NOW)
    assert j.level == ERROR and j.message.startswith("cannot judge: ") and reason in j.message, j.message
    assert j.at_risk_segments == list(range(scenario.plan.segment_count))  # everything still ahead is flagged
    edge(session).on_path(TOPIC, _size(ob), _path(ob, start), NOW + 1)
    j = session.judge(NOW + 1)
    assert j.level == WARN and j.at_risk_segments == expected.at_risk_segments


def test_a_path_that_stopped_arriving_is_stale(ur5, colliding):
    scenario, _ = colliding
    start = NOW + 20 * 10**9  # its poses stay current: only their arrival ages
    session = _session(ur5, scenario, start, prediction_timeout=1.0)
    ob = scenario.obstacles[0]
    edge(session).on_path(TOPIC, _size(ob), _path(ob, start), NOW)
    assert session.judge(NOW + 900_000_000).level in (OK, WARN)
    j = session.judge(NOW + 1_500_000_000)
    assert j.level == ERROR and "path 'person_path' is stale: it last arrived 1.50 s ago" in j.message
    assert j.at_risk_segments == list(range(scenario.plan.segment_count))


def test_an_empty_path_means_nobody_on_that_topic(ur5, colliding):
    scenario, _ = colliding
    session = _session(ur5, scenario, NOW + 2 * 10**9)
    edge(session).on_path(TOPIC, np.array([0.6, 0.8, 0.8]), Path(), NOW)
    j = session.judge(NOW)
    assert j.level == OK and j.message == "clear (no obstacle predictions)"


# ------------------------------------------------------- require_predictions
def test_no_prediction_yet_fails_safe_until_the_first_snapshot(ur5, colliding):
    scenario, _ = colliding
    start = NOW - 1_000_000_000  # one second into the plan: segments already executed are not flagged
    session = _session(ur5, scenario, start)
    assert SessionConfig().require_predictions
    j = session.judge(NOW)
    t_now = 1.0
    remaining = [i for i in range(scenario.plan.segment_count) if scenario.plan.times[i + 1] > t_now]
    assert j.level == ERROR and j.message == "cannot judge: no predictions yet"
    assert j.at_risk_segments == remaining and j.time_to_collision == 0.0
    edge(session).on_obstacles(MarkerArray(), NOW)  # an empty world, said explicitly
    j = session.judge(NOW)
    assert j.level == OK and j.at_risk_segments == []


def test_a_path_counts_as_a_prediction(ur5, colliding):
    scenario, _ = colliding
    session = _session(ur5, scenario, NOW + 10**9)
    assert session.judge(NOW).level == ERROR
    edge(session).on_path(TOPIC, np.array([0.6, 0.8, 0.8]), Path(), NOW)
    assert session.judge(NOW).level == OK


def test_require_predictions_false_accepts_an_empty_world(ur5, colliding):
    scenario, _ = colliding
    session = _session(ur5, scenario, NOW + 10**9, require_predictions=False)
    j = session.judge(NOW)
    assert j.level == OK and j.message == "clear (no obstacle predictions)" and j.at_risk_segments == []


@pytest.mark.parametrize("cut", [0.3, 0.7])
def test_plan_bytes_that_cannot_be_decoded_fail_safe_flagging_the_segments_they_announce(ur5, colliding, cut):
    """A plan's CDR bytes cut short (a corrupt publisher): ERROR naming the problem, the old plan is gone, and
    every segment of the points the message announces is flagged, the approach included (its first point's
    time is unknown); a decodable plan afterwards is judged again."""
    scenario, _ = colliding
    session = _session(ur5, scenario, NOW + 10**9)
    edge(session).on_obstacles(MarkerArray(), NOW)
    assert session.judge(NOW).level == OK
    data = serialize_message(plan_to_msg(scenario.plan, NOW + 10**9))
    cut_short = data[:int(len(data) * cut)]
    with pytest.raises(InputError):
        plan_message(cut_short)
    edge(session).on_plan(cut_short, NOW)
    j = session.judge(NOW)
    points = len(scenario.plan.times)
    assert j.level == ERROR and "invalid plan: plan message is truncated" in j.message, j.message
    assert j.at_risk_segments == [-1, *range(points - 1)]
    edge(session).on_plan(data, NOW)
    assert session.judge(NOW).level == OK


def test_without_a_plan_there_is_nothing_to_flag(ur5):
    j = WatchdogSession(ur5, SessionConfig()).judge(NOW)
    assert j.level == OK and j.message == "waiting for a plan" and j.at_risk_segments == []


def test_a_frame_change_keeps_failing_safe_for_a_path_until_it_publishes_again(ur5, colliding):
    """Dropping a path's obstacle on a frame change must not make it vanish: ERROR until it is resent."""
    scenario, expected = colliding
    start = NOW + 2 * 10**9
    session = _session(ur5, scenario, start)
    ob = scenario.obstacles[0]
    edge(session).on_path(TOPIC, _size(ob), _path(ob, start), NOW)
    assert session.judge(NOW).level == WARN
    values = session.config.values()
    values["planning_frame"] = "table"
    session.set_config(SessionConfig.from_values(values))
    edge(session).on_obstacles(MarkerArray(), NOW)  # a fresh (empty) snapshot does not bring the person back
    j = session.judge(NOW)
    assert j.level == ERROR and "planning frame changed" in j.message and j.at_risk_segments
    values["planning_frame"] = ""  # back to the model's frame, and the path is sent again
    session.set_config(SessionConfig.from_values(values))
    edge(session).on_path(TOPIC, _size(ob), _path(ob, start), NOW)
    edge(session).on_obstacles(MarkerArray(), NOW)
    j = session.judge(NOW)
    assert j.level == WARN and j.at_risk_segments == expected.at_risk_segments


# ------------------------------------------------------------ output policy
def _due(session: WatchdogSession, now_ns: int) -> list[str]:
    """The outputs due, each built as the node builds it before publishing (an output counts as sent once built)."""
    judgement = session.judge(now_ns)
    return list(build.outputs(judgement, session, now_ns, "/paci_watchdog"))


def test_diagnostics_follow_every_change_of_verdict_at_once_and_are_periodic_otherwise(ur5, colliding):
    scenario, expected = colliding
    start = NOW + 20 * 10**9
    session = _session(ur5, scenario, start, publish_markers=False)
    assert session.judge(NOW).level == ERROR  # no predictions yet
    verdict = ["at_risk_segments", "time_to_collision", "min_separation"]  # speed_advice off: no safe_speed_scale
    assert _due(session, NOW) == [*verdict, "diagnostics"]  # the first
    assert _due(session, NOW + 10**8) == verdict  # the same verdict (its numbers aside): not yet
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, start), NOW + 2 * 10**8)
    assert _due(session, NOW + 2 * 10**8) == [*verdict, "diagnostics"]  # ERROR -> WARN: at once
    for k in range(3, 12):  # time to collision counts down: every judgement; the diagnostics stay
        assert _due(session, NOW + k * 10**8) == verdict
    assert _due(session, NOW + 12 * 10**8) == [*verdict, "diagnostics"]  # a second since the last
    edge(session).on_obstacles(MarkerArray(), NOW + 13 * 10**8)  # everybody gone: clear
    assert _due(session, NOW + 13 * 10**8) == [*verdict, "diagnostics"]
    assert _due(session, NOW + 14 * 10**8) == verdict
    edge(session).on_plan(plan_to_msg(scenario.plan, start + 10**9), NOW + 15 * 10**8)  # another plan: said at once
    assert _due(session, NOW + 15 * 10**8) == [*verdict, "diagnostics"]
    # the clock went back (a bag looping): fail safe, said at once
    assert _due(session, NOW - 60 * 10**9)[-1] == "diagnostics"
    # every message built is the verdict of its judgement (plan and predictions sent again after the jump)
    start = NOW - 40 * 10**9
    edge(session).on_plan(plan_to_msg(scenario.plan, start), NOW - 60 * 10**9)
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, start), NOW - 60 * 10**9)
    judgement = session.judge(NOW - 59 * 10**9)
    outputs = build.outputs(judgement, session, NOW - 59 * 10**9, "/paci_watchdog")
    assert next(iter(outputs)) == "at_risk_segments"
    segments = deserialize_message(outputs["at_risk_segments"], Int32MultiArray).data.tolist()
    assert segments == judgement.at_risk_segments == expected.at_risk_segments
    assert deserialize_message(outputs["time_to_collision"], Float64).data == judgement.time_to_collision
    assert deserialize_message(outputs["min_separation"], Float64).data == judgement.min_separation


def test_diagnostics_values_read_later_show_what_was_judged(ur5, colliding):
    """A judgement's key-values are described on first read, after its verdict has left: read after more input
    arrived (another snapshot, another plan), they still show the inputs it was judged on."""
    scenario, _ = colliding
    start = NOW + 20 * 10**9
    session = _session(ur5, scenario, start, publish_markers=False)
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, start), NOW)
    first = session.judge(NOW + 10**8)
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, start), NOW + 2 * 10**8)
    edge(session).on_obstacles(MarkerArray(), NOW + 3 * 10**8)
    edge(session).on_plan(plan_to_msg(scenario.plan, start + 10**9), NOW + 3 * 10**8)
    later = session.judge(NOW + 4 * 10**8)
    assert (first.values["predictions received"], first.values["plans received"]) == ("1", "1")
    assert (later.values["predictions received"], later.values["plans received"]) == ("3", "2")
    assert first.values["at-risk segments"] == ",".join(map(str, first.at_risk_segments)) != "none"
    assert later.values["at-risk segments"] == "none" and later.values["obstacles"] == "0"
    assert first.values["obstacles"] == str(len(scenario.obstacles))
    assert first.values["plan stamp"] == stamp_text(start) != later.values["plan stamp"]


def test_markers_are_throttled(ur5, colliding):
    scenario, _ = colliding
    session = _session(ur5, scenario, NOW + 20 * 10**9, markers_period=0.5)
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, NOW + 20 * 10**9), NOW)
    assert "markers" in _due(session, NOW)
    assert "markers" not in _due(session, NOW + 4 * 10**8)
    assert "markers" in _due(session, NOW + 5 * 10**8)
    assert "markers" in _due(session, NOW - 10**9)  # the clock went back: not silent until it catches up


def test_a_plan_sent_again_keeps_its_sweep_and_a_changed_one_gets_a_new_one(ur5, colliding, monkeypatch):
    scenario, expected = colliding
    start = NOW + 20 * 10**9
    session = _session(ur5, scenario, start)
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, start), NOW)
    first = session.judge(NOW)
    built = []
    set_plan = session.watchdog.set_plan
    monkeypatch.setattr(session.watchdog, "set_plan", lambda plan: built.append(plan) or set_plan(plan))
    sweep = session.watchdog.sweep
    edge(session).on_plan(plan_to_msg(scenario.plan, start), NOW + 10**8)  # the same plan again (a latch, a loop)
    again = session.judge(NOW + 10**8)
    assert built == [] and session.watchdog.sweep is sweep and session.plans_received == 2
    assert (again.level, again.at_risk_segments) == (first.level, first.at_risk_segments) == (
        WARN, expected.at_risk_segments)
    moved = plan_to_msg(scenario.plan, start)
    moved.points[3].positions[0] += 0.01  # one joint of one point
    edge(session).on_plan(moved, NOW + 2 * 10**8)
    assert len(built) == 1 and session.watchdog.sweep is not sweep


@pytest.mark.parametrize("method", ["conservative", "paper"])
def test_the_marker_bytes_are_the_marker_messages(ur5, colliding, method):
    """markers_cdr (what the node publishes and the bag records) is markers_msg, serialized."""
    from rclpy.serialization import deserialize_message, serialize_message

    from paci_watchdog.core.settings import WatchdogSettings
    from paci_watchdog.ros.markers import markers_cdr, markers_msg

    scenario, _ = colliding
    start = NOW + 20 * 10**9
    session = WatchdogSession(ur5, SessionConfig(settings=WatchdogSettings(method=method), max_prediction_lead=60.0))
    edge(session).on_plan(plan_to_msg(scenario.plan, start), NOW)
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, start), NOW)
    judgement = session.judge(NOW + 123_456_789)
    assert judgement.level == WARN
    window = session.plan_state.plan.window
    for drawing, obstacles in ((session.watchdog.drawing(judgement.verdict), judgement.obstacles),
                               (session.watchdog.drawing(None), []), (None, judgement.obstacles), (None, [])):
        # a stamp as now, and beyond int32 seconds either way (a clock set wrong): rclpy wraps the seconds
        for stamp_ns in (NOW + 123_456_789, 2**31 * 10**9 + 5, -(2**31) * 10**9 - 7):
            raw = markers_cdr(drawing, obstacles, "wörld", stamp_ns, window)
            msg = markers_msg(drawing, obstacles, "wörld", to_stamp(stamp_ns), window)
            assert deserialize_message(raw, MarkerArray) == deserialize_message(serialize_message(msg), MarkerArray)
            assert jazzy_typestore().deserialize_cdr(raw, "visualization_msgs/msg/MarkerArray").markers
    raw = markers_cdr(session.watchdog.drawing(judgement.verdict), judgement.obstacles, "world", NOW, window)
    hits = [m for m in deserialize_message(raw, MarkerArray).markers if m.ns == "collisions"]
    assert hits[0].points and (hits[0].color.r, hits[0].color.a) == (1.0, 1.0)


# ------------------------------------------------- inputs that must not read as "clear"
def test_after_a_clock_jump_a_new_path_does_not_make_the_marker_obstacles_vanish(ur5, colliding):
    """Markers and a path before a jump back: a new plan and a new path afterwards are not enough, the
    marker predictor has to send again (its person could be on the new plan); then it is judged again."""
    scenario, expected = colliding
    start = NOW + 2 * 10**9
    session = _session(ur5, scenario, start)
    far = scenario.obstacles[0]
    far_path = _path(type(far)(far.id, far.width, far.height, far.depth, far.times, far.positions + [20.0, 0, 0],
                               far.growth_rate, far.roll, far.extents), start)
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, start), NOW)
    edge(session).on_path(TOPIC, _size(far), far_path, NOW)
    assert session.judge(NOW).level == WARN
    back = NOW - 100 * 10**9
    edge(session).on_plan(plan_to_msg(scenario.plan, back + 2 * 10**9), back)
    edge(session).on_path(TOPIC, _size(far), _path(far, back + 2 * 10**9), back)  # the path topic publishes again
    j = session.judge(back)
    assert j.level == ERROR and "clock jumped back" in j.message and j.at_risk_segments, j.message
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, back + 2 * 10**9), back)
    j = session.judge(back)
    assert j.level == WARN and set(expected.at_risk_segments) <= set(j.at_risk_segments)


@pytest.mark.parametrize("corrupt", ["frame length", "joint count", "garbage"])
def test_plan_bytes_whose_size_cannot_be_read_publish_no_clear_value(ur5, colliding, corrupt):
    """A plan whose bytes do not even say how many points it has: every verdict topic says danger (segments
    from the approach on, time to collision 0, separation -inf), never the empty list that reads as clear."""
    scenario, _ = colliding
    session = _session(ur5, scenario, NOW + 2 * 10**9)
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, NOW + 2 * 10**9), NOW)
    data = bytearray(serialize_message(plan_to_msg(scenario.plan, NOW + 2 * 10**9)))
    if corrupt == "frame length":
        data[12:16] = b"\xff\xff\xff\xff"  # header.frame_id's length word
    elif corrupt == "joint count":
        at = 16 + ((len(b"world") + 1 + 3) & ~3)
        data[at:at + 4] = (1000).to_bytes(4, "little")
    else:
        data = bytearray(b"\x00\x01\x00\x00" + b"\xff" * 40)
    edge(session).on_plan(bytes(data), NOW)
    j = session.judge(NOW)
    assert j.level == ERROR and "invalid plan" in j.message, j.message
    outputs = build.outputs(j, session, NOW, "/paci_watchdog")
    segments = deserialize_message(outputs["at_risk_segments"], Int32MultiArray).data.tolist()
    assert segments[:2] == [-1, 0] and len(segments) > len(scenario.plan.times)
    assert deserialize_message(outputs["time_to_collision"], Float64).data == 0.0
    assert deserialize_message(outputs["min_separation"], Float64).data == -math.inf


def test_a_joint_the_plan_does_not_name_is_where_joint_states_had_it(ur5, colliding):
    """A controller taking a partial goal holds the joints it leaves out where they are: the sweep must put
    them there, not at 0. Truth: the same plan naming the joint at its measured value."""
    from sensor_msgs.msg import JointState

    scenario, _ = colliding
    start = NOW + 2 * 10**9
    pan = ur5.joint_names.index("shoulder_pan_joint")
    held = float(np.pi / 2)
    positions = np.array(scenario.plan.positions, dtype=float)  # a copy, in the plan's joint order
    positions[:, pan] = held
    full = plan_msg_from_arrays(list(ur5.joint_names), scenario.plan.times, positions, start)
    partial = plan_msg_from_arrays([n for n in ur5.joint_names if n != "shoulder_pan_joint"],
                                        scenario.plan.times, np.delete(positions, pan, axis=1), start)

    def verdict(plan, joint_states: bool):
        session = WatchdogSession(ur5, SessionConfig(uncertainty_growth_rate=scenario.obstacles[0].growth_rate))
        if joint_states:
            state = JointState(name=list(ur5.joint_names), position=positions[0].tolist())
            state.header.stamp = to_stamp(NOW)
            edge(session).on_joint_states(state, NOW)
        edge(session).on_plan(plan, NOW)
        edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, start), NOW)
        return session.judge(NOW)

    want = verdict(full, True)
    got = verdict(partial, True)
    assert (got.level, got.at_risk_segments, got.min_separation) == (want.level, want.at_risk_segments,
                                                                    want.min_separation)
    assert got.values["joints not in the plan"] == "shoulder_pan_joint (joint_states)"
    at_zero = verdict(partial, False)  # no joint_states: neutral, and diagnostics say so
    assert at_zero.values["joints not in the plan"] == "shoulder_pan_joint (neutral)"
    assert at_zero.min_separation != want.min_separation  # the test can tell the two poses apart


def test_ignored_marker_types_are_named_in_diagnostics(ur5, colliding):
    from visualization_msgs.msg import Marker

    scenario, _ = colliding
    session = _session(ur5, scenario, NOW + 2 * 10**9)
    markers = obstacles_to_markers(scenario.obstacles, NOW + 2 * 10**9)
    for m in markers.markers:
        m.type = Marker.SPHERE_LIST
    edge(session).on_obstacles(serialize_message(markers), NOW)
    j = session.judge(NOW)
    assert j.values["ignored marker types"].startswith(f"{Marker.SPHERE_LIST} ")


def test_a_plan_that_ended_before_it_arrived_is_ignored_as_the_controller_ignores_it(ur5, colliding):
    """The Jazzy joint_trajectory_controller ignores a plan whose stamp is not zero and whose end is before now
    (validate_trajectory_msg), and keeps running what it had: so does the watchdog, saying so. Truth: the
    controller's rule; a plan running into a person must stay judged when such a plan arrives."""
    scenario, expected = colliding
    start = NOW + 2 * 10**9
    session = _session(ur5, scenario, start)
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, start), NOW)
    assert session.judge(NOW).at_risk_segments == expected.at_risk_segments
    duration_ns = int(scenario.plan.times[-1] * 1e9)
    edge(session).on_plan(plan_to_msg(scenario.plan, NOW - duration_ns - 10 * 10**9), NOW)  # ended 10 s ago
    j = session.judge(NOW)
    assert j.level == WARN and j.at_risk_segments == expected.at_risk_segments  # the running plan, judged
    assert "ended 10.00 s before it arrived" in j.values["ignored plan"]
    edge(session).on_plan(plan_to_msg(scenario.plan, start), NOW)  # a plan the controller takes: the note goes
    j = session.judge(NOW)
    assert j.at_risk_segments == expected.at_risk_segments and "ignored plan" not in j.values
    late = WatchdogSession(ur5, SessionConfig())  # a watchdog started after the plan ran: nothing replaces it
    edge(late).on_plan(serialize_message(plan_to_msg(scenario.plan, NOW - duration_ns - 5 * 10**9)), NOW)
    j = late.judge(NOW)
    assert j.level == OK and j.message == "waiting for a plan" and "ended 5.00 s" in j.values["ignored plan"]


def test_a_plan_from_another_clock_is_not_taken_for_a_late_one(ur5, colliding):
    """A plan that "ended" decades before it arrived comes from a planner on another clock (sim time against
    wall time), and a controller on that clock runs it now: fail safe, its segments flagged, not "waiting
    for a plan" (clear). A plan late by a minute (a latched plan a restarted node picks up) is still ignored,
    as the controller ignores it."""
    scenario, _ = colliding
    session = WatchdogSession(ur5, SessionConfig(require_predictions=False, max_prediction_lead=60.0))
    edge(session).on_plan(serialize_message(plan_to_msg(scenario.plan, 1_000 * 10**9)), NOW)  # sim time 1000 s
    j = session.judge(NOW)
    assert j.level == ERROR and "another clock" in j.message and j.time_to_collision == 0.0
    assert j.at_risk_segments == list(range(scenario.plan.segment_count))
    duration_ns = int(scenario.plan.times[-1] * 1e9)
    late = WatchdogSession(ur5, SessionConfig(require_predictions=False, max_prediction_lead=60.0))
    edge(late).on_plan(serialize_message(plan_to_msg(scenario.plan, NOW - duration_ns - 61 * 10**9)), NOW)
    assert late.judge(NOW).message == "waiting for a plan"


def test_a_panda_plan_leaving_out_its_fingers_follows_the_measured_leader(panda):
    """fixed_joints for both fingers and joint_states measuring them elsewhere: the measured leader wins and its
    mimic follower follows it (a fixed value for the follower would contradict the leader: refused before).
    Truth: the same plan with fixed_joints at the measured value and no finger joint_states."""
    from sensor_msgs.msg import JointState

    scenario = offline(SCENARIOS / "s101_0001_panda_normal.yaml")[0]
    fingers = ["panda_finger_joint1", "panda_finger_joint2"]
    arm = list(scenario.plan.joint_names)
    start = NOW + 2 * 10**9

    def verdict(finger_value: float, measured: float | None):
        config = SessionConfig(fixed_joint_names=fingers, fixed_joint_values=[finger_value] * 2)
        session = WatchdogSession(panda, config)
        names, values = arm + (fingers if measured is not None else []), list(scenario.plan.positions[0])
        state = JointState(name=names, position=values + ([measured] * 2 if measured is not None else []))
        state.header.stamp = to_stamp(NOW)
        edge(session).on_joint_states(state, NOW)
        edge(session).on_plan(serialize_message(plan_to_msg(scenario.plan, start)), NOW)
        edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, start), NOW)
        return session.judge(NOW)

    got = verdict(0.02, 0.035)
    want = verdict(0.035, None)
    assert got.level != ERROR, got.message
    assert (got.level, got.at_risk_segments, got.min_separation) == (want.level, want.at_risk_segments,
                                                                    want.min_separation)
    assert got.values["joints not in the plan"] == "panda_finger_joint1 (joint_states)"
    assert want.values["joints not in the plan"] == "panda_finger_joint1 (fixed_joints)"


@pytest.mark.parametrize("offset_s,judged", [(1.5, True), (3.0, False), (30.0, False),
                                             (-0.5, True), (-1.5, False), (-3.0, False)])
def test_by_default_a_predictor_clock_seconds_off_fails_safe(ur5, colliding, offset_s, judged):
    """A live prediction starts at the present. Ahead by more than the default max_prediction_lead (2 s; a plan's
    lead of a second or so still fits), its person would be held at their first step for those seconds, then move
    late; behind by more than prediction_timeout (1 s) while its newest steps are still ahead (a 4 s horizon here),
    they would be taken as further along their path than they are. Either is a miss: fails safe, naming it."""
    scenario, _ = colliding
    obstacle = scenario.obstacles[0]
    assert obstacle.times[-1] - obstacle.times[0] > -offset_s + 0.5  # its newest step is still ahead: not stale
    session = WatchdogSession(ur5, SessionConfig(uncertainty_growth_rate=obstacle.growth_rate))
    assert (session.config.max_prediction_lead, session.config.prediction_timeout) == (2.0, 1.0)  # the README's
    edge(session).on_plan(plan_to_msg(scenario.plan, NOW), NOW)
    first = NOW + int(offset_s * 1e9)  # the obstacle's first step, on the predictor's clock
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, first - int(obstacle.times[0] * 1e9)), NOW)
    j = session.judge(NOW)
    if judged:
        assert j.level in (OK, WARN)
        return
    reason = (f"obstacle predictions are future-dated: 'obstacle_0' starts {offset_s:.1f} s ahead (max_prediction_lead "
              "2.0 s); check the clocks" if offset_s > 0 else f"obstacle predictions are stale: 'obstacle_0' starts "
              f"{-offset_s:.2f} s in the past (prediction_timeout 1.0 s)")
    assert j.level == ERROR and reason in j.message, j.message
    assert j.at_risk_segments == list(range(scenario.plan.segment_count))


def test_diagnostics_values_read_later_keep_the_config_model_and_held_joints_judged_on(ur5, colliding):
    """Review: the lazy key-values must not read the session's config, model or the plan state's held joints
    when first read: a later set_config (method), robot_description or joint_states seeding held joints
    would show in an earlier judgement's diagnostics."""
    import dataclasses

    from sensor_msgs.msg import JointState

    from paci_watchdog.core.settings import WatchdogSettings

    scenario, _ = colliding
    start = NOW + 2 * 10**9
    pan = ur5.joint_names.index("shoulder_pan_joint")
    positions = np.array(scenario.plan.positions, dtype=float)
    partial = plan_msg_from_arrays([n for n in ur5.joint_names if n != "shoulder_pan_joint"],
                                        scenario.plan.times, np.delete(positions, pan, axis=1), start)
    session = WatchdogSession(ur5, SessionConfig(uncertainty_growth_rate=scenario.obstacles[0].growth_rate))
    edge(session).on_plan(partial, NOW)  # before any joint_states: the unnamed joint is neutral
    edge(session).on_obstacles(obstacles_to_markers(scenario.obstacles, start), NOW)
    first = session.judge(NOW)
    state = JointState(name=list(ur5.joint_names), position=positions[0].tolist())
    state.header.stamp = to_stamp(NOW + 10**8)
    edge(session).on_joint_states(state, NOW + 10**8)
    session.judge(NOW + 10**8)  # seeds the held joints of the same plan state
    session.set_config(dataclasses.replace(session.config, settings=WatchdogSettings(method="paper")))
    assert first.values["joints not in the plan"] == "shoulder_pan_joint (neutral)"
    assert first.values["method"] == "conservative"
