"""Bags written with rosbags in tmp_path (MCAP and sqlite3), replayed offline and into the live node.

Scenario bags are what a live cell records (bag.scenario_to_bag): the executed /joint_states at
100 Hz and a predictor's snapshot every 0.1 s. Expectations come from the labels (test/scenarios
labels.json: nominal execution; live/labels.json: executed wall time), never from hard-coded answers.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from paci_watchdog.core.errors import InputError
from paci_watchdog.ros import node as wd
from paci_watchdog.ros.build import obstacles_to_markers, path_to_msg, plan_to_msg, to_stamp
from paci_watchdog.ros.cdr import jazzy_typestore
from paci_watchdog.ros.decode import stamp_ns
from paci_watchdog.session import session
from paci_watchdog.session.outputs import DIAGNOSTICS_PERIOD
from paci_watchdog.session.session import SessionConfig
from paci_watchdog.tools import bag
from paci_watchdog.tools.scenario import load_scenario

from ..conftest import SCENARIOS
from ..ros_harness import Harness

CASES = ["s101_0001_panda_normal", "s101_0002_ur5_time_shift", "s101_0000_ur5_normal", "s101_0005_panda_static_robot"]
LIVE = SCENARIOS / "live"
# executed collisions (an approach, per-step sizes, a late plain plan, a short held horizon) and two clear ones
LIVE_CASES = ["s105_0001_ur5_approach_exec", "s105_0002_ur5_sizes_exec", "s105_0004_ur5_plain_exec",
              "s105_0006_ur5_short_horizon_exec", "s105_0000_ur5_approach_exec", "s105_0010_ur5_short_horizon_exec"]
WARN_AHEAD = 0.3  # s: the at-risk segments must be out this long before an executed collision
CLEAR_MARGIN = 0.10  # m: labelled clear by more than this must never be flagged (closer: a near miss)
MEASURED, NOMINAL = "measured (joint_states)", "nominal (no joint_states)"


@pytest.fixture(scope="module")
def live_labels() -> dict:
    return json.loads((LIVE / "labels.json").read_text())


def _config(scenario, **values) -> SessionConfig:
    return SessionConfig(fixed_joint_names=tuple(scenario.fixed_joints),
                         fixed_joint_values=tuple(scenario.fixed_joints.values()), **values)


def _plan_start(lead: float = 1.0) -> int:
    return bag.BAG_EPOCH_NS + int(round(lead * 1e9))


def _filtered(source, target, drop: set[str] = frozenset(), keep=lambda topic, stamp: True,
              extra: tuple = ()) -> None:
    """A copy of a bag without some topics (as `ros2 bag convert` with exclude_topics would write it), without
    the messages `keep` refuses, and with `extra` ones added: (topic, type, stamp, message object)."""
    from rosbags.rosbag2 import Reader, Writer

    store = jazzy_typestore()
    with Reader(source) as reader, Writer(target, version=9) as writer:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=store)
                 for c in reader.connections if c.topic not in drop}
        messages = [(stamp, conns[conn.id], data) for conn, stamp, data in
                    reader.messages(connections=[c for c in reader.connections if c.id in conns])
                    if keep(conn.topic, stamp)]
        added = {}
        for topic, msgtype, stamp, msg in extra:
            if topic not in added:
                added[topic] = writer.add_connection(topic, msgtype, typestore=store)
            messages.append((stamp, added[topic], bag._serialize(msg)))
        for stamp, conn, data in sorted(messages, key=lambda m: m[0]):
            writer.write(conn, stamp, data)


def _first_judged(verdicts):
    """The first verdict with the obstacles in: the whole plan is still ahead (it starts 1 s in)."""
    return next(v for v in verdicts if v.plan_index == 0 and v.obstacles)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("name", CASES)
def test_replayed_bag_flags_every_labelled_collision_and_no_clear_obstacle(tmp_path, labels, storage, name):
    """Standing at its start with the whole plan ahead, the robot's measured timing (slower allowed,
    tolerance early and late) keeps every labelled contact in: conservative against the labels."""
    scenario = load_scenario(str(SCENARIOS / f"{name}.yaml"))
    path = tmp_path / "scenario_bag"
    assert bag.scenario_to_bag(scenario, str(path), storage) > 2
    judged = _first_judged(list(bag.replay(str(path), None, _config(scenario))))
    assert judged.timing["timing"] == MEASURED
    truth = labels[name]
    assert [o["id"] for o in judged.obstacles] == [t["id"] for t in truth]
    for got, want in zip(judged.obstacles, truth, strict=True):
        if want["collision"]:
            assert got["collision"], got
            assert set(want["at_risk_segments"]) <= set(got["at_risk_segments"])
            assert got["first_collision_time"] <= want["first_collision_time"] + 0.02
            assert set(got["at_risk_segments"]) <= set(judged.at_risk_segments)
        elif want["min_distance"] > CLEAR_MARGIN:
            assert not got["collision"] and got["at_risk_segments"] == [], got
    assert judged.level == (1 if any(o["collision"] for o in judged.obstacles) else 0)


def test_scenario_bag_holds_the_executed_joint_states_and_live_snapshots(tmp_path):
    """What the bag carries: the execution block's q(tau(t)) at 100 Hz from before the plan until the
    executed window ends, and snapshots that each predict from their own time on."""
    scenario = load_scenario(str(LIVE / "s105_0001_ur5_approach_exec.yaml"))
    path = tmp_path / "b"
    bag.scenario_to_bag(scenario, str(path))
    start, end = _plan_start(), _plan_start() + int(round(bag.executed_end(scenario) * 1e9))
    ex, plan = scenario.execution, scenario.plan
    from rosbags.rosbag2 import Reader

    store = jazzy_typestore()
    with Reader(path) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        states = [(t, store.deserialize_cdr(d, c.msgtype)) for c, t, d in
                  reader.messages(connections=[by_topic["/joint_states"]])]
        snapshots = [(t, store.deserialize_cdr(d, c.msgtype)) for c, t, d in
                     reader.messages(connections=[by_topic["/obstacles"]])]
        plan_msg = next(store.deserialize_cdr(d, c.msgtype) for c, _, d in
                        reader.messages(connections=[by_topic["/plan"]]))
    stamps = np.array([t for t, _ in states])
    assert np.all(np.diff(stamps) == 10_000_000) and stamps[0] < start and end - 10_000_000 < stamps[-1] <= end
    assert all(stamp_ns(m.header.stamp) == t and list(m.name) == list(plan.joint_names) for t, m in states)
    q = np.array([m.position for _, m in states])
    standing = stamps < start + int(ex.start_delay * 1e9)  # at the approach's start until it moves
    assert standing.sum() > 100
    np.testing.assert_allclose(q[standing], np.broadcast_to(plan.initial_positions, q[standing].shape), atol=1e-12)
    t = (stamps - start) * 1e-9
    tau = np.maximum(t - ex.start_delay, 0.0) * ex.speed_scale  # w0 = 0: the approach starts the window
    cols = [scenario.robot.idx_q[n] for n in plan.joint_names]
    np.testing.assert_allclose(q, plan.positions_at(tau)[:, cols], atol=1e-12)
    assert [list(p.velocities) for p in plan_msg.points] == [list(v) for v in plan.velocities]
    assert np.all(np.diff([t for t, _ in snapshots]) == 100_000_000) and snapshots[0][0] < _plan_start()
    ob = scenario.obstacles[0]
    for t_snap, msg in snapshots[::10]:
        steps = np.array([stamp_ns(m.header.stamp) for m in msg.markers])
        assert abs(steps[0] - t_snap) <= 1 and np.all(np.abs(np.diff(steps) - 100_000_000) <= 1)
        assert end - 100_000_000 < steps[-1] <= end + 1  # a long prediction runs to the executed end
        times = (steps - start) * 1e-9
        np.testing.assert_allclose([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in msg.markers],
                                   ob.centre(times), atol=1e-9)
        np.testing.assert_allclose([[m.scale.x, m.scale.y, m.scale.z] for m in msg.markers], ob.extents_at(times))
        assert all(m.type == 2 and m.text == f"growth_rate={ob.growth_rate!r}" for m in msg.markers)
    short = load_scenario(str(LIVE / "s105_0006_ur5_short_horizon_exec.yaml"))
    bag.scenario_to_bag(short, str(tmp_path / "short"))
    span = float(np.ptp(short.obstacles[0].times))
    with Reader(tmp_path / "short") as reader:
        conns = [c for c in reader.connections if c.topic == "/obstacles"]
        for _, _, data in reader.messages(connections=conns):
            steps = [stamp_ns(m.header.stamp) for m in store.deserialize_cdr(data, conns[0].msgtype).markers]
            assert (steps[-1] - steps[0]) * 1e-9 == pytest.approx(span, abs=1e-6)  # its own horizon length


@pytest.mark.parametrize("name", LIVE_CASES)
def test_live_bag_warns_before_every_executed_collision_and_never_on_a_clear_one(tmp_path, live_labels, name):
    """The live cell's criterion (README, live/): 0.3 s before the executed first collision the latest
    at-risk segments are non-empty; a scenario clear by more than 0.10 m is never flagged."""
    scenario = load_scenario(str(LIVE / f"{name}.yaml"))
    assert scenario.execution is not None
    path = tmp_path / "live"
    bag.scenario_to_bag(scenario, str(path))
    verdicts = list(bag.replay(str(path), None, _config(scenario)))
    truth = live_labels[name]
    hits = [t["first_collision_time"] for t in truth if t["collision"]]
    if hits:
        at = _plan_start() + int(round((min(hits) - WARN_AHEAD) * 1e9))
        latest = [v for v in verdicts if v.stamp_ns <= at][-1]
        assert latest.plan_index == 0 and latest.at_risk_segments, latest
        assert latest.timing["timing"] == MEASURED
    else:
        assert min(t["min_distance"] for t in truth) > CLEAR_MARGIN, "pick a scenario clear by the margin"
        flagged = [v for v in verdicts if v.at_risk_segments]
        assert not flagged, flagged[0]
        assert any(v.message == "clear" for v in verdicts)


def test_bag_without_its_joint_states_is_timed_nominally(tmp_path):
    """The same bag with /joint_states filtered out: the diagnostics say the timing is nominal."""
    scenario = load_scenario(str(LIVE / "s105_0004_ur5_plain_exec.yaml"))
    full, bare, out = tmp_path / "full", tmp_path / "bare", tmp_path / "out"
    bag.scenario_to_bag(scenario, str(full))
    _filtered(full, bare, {"/joint_states"})
    measured = [v for v in bag.replay(str(full), None, SessionConfig()) if v.plan_index == 0]
    assert {v.timing["timing"] for v in measured} == {MEASURED}
    assert all(v.timing["progress (s)"] and v.timing["lag behind schedule (s)"] for v in measured)
    nominal = [v for v in bag.replay(str(bare), None, SessionConfig(), out=str(out)) if v.plan_index == 0]
    assert nominal and all(v.timing == {"timing": NOMINAL} for v in nominal)
    from rosbags.rosbag2 import Reader

    store = jazzy_typestore()
    with Reader(out) as reader:
        assert "/joint_states" not in {c.topic for c in reader.connections}
        diag = [c for c in reader.connections if c.topic == "/diagnostics"]
        statuses = [(t, store.deserialize_cdr(d, c.msgtype).status[0]) for c, t, d in reader.messages(connections=diag)]
    judged = [(t, {kv.key: kv.value for kv in s.values}) for t, s in statuses if s.message != "waiting for a plan"]
    assert judged and {t for t, _ in judged} <= {v.stamp_ns for v in nominal}  # diagnostics: changes, else 1 Hz
    assert all(values["timing"] == NOMINAL for _, values in judged)


def test_out_bag_holds_inputs_and_the_node_outputs(tmp_path):
    scenario = load_scenario(str(SCENARIOS / "s101_0002_ur5_time_shift.yaml"))
    source, out = tmp_path / "in", tmp_path / "out"
    bag.scenario_to_bag(scenario, str(source))
    verdicts = list(bag.replay(str(source), None, SessionConfig(), out=str(out), storage="sqlite3"))
    from rosbags.rosbag2 import Reader

    with Reader(out) as reader:
        topics = {c.topic for c in reader.connections}
        assert {"/plan", "/obstacles", "/robot_description", "/joint_states", *bag.OUTPUT_TOPICS} <= topics
        store = jazzy_typestore()
        conns = [c for c in reader.connections if c.topic == "/paci_watchdog/at_risk_segments"]
        recorded = [list(store.deserialize_cdr(d, c.msgtype).data) for c, _, d in reader.messages(connections=conns)]
        diag = [c for c in reader.connections if c.topic == "/diagnostics"]
        statuses = [(t, store.deserialize_cdr(d, c.msgtype).status[0]) for c, t, d in reader.messages(connections=diag)]
    assert recorded == [v.at_risk_segments for v in verdicts]  # the verdict: every judgement
    # /diagnostics as the node publishes them: at once when the verdict changes, else once per second
    verdict_at = {v.stamp_ns: v for v in verdicts}
    assert len(verdict_at) == len(verdicts)
    for stamp, status in statuses:
        v = verdict_at[stamp]
        assert (status.level, status.message) == (v.level, v.message)
        assert {kv.key: kv.value for kv in status.values}["at-risk segments"] == (
            ",".join(map(str, v.at_risk_segments)) or "none")
    published = [stamp for stamp, _ in statuses]
    changes = [v.stamp_ns for before, v in zip([None, *verdicts], verdicts, strict=False)
               if before is None or (before.level, before.at_risk_segments) != (v.level, v.at_risk_segments)]
    assert len(changes) > 2 and set(changes) <= set(published)
    assert all(any(0 <= v.stamp_ns - t <= DIAGNOSTICS_PERIOD * 1e9 for t in published) for v in verdicts)
    assert len(published) < len(verdicts)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "paci_watchdog", *args], capture_output=True, text=True,
                          timeout=300)


def test_cli_round_trip_and_json_lines(tmp_path):
    path = tmp_path / "b"
    proc = _cli("scenario-to-bag", str(LIVE / "s105_0001_ur5_approach_exec.yaml"), str(path), "--storage", "sqlite3",
                "--lead", "0.5", "--joint-states-topic", "/arm/joint_states")
    assert proc.returncode == 0, proc.stderr
    assert "messages (sqlite3)" in proc.stdout
    proc = _cli("replay", str(path), "--json", "--joint-states-topic", "/arm/joint_states", "--min-speed-scale", "0.6")
    assert proc.returncode == 1, proc.stderr  # a collision is predicted
    lines = [json.loads(line) for line in proc.stdout.splitlines()]
    assert all(set(line) >= {"stamp_ns", "plan_index", "obstacles", "timing"} for line in lines)
    assert any(o["collision"] for line in lines for o in line["obstacles"])
    judged = [line["timing"] for line in lines if line["plan_index"] == 0]
    assert judged and all(t["timing"] == MEASURED and "progress (s)" in t for t in judged)
    assert lines[[line["plan_index"] for line in lines].index(0)]["stamp_ns"] == bag.BAG_EPOCH_NS + bag.PLAN_AT_NS
    proc = _cli("replay", str(path), "--json")  # the default topic is not in this bag: nominal timing, and it says so
    assert {json.loads(line)["timing"].get("timing") for line in proc.stdout.splitlines()} == {None, NOMINAL}
    assert proc.stderr.count("\n") == 1 and "warning" in proc.stderr
    assert proc.stderr.rstrip().endswith("give --joint-states-topic /arm/joint_states")
    picture = tmp_path / "replay.png"
    proc = _cli("replay", str(path), "--plot", str(picture), "--joint-states-topic", "/arm/joint_states")
    assert proc.returncode == 1 and "WARN" in proc.stdout and "plan 0" in proc.stdout
    assert proc.stderr == f"picture: {picture}\n"
    assert picture.exists() and picture.stat().st_size > 10_000


def _write_bag(path, topics, stamps=None):
    """A bag of (topic, type, message object), each message at its stamp (default: all at 1 ns)."""
    from rosbags.rosbag2 import Writer

    store = jazzy_typestore()
    with Writer(path, version=9) as writer:
        conns = {}
        for (topic, msgtype, msg), stamp in zip(topics, stamps or [1] * len(topics), strict=True):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conns[topic], stamp, bag._serialize(msg))


def test_malformed_bags_fail_cleanly(tmp_path):
    missing = tmp_path / "missing"
    _write_bag(missing, [("/chatter", "std_msgs/msg/String", String(data="hi"))])
    with pytest.raises(InputError, match="has no plan on /plan"):
        list(bag.replay(str(missing), None, SessionConfig()))
    wrong = tmp_path / "wrong"
    _write_bag(wrong, [("/plan", "std_msgs/msg/String", String(data="not a plan"))])
    with pytest.raises(InputError, match="has type std_msgs/msg/String"):
        list(bag.replay(str(wrong), None, SessionConfig()))
    states = tmp_path / "states"
    _write_bag(states, [("/plan", bag.PLAN_TYPE, JointTrajectory()),
                        ("/joint_states", "std_msgs/msg/String", String(data="not a state"))])
    with pytest.raises(InputError, match="/joint_states has type std_msgs/msg/String, expected sensor_msgs"):
        list(bag.replay(str(states), None, SessionConfig()))
    proc = _cli("replay", str(states))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "expected sensor_msgs" in proc.stderr
    for storage in ("mcap", "sqlite3"):
        good = tmp_path / f"good_{storage}"
        bag.scenario_to_bag(load_scenario(str(SCENARIOS / "s101_0000_ur5_normal.yaml")), str(good), storage)
        data_file = next(p for p in good.iterdir() if p.suffix in (".mcap", ".db3"))
        data_file.write_bytes(data_file.read_bytes()[: data_file.stat().st_size // 2])
        proc = _cli("replay", str(good))
        assert proc.returncode == 2, (storage, proc.stdout[-500:], proc.stderr[-500:])
        assert "Traceback" not in proc.stderr and "error" in proc.stderr
    proc = _cli("replay", str(missing))
    assert proc.returncode == 2 and "has no plan on /plan" in proc.stderr
    proc = _cli("replay", str(tmp_path / "nope"))
    assert proc.returncode == 2 and "not found" in proc.stderr


def _play_into_node(h: Harness, path) -> list:
    """Every message of the bag into the in-process node, under sim time with the bag's clock.

    /clock is set to each message's bag stamp and the message is delivered before the next one
    (re-sent if a best-effort sample dropped), so the node's callbacks see the very clock and order
    the replay does. Returns (clock, judgement) of every judgement the node made from the first plan on: on
    a message, or on its re-check timer as the clock moved to the message's stamp."""
    clock_pub = h.peer.create_publisher(Clock, "/clock", 10)
    states_pub = h.peer.create_publisher(JointState, "joint_states", wd.JOINT_STATES_QOS)
    assert h.spin_until(lambda: clock_pub.get_subscription_count() > 0 and states_pub.get_subscription_count() > 0)
    session = h.node.session
    inputs = {"/plan": (JointTrajectory, h.plan_pub, lambda: session.plans_received),
              "/obstacles": (MarkerArray, h.obstacles_pub, lambda: session.snapshots_received),
              "/joint_states": (JointState, states_pub, lambda: session.joint_states_received),
              "/robot_description": (String, h.description_pub, lambda: id(session.robot))}
    judged = []
    from rosbags.rosbag2 import Reader

    with Reader(path) as reader:
        for conn, stamp, data in reader.messages():
            judged_before = h.judgement()
            for _ in range(5):
                clock_pub.publish(Clock(clock=to_stamp(stamp)))
                if h.spin_until(lambda s=stamp: h.now_ns() == s, 0.5):
                    break
            assert h.now_ns() == stamp
            h.spin_until(lambda: False, 0.02)  # a timer due at this clock fires now, before the message
            if session.plans_received and h.judgement() is not judged_before:
                judged.append((stamp, h.judgement()))
            kind, pub, received = inputs[conn.topic]
            msg, before, judged_before = deserialize_message(data, kind), received(), h.judgement()
            for _ in range(5):
                pub.publish(msg)
                if h.spin_until(lambda b=before, r=received: r() != b, 0.5):
                    break
            assert received() != before, f"{conn.topic} at {stamp} never arrived"
            if session.plans_received and h.judgement() is not judged_before:
                judged.append((stamp, h.judgement()))
    return judged


def _comparable(level, message, segments, ttc, separation, values) -> tuple:
    """What a verdict says, for comparing node and replay: all but the progress rate, which depends on
    how often the tracker was asked (the node's timer may ask once more)."""
    timing = {k: values[k] for k in bag.TIMING_KEYS if k in values and k != "progress rate"}
    return level, message, list(segments), round(ttc, 9), round(separation, 9), timing


@pytest.mark.parametrize("name,states_after_plan", [("s101_0002_ur5_time_shift", False),
                                                     ("live/s105_0001_ur5_approach_exec", False),
                                                     ("live/s105_0001_ur5_approach_exec", True)])
def test_bag_played_into_the_live_node_matches_the_offline_replay(tmp_path, name, states_after_plan):
    """The replay feeds the session as the node does and judges where it judges: the same bag, joint_states
    included, played into the node over DDS on the bag's clock gives the same verdicts, one for one. With
    the joint_states before the plan cut out, the plan waits for its approach's start state, and both judge
    again on the joint_states that bring it."""
    scenario = load_scenario(str(SCENARIOS / f"{name}.yaml"))
    path = tmp_path / "live"
    bag.scenario_to_bag(scenario, str(path))
    if states_after_plan:
        full, path = path, tmp_path / "states_after_plan"
        plan_at = bag.BAG_EPOCH_NS + bag.PLAN_AT_NS
        _filtered(full, path, keep=lambda topic, stamp: topic != "/joint_states" or stamp > plan_at)
    values = {"prediction_timeout": 5.0, "check_rate": 0.1, "publish_markers": False}  # timer: beyond the bag
    replayed = [v for v in bag.replay(str(path), None, SessionConfig(**values)) if v.plan_index >= 0]
    assert ("joint_states" in {v.trigger for v in replayed}) == states_after_plan
    offline = [_comparable(v.level, v.message, v.at_risk_segments, v.time_to_collision, v.min_separation, v.values)
               for v in replayed]
    h = Harness(use_sim_time=True, **values)
    try:
        h.wait_connected()
        live = [_comparable(j.level, j.message, j.at_risk_segments, j.time_to_collision, j.min_separation, j.values)
                for _, j in _play_into_node(h, path)]
    finally:
        h.close()
    assert live == offline
    timings = {v[5].get("timing") for v in offline}  # nominal only while no joint_states have come
    assert any(v[2] for v in offline) and timings == ({MEASURED, NOMINAL} if states_after_plan else {MEASURED})


def test_a_replay_whose_verdicts_failed_safe_does_not_exit_clear(tmp_path):
    """Every verdict ERROR (the plan in another frame: it cannot be judged): segments flagged, so the replay
    cannot say "no collision" (exit 1, not 0); the same bag with the plan in the planning frame is clear (its
    first verdict fails safe, no predictions yet; the next one, with them, is judged clear)."""
    scenario = load_scenario(str(SCENARIOS / "s101_0000_ur5_normal.yaml"))
    start = bag.BAG_EPOCH_NS + 10**9
    for frame, code in (("map", 1), ("", 0)):
        path = tmp_path / f"plan_in_{frame or 'the_planning_frame'}"
        _write_bag(path, [("/plan", bag.PLAN_TYPE, plan_to_msg(scenario.plan, start, frame)),
                          ("/obstacles", bag.OBSTACLES_TYPE, MarkerArray())])
        proc = _cli("replay", str(path), "--json")
        lines = [json.loads(line) for line in proc.stdout.splitlines()]
        assert proc.returncode == code, (frame, proc.stdout[-800:], proc.stderr[-500:])
        assert lines[-1]["status"] == ("ERROR" if frame == "map" else "OK") and lines[0]["at_risk_segments"]


# ------------------------------------------------- the replay judges where the node judges, as it is configured
def _executed_segment(scenario, stamp_ns: int) -> int:
    """The plan segment the executing robot is in at a bag stamp: from the scenario's execution block."""
    plan = scenario.plan
    tau = float(scenario.execution.plan_time(np.array([(stamp_ns - _plan_start()) * 1e-9]), plan.window)[0])
    return int(np.searchsorted(plan.times, tau, side="right")) - 1


def test_the_replay_timer_fails_safe_when_predictions_stop(tmp_path):
    """Snapshots stop 1 s into the plan. As the node's re-check timer does (check_rate, on the bag's clock),
    the replay fails safe once the last snapshot is prediction_timeout old, flagging the segment the
    executing robot is in and every later one; judged on arrivals alone it says nothing after that
    snapshot, so its last word on the plan would have been the verdict of old predictions."""
    scenario = load_scenario(str(LIVE / "s105_0004_ur5_plain_exec.yaml"))
    full, cut = tmp_path / "full", tmp_path / "cut"
    bag.scenario_to_bag(scenario, str(full))
    _filtered(full, cut, keep=lambda topic, stamp: topic != "/obstacles" or stamp <= _plan_start() + 10**9)
    timeout, rate = 0.3, 20.0
    config = _config(scenario, prediction_timeout=timeout, check_rate=rate)
    verdicts = list(bag.replay(str(cut), None, config))
    last = max(v.stamp_ns for v in verdicts if v.trigger == "obstacles")
    executed_end = _plan_start() + int(bag.executed_end(scenario) * 1e9)
    after = [v for v in verdicts if last < v.stamp_ns < executed_end - 10**8]
    assert after and {v.trigger for v in after} == {"timer"}
    stale = [v for v in after if v.stamp_ns - last > timeout * 1e9]
    assert stale[0].stamp_ns - last <= (timeout + 1.0 / rate) * 1e9 + 1  # at the first tick after the timeout
    for v in stale:
        assert v.level == session.ERROR and "stale" in v.message, v
        assert (v.time_to_collision, v.min_separation) == (0.0, -np.inf)
        now = _executed_segment(scenario, v.stamp_ns)
        assert set(range(now, scenario.plan.segment_count)) <= set(v.at_risk_segments), (now, v.at_risk_segments)
    assert all(v.level != session.ERROR for v in after if v.stamp_ns - last <= timeout * 1e9)
    arrivals = list(bag.replay(str(cut), None, config, timer=False))
    assert not [v for v in arrivals if last < v.stamp_ns < executed_end]
    assert [v.stamp_ns for v in arrivals] == [v.stamp_ns for v in verdicts if v.trigger != "timer"]


def test_the_replay_timer_fails_safe_within_a_period_of_the_node_timer(tmp_path):
    """The same cut bag played into the node over DDS on the bag's clock: its own re-check timer fails safe
    on the stale predictions within one period of the timeout, as the replay's does (the two timers' phases
    differ, and the node's clock moves in the bag's 10 ms steps), and both flag the segment the executing
    robot is in and every later one."""
    scenario = load_scenario(str(LIVE / "s105_0004_ur5_plain_exec.yaml"))
    full, cut = tmp_path / "full", tmp_path / "cut"
    bag.scenario_to_bag(scenario, str(full))
    _filtered(full, cut, keep=lambda topic, stamp: topic != "/obstacles" or stamp <= _plan_start() + 10**9)
    values = {"prediction_timeout": 0.3, "check_rate": 10.0, "publish_markers": False}
    replayed = list(bag.replay(str(cut), None, SessionConfig(**values)))
    last = max(v.stamp_ns for v in replayed if v.trigger == "obstacles")
    h = Harness(use_sim_time=True, **values)
    try:
        h.wait_connected()
        played = _play_into_node(h, cut)
    finally:
        h.close()
    timeout, period, step = int(0.3e9), int(0.1e9), int(bag.JOINT_STATES_PERIOD * 1e9)
    replay_at = next(v.stamp_ns for v in replayed if v.level == session.ERROR and "stale" in v.message)
    node_at, node_j = next((t, j) for t, j in played if j.level == session.ERROR and "stale" in j.message)
    assert last + timeout < replay_at <= last + timeout + period
    assert last + timeout < node_at <= last + timeout + period + step
    for at, segments in ((replay_at, next(v for v in replayed if v.stamp_ns == replay_at).at_risk_segments),
                         (node_at, node_j.at_risk_segments)):
        now = _executed_segment(scenario, at)
        assert set(range(now, scenario.plan.segment_count)) <= set(segments), (at, now, segments)


def _path_bag(scenario, source, target, topic: str = "/person") -> None:
    """The scenario's bag with its one obstacle predicted on a nav_msgs/Path topic instead of /obstacles:
    a path from every snapshot's instant on, as the predictor's snapshots are."""
    (ob,) = scenario.obstacles
    start, end = _plan_start(), bag.executed_end(scenario)
    stamps = range(bag.BAG_EPOCH_NS + bag.OBSTACLES_AT_NS, start + int(end * 1e9), int(bag.PREDICTION_STEP * 1e9))
    extra = [(topic, bag.PATH_TYPE, stamp, path_to_msg(p.times, p.positions, start))
             for stamp in stamps for p in bag.predicted_from([ob], (stamp - start) * 1e-9, end)]
    _filtered(source, target, drop={"/obstacles"}, extra=tuple(extra))


@pytest.mark.parametrize("name", ["s101_0002_ur5_time_shift", "s101_0000_ur5_normal"])
def test_path_topics_configured_are_replayed_as_obstacles(tmp_path, labels, name):
    """A person predicted on a Path topic (path_topics, path_sizes) is judged against the labels as the
    snapshots are; the same bag replayed without that topic configured is not "clear": no predictions."""
    scenario = load_scenario(str(SCENARIOS / f"{name}.yaml"))
    (ob,) = scenario.obstacles
    assert ob.roll == 0.0 and np.allclose(ob.extents, [ob.depth, ob.width, ob.height])  # a Path has one size
    full, paths = tmp_path / "full", tmp_path / "paths"
    bag.scenario_to_bag(scenario, str(full))
    _path_bag(scenario, full, paths)
    config = _config(scenario, path_topics=("/person",), path_sizes=(ob.width, ob.height, ob.depth),
                     uncertainty_growth_rate=ob.growth_rate)
    verdicts = list(bag.replay(str(paths), None, config))
    judged = _first_judged(verdicts)
    (want,) = labels[name]
    (got,) = judged.obstacles
    assert got["id"] == "/person" and got["collision"] == want["collision"]
    assert set(want["at_risk_segments"]) <= set(judged.at_risk_segments)
    if want["collision"]:
        assert got["first_collision_time"] <= want["first_collision_time"] + 0.02
    else:
        assert want["min_distance"] > CLEAR_MARGIN and not judged.at_risk_segments
    assert {v.trigger for v in verdicts if v.plan_index == 0} >= {"plan", "path /person"}
    unconfigured = [v for v in bag.replay(str(paths), None, _config(scenario)) if v.plan_index == 0]
    assert unconfigured and all(v.level == session.ERROR and "no predictions" in v.message and v.at_risk_segments
                                for v in unconfigured)


def test_replay_reads_the_nodes_parameters_file_as_the_named_node(tmp_path, labels):
    """`--params-file` as ROS applies it to the node `--node-name`: the wildcard entry, then the node's own
    (here in the nested namespace form), another node's entry left out; a relative path topic resolves in
    the node's namespace. The person passes clear by 0.48 m: only the node's own entry (growth 0.02, the
    person on cell/person) judges it clear; the wildcard's growth 0.5 or its path topic would flag it."""
    name = "s101_0000_ur5_normal"
    scenario = load_scenario(str(SCENARIOS / f"{name}.yaml"))
    assert labels[name][0]["min_distance"] > CLEAR_MARGIN
    full, paths = tmp_path / "full", tmp_path / "paths"
    bag.scenario_to_bag(scenario, str(full))
    _path_bag(scenario, full, paths, topic="/cell/person")
    params = tmp_path / "cell.yaml"
    params.write_text(
        "/**:\n  ros__parameters: {path_topics: [/nobody], path_sizes: [1.0, 1.0, 1.0], uncertainty_growth_rate: 0.5,"
        " publish_frequency: 2.0}\n"
        "cell:\n  paci_watchdog:\n    ros__parameters:\n      path_topics: [person]\n"
        "      path_sizes: [0.6, 0.8, 0.8]\n      uncertainty_growth_rate: 0.02\n"
        "/cell/other_node:\n  ros__parameters: {uncertainty_growth_rate: 0.5}\n")
    recorded = ["--plan-topic", "/plan", "--obstacles-topic", "/obstacles", "--joint-states-topic", "/joint_states"]
    proc = _cli("replay", str(paths), "--node-name", "/cell/paci_watchdog")
    assert proc.returncode == 2 and "has no plan on /cell/plan" in proc.stderr  # the node's plan resolves there
    proc = _cli("replay", str(paths), "--json", "--params-file", str(params), "--node-name", "/cell/paci_watchdog",
                *recorded)
    assert proc.returncode == 0, (proc.stdout[-800:], proc.stderr)
    lines = [json.loads(line) for line in proc.stdout.splitlines()]
    judged = [line for line in lines if line["plan_index"] == 0 and line["obstacles"]]
    assert judged and all(line["message"] == "clear" and line["obstacles"][0]["id"] == "person" for line in judged)
    assert "path /cell/person" in {line["trigger"] for line in lines}  # the topic it came on
    proc = _cli("replay", str(paths), "--json", "--params-file", str(params))  # as /paci_watchdog: the wildcard only
    assert proc.returncode == 1, proc.stderr
    running = [json.loads(line) for line in proc.stdout.splitlines()]
    running = [line for line in running if line["plan_index"] == 0 and line["message"] != "plan finished"]
    assert running and all(line["message"] == "cannot judge: no predictions yet" for line in running)
    proc = _cli("replay", str(paths), "--json", "--params-file", str(params), "--node-name", "/cell/paci_watchdog",
                *recorded, "--growth-rate", "0.5")  # an option overrides the file: the person now grows into the arm
    assert proc.returncode == 1 and any(json.loads(line)["status"] == "WARN" for line in proc.stdout.splitlines())
    params.write_text("/**/paci_watchdog:\n  ros__parameters:\n    path_topics: [/person]\n    safety_margin: 0\n")
    proc = _cli("replay", str(paths), "--params-file", str(params))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "parameter 'safety_margin'" in proc.stderr
    # a misspelled name is ignored by ROS without a word: the replay names it, as the node does in its log
    params.write_text("/**/paci_watchdog:\n  ros__parameters:\n    path_topics: [/person]\n    saftey_margin: 0.5\n")
    proc = _cli("replay", str(paths), "--params-file", str(params), *recorded)
    warnings = [line for line in proc.stderr.splitlines() if "ignored parameters" in line]
    assert len(warnings) == 1 and "saftey_margin (did you mean safety_margin?)" in warnings[0], proc.stderr


def test_a_replay_that_failed_safe_until_its_plan_finished_does_not_exit_clear(tmp_path, labels):
    """Every snapshot is in another frame, so the colliding plan is never checked, and the bag goes on past
    the plan's end ("plan finished", OK): the replay must not say "no collision" (exit 1, not 0)."""
    name = "s101_0002_ur5_time_shift"
    scenario = load_scenario(str(SCENARIOS / f"{name}.yaml"))
    assert labels[name][0]["collision"]
    start = _plan_start()
    stamps = list(range(start - 10**8, start + int((scenario.plan.window[1] + 1.0) * 1e9), 10**8))
    messages = [("/plan", bag.PLAN_TYPE, plan_to_msg(scenario.plan, start))]
    messages += [("/obstacles", bag.OBSTACLES_TYPE, obstacles_to_markers(scenario.obstacles, start, "camera_link"))
                 for _ in stamps]
    path = tmp_path / "foreign_frame"
    _write_bag(path, messages, [start - 2 * 10**8, *stamps])
    proc = _cli("replay", str(path), "--json", "--no-timer")
    lines = [json.loads(line) for line in proc.stdout.splitlines()]
    assert lines[-1]["message"] == "plan finished" and lines[-1]["status"] == "OK"
    assert any(line["status"] == "ERROR" and "camera_link" in line["message"] for line in lines)
    assert proc.returncode == 1, (proc.stdout[-500:], proc.stderr[-500:])


@pytest.mark.parametrize("option", [("--lead", "inf"), ("--lead", "1e300"), ("--snapshot-period", "nan"),
                                    ("--snapshot-period", "1e-300"), ("--snapshot-period", "inf")])
def test_scenario_to_bag_refuses_unusable_timing_in_one_line_and_writes_nothing(tmp_path, option):
    out = tmp_path / "never"
    proc = _cli("scenario-to-bag", str(SCENARIOS / "s101_0000_ur5_normal.yaml"), str(out), *option)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "scenario-to-bag needs" in proc.stderr, proc.stderr
    assert not out.exists()


def test_scenario_bags_offer_the_qos_the_node_subscribes_with(tmp_path):
    """`ros2 bag play` publishes each topic with the QoS recorded for it (RELIABLE VOLATILE when none is): each
    must match the node's subscription, by rmw's own compatibility check, or the node, hearing a publisher it
    cannot match, fails safe (robot_description: the node's subscription is TRANSIENT_LOCAL)."""
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        QoSCompatibility,
        QoSProfile,
        ReliabilityPolicy,
        qos_check_compatible,
    )
    from rosbags.rosbag2 import Reader

    scenario = load_scenario(str(SCENARIOS / "s101_0002_ur5_time_shift.yaml"))
    path = tmp_path / "b"
    bag.scenario_to_bag(scenario, str(path))
    subscriptions = {"/robot_description": wd.ROBOT_DESCRIPTION_QOS, "/plan": wd.PLAN_QOS,
                     "/obstacles": wd.OBSTACLES_QOS, "/joint_states": wd.JOINT_STATES_QOS}
    with Reader(path) as reader:
        assert {c.topic for c in reader.connections} == set(subscriptions)
        for connection in reader.connections:
            (offered,) = connection.ext.offered_qos_profiles
            publisher = QoSProfile(history=HistoryPolicy(offered.history.value), depth=offered.depth,
                                   reliability=ReliabilityPolicy(offered.reliability.value),
                                   durability=DurabilityPolicy(offered.durability.value))
            compatibility, why = qos_check_compatible(publisher, subscriptions[connection.topic])
            assert compatibility != QoSCompatibility.ERROR, (connection.topic, why)
