"""Execution-aware watchdog: progress from /joint_states, the timing model, and its fail-safes.

Three layers: the progress tracker on its own (truth: the time the simulated robot was at), the
session fed message objects (truth: what the scenario and its labels say), and the installed node
over DDS against a late, slow simulated controller (truth: test/scenarios/live/labels.json, motion
from the benchmarks' independent reference implementation).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState

from paci_watchdog.core import progress
from paci_watchdog.core.obstacles import make_obstacle
from paci_watchdog.core.plan import APPROACH, make_plan
from paci_watchdog.core.progress import ProgressTracker
from paci_watchdog.ros.build import obstacles_to_markers, plan_to_msg, to_stamp
from paci_watchdog.session.session import ERROR, OK, WARN, SessionConfig, WatchdogSession
from test.feeding import edge

from ..conftest import SCENARIOS
from ..ros_harness import DOMAIN_ID

REPO = Path(__file__).resolve().parents[2]
HOME = np.array([0.0, -0.6, 1.2, -0.6, 0.0, 0.0])
T0 = 1_000_000_000_000  # a plan start (ns) on the test clock


def _swing(ur5, duration=4.0, points=9, pan=(-1.0, 1.0), t_first=0.0):
    q = np.repeat(HOME[None, :], points, axis=0)
    q[:, 0] = np.linspace(*pan, points)
    return list(ur5.joint_names[:6]), np.linspace(t_first, t_first + duration, points), q


# ------------------------------------------------------------------ progress tracker (pure core)
def test_progress_follows_a_path_that_revisits_its_poses(ur5):
    """Out and back: every pose is visited twice; the tracker must report the visit the robot is on."""
    joints = list(ur5.joint_names[:6])
    q = np.repeat(HOME[None, :], 3, axis=0)
    q[:, 0] = [0.0, 1.0, 0.0]
    plan = make_plan(ur5, joints, [0.0, 2.0, 4.0], q)
    tracker = ProgressTracker(plan, np.array([ur5.idx_q[n] for n in joints]))
    delay, scale = 0.3, 0.8
    for t in np.arange(0.0, 6.0, 0.05):
        tau = min(max(0.0, t - delay) * scale, 4.0)
        measured = plan.positions_at(np.array([tau]))[0, :6]
        p = tracker.update(t, measured, 0.05)
        assert p.tracking and p.lo - 1e-9 <= tau <= p.hi + 1e-9, (t, tau, p)
        assert p.hi - p.lo < 0.1 or tau in {0.0, 4.0}
    assert tracker.last.lo >= 3.5  # it ended on the way back, not at the first visit
    assert tracker.last.rate is None or tracker.last.rate == pytest.approx(0.0, abs=0.1)


def test_progress_rate_measures_the_speed_scale(ur5):
    joints, times, q = _swing(ur5)
    plan = make_plan(ur5, joints, times, q)
    tracker = ProgressTracker(plan, np.array([ur5.idx_q[n] for n in joints]))
    for t in np.arange(0.0, 2.0, 0.01):
        p = tracker.update(t, plan.positions_at(np.array([0.7 * t]))[0, :6], 0.05)
    assert p.rate == pytest.approx(0.7, abs=0.05)


def test_a_dwell_matches_its_whole_duration(ur5):
    joints = list(ur5.joint_names[:6])
    q = np.repeat(HOME[None, :], 4, axis=0)
    q[:, 0] = [0.0, 1.0, 1.0, 0.0]  # stands still from 1 s to 2 s
    plan = make_plan(ur5, joints, [0.0, 1.0, 2.0, 3.0], q)
    tracker = ProgressTracker(plan, np.array([ur5.idx_q[n] for n in joints]))
    for t in np.arange(0.0, 1.5, 0.05):
        p = tracker.update(t, plan.positions_at(np.array([min(t, 1.0)]))[0, :6], 0.05)
    assert p.lo <= 1.0 + 0.02 and p.hi >= 1.5  # anywhere in the dwell, up to now


def test_a_long_plan_is_tracked_with_bounded_memory(ur5):
    """A 40 000 s plan (max_slabs raised) sampled every 10 ms would hold 4e6 poses: it is sampled more coarsely,
    and the tracker still finds the robot where the plan has it, the interval widened by the coarser step."""
    joints, times, q = _swing(ur5, duration=40_000.0, points=5)
    plan = make_plan(ur5, joints, times, q)
    tracker = ProgressTracker(plan, np.array([ur5.idx_q[n] for n in joints]))
    assert len(tracker.times) <= progress.MAX_SAMPLES + 1 and tracker.step == pytest.approx(0.04)
    tau = 12_345.678
    p = tracker.update(tau, plan.positions_at(np.array([tau]))[0, :6], 0.05)
    assert p.tracking and p.lo <= tau <= p.hi and p.hi - p.lo < 0.2


def test_a_state_off_the_plan_is_not_tracking(ur5):
    """The elbow 0.3 rad away from where the plan has it: not tracking, and the report names the elbow."""
    joints, times, q = _swing(ur5)
    plan = make_plan(ur5, joints, times, q)
    tracker = ProgressTracker(plan, np.array([ur5.idx_q[n] for n in joints]))
    off = plan.positions_at(np.array([0.5]))[0, :6] + np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.0])
    p = tracker.update(0.5, off, 0.1)
    assert not p.tracking and p.worst_joint == "elbow_joint" and p.error == pytest.approx(0.3, abs=1e-6)


# ------------------------------------------------------------------ session (message objects, no graph)
def _stamp(ns: int) -> Time:
    return to_stamp(ns)


def _joint_state(names, positions, ns) -> JointState:
    msg = JointState(name=list(names), position=[float(v) for v in positions])
    msg.header.stamp = _stamp(ns)
    return msg


class Cell:
    """A session with a plan, predictions and a simulated controller (late by delay, at speed scale)."""

    def __init__(self, robot, joints, times, q, obstacles, delay=0.0, scale=1.0, initial=None, **config):
        config.setdefault("uncertainty_growth_rate", 0.0)
        config.setdefault("prediction_timeout", 100.0)
        self.session = WatchdogSession(robot, SessionConfig.from_values(config))
        self.plan = make_plan(robot, joints, times, q, None, None, None, initial)
        self.joints, self.delay, self.scale, self.initial = joints, delay, scale, initial
        self.obstacles = obstacles
        self.idx = [robot.idx_q[n] for n in joints]

    def state_at(self, t: float) -> np.ndarray:
        w0 = self.plan.window[0]
        tau = w0 + max(0.0, t - w0 - self.delay) * self.scale
        return self.plan.positions_at(np.array([tau]))[0, self.idx]

    def start(self, with_joint_states: bool = True) -> None:
        if with_joint_states:
            edge(self.session).on_joint_states(_joint_state(self.joints, self.state_at(-0.5), T0 - 500_000_000),
                                         T0 - 500_000_000)
        edge(self.session).on_obstacles(obstacles_to_markers(self.obstacles, T0), T0 - 500_000_000)
        edge(self.session).on_plan(plan_to_msg(self.plan, T0), T0 - 400_000_000)

    def run(self, until: float, step: float = 0.05, joint_states: bool = True):
        """Judgements at every step from -0.3 s to until (plan clock)."""
        out = []
        for t in np.arange(-0.3, until, step):
            ns = T0 + int(t * 1e9)
            if joint_states:
                edge(self.session).on_joint_states(_joint_state(self.joints, self.state_at(t), ns), ns)
            edge(self.session).on_obstacles(obstacles_to_markers(self.obstacles, T0), ns)
            out.append((t, self.session.judge(ns)))
        return out


def _quiet_cell(ur5, **config) -> tuple[Cell, list[str]]:
    """The swing plan with one person far away: a cell that is clear while nothing goes wrong."""
    joints, times, q = _swing(ur5)
    return Cell(ur5, joints, times, q, [make_obstacle("p", 0.1, 0.1, 0.1, [0.0], [[3.0, 3.0, 3.0]])], **config), joints


def _forearm(robot, plan, t):
    _, pos = robot.joint_placements(plan.positions_at(np.array([t])))
    elbow, wrist = robot.model.getJointId("elbow_joint"), robot.model.getJointId("wrist_1_joint")
    return 0.5 * (pos[0, elbow] + pos[0, wrist])


def test_a_late_robot_is_warned_of_in_time_only_when_following_joint_states(ur5):
    """The person arrives where the forearm is at 1.2 s, at 2.0 s: on time the arm has passed;
    0.8 s late, the arm meets them. Nominal timing says clear; following joint_states warns."""
    joints, times, q = _swing(ur5)
    plan = make_plan(ur5, joints, times, q)
    target = _forearm(ur5, plan, 1.2)
    person = make_obstacle("p", 0.15, 0.15, 0.15, [1.6, 2.0], [target + [0.0, 0.0, 1.5], target])
    late = Cell(ur5, joints, times, q, [person], delay=0.8)
    late.start()
    judged = late.run(2.0)
    # before the start, measured at plan time 0, the robot may run as slowly as min_speed_scale (0.5) with the
    # tolerance (0.1 s): the forearm's pose at 1.2 s can be reached as late as (1.2 + 0.1) / 0.5 = 2.6 s, when
    # the person stands there (from 2.0 s), so a collision is possible already: warned, segment 2 (1.0-1.5 s) flagged
    before = [j for t, j in judged if t < 0.0]
    assert before and all(j.level == WARN and 2 in j.at_risk_segments for j in before), \
        [(j.level, j.at_risk_segments) for j in before]
    warned = [t for t, j in judged if j.level == WARN]
    assert warned and min(warned) <= 2.0 - 0.3, warned  # warned at least 0.3 s before contact
    assert judged[-1][1].values["timing"] == "measured (joint_states)"
    nominal = Cell(ur5, joints, times, q, [person], delay=0.8)
    nominal.start(with_joint_states=False)
    seen = nominal.run(1.6, joint_states=False)
    assert all(j.level == OK for _, j in seen), [j.message for _, j in seen if j.level != OK][:1]
    assert seen[-1][1].values["timing"] == "nominal (no joint_states)"


def test_executed_segments_drop_out_by_measured_progress(ur5):
    joints, times, q = _swing(ur5)
    plan = make_plan(ur5, joints, times, q)
    target = _forearm(ur5, plan, 3.2)
    person = make_obstacle("p", 0.2, 0.2, 0.2, [0.0], [target])
    cell = Cell(ur5, joints, times, q, [person], delay=1.0, timing_tolerance=0.05)
    cell.start()
    judged = dict(cell.run(2.6))
    # at 2.5 s on the clock the robot, 1 s late, is at plan time 1.5: segments 3.. remain, none before 2
    j = judged[min(judged, key=lambda t: abs(t - 2.5))]
    assert j.level == WARN and min(j.at_risk_segments) >= 2 and 6 in j.at_risk_segments
    progress = [float(v) for v in j.values["progress (s)"].split("..")]
    assert progress[0] <= 1.5 <= progress[1]
    assert float(j.values["lag behind schedule (s)"]) == pytest.approx(1.0, abs=0.06)


def test_a_robot_that_leaves_the_plan_is_an_error_and_every_remaining_segment_is_flagged(ur5):
    cell, joints = _quiet_cell(ur5)
    cell.start()
    assert cell.run(1.0)[-1][1].level == OK
    ns = T0 + 1_050_000_000
    off = cell.state_at(1.05) + np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])  # the elbow is somewhere else
    edge(cell.session).on_joint_states(_joint_state(joints, off, ns), ns)
    j = cell.session.judge(ns)
    assert j.level == ERROR and "not following the plan" in j.message and "elbow_joint" in j.message
    # last seen on the plan at 1.0 s: every segment not surely executed by 1.0 - timing_tolerance
    assert j.at_risk_segments == list(range(1, 8))
    assert back_on_the_plan_is_judged_again(cell, joints)


def back_on_the_plan_is_judged_again(cell, joints) -> bool:
    """Back on the plan, the node judges again (the failure is not latched)."""
    ns = T0 + 1_100_000_000
    edge(cell.session).on_joint_states(_joint_state(joints, cell.state_at(1.1), ns), ns)
    return cell.session.judge(ns).level == OK


def test_joint_states_that_stop_are_an_error(ur5):
    cell, _ = _quiet_cell(ur5, joint_states_timeout=0.2)
    cell.start()
    assert cell.run(1.0)[-1][1].level == OK
    ns = T0 + 1_400_000_000  # 0.45 s after the last joint_states
    edge(cell.session).on_obstacles(obstacles_to_markers(cell.obstacles, T0), ns)
    j = cell.session.judge(ns)
    assert j.level == ERROR and "joint_states stopped" in j.message and j.at_risk_segments


def test_require_joint_states_makes_their_absence_an_error(ur5):
    cell, _ = _quiet_cell(ur5, require_joint_states=True)
    cell.start(with_joint_states=False)
    j = cell.run(0.5, joint_states=False)[-1][1]
    assert j.level == ERROR and "no joint_states" in j.message and j.at_risk_segments == list(range(8))


def test_the_approach_starts_from_the_state_measured_when_the_plan_arrives(ur5):
    """points[0] is 1.5 s ahead: the robot moves there from where joint_states say it is."""
    joints, times, q = _swing(ur5, t_first=1.5)
    start = HOME + np.array([1.2, -0.4, 0.0, 0.0, 0.0, 0.0])
    plan = make_plan(ur5, joints, times, q, None, None, None, start)
    wrist = _forearm(ur5, plan, 0.4)  # on the approach only
    person = make_obstacle("p", 0.15, 0.15, 0.15, [0.0, 1.0, 1.1], [wrist, wrist, wrist + [0, 0, 3.0]])
    cell = Cell(ur5, joints, times, q, [person], initial=start)
    cell.start()
    j = cell.run(0.0)[-1][1]
    assert j.level == WARN and j.at_risk_segments == [APPROACH]
    # no state known: the approach cannot be judged, so it is flagged (never "clear")
    blind = Cell(ur5, joints, times, q, [person])
    blind.start(with_joint_states=False)
    j = blind.run(0.0, joint_states=False)[-1][1]
    assert APPROACH in j.at_risk_segments and "approach" in j.message


def test_joint_states_that_bring_a_missing_start_state_ask_for_a_judgement_once(ur5):
    """The node judges at once on the joint_states that give a waiting approach its start state (then the
    approach is judged), and never again at the joint_states rate."""
    joints, times, q = _swing(ur5, t_first=1.5)
    person = make_obstacle("p", 0.1, 0.1, 0.1, [0.0], [[3.0, 3.0, 3.0]])
    cell = Cell(ur5, joints, times, q, [person])
    cell.start(with_joint_states=False)
    session = cell.session
    ns = T0 - 300_000_000  # the plan arrived 0.1 s ago and starts in 0.3 s
    assert not session.start_state_arrived(ns)  # nothing measured yet
    asked = []
    for _ in range(3):
        ns += 10_000_000
        asked.append(edge(session).on_joint_states(_joint_state(joints, q[0], ns), ns))  # judge now?
    assert asked == [True, False, False]
    j = session.judge(ns)
    assert APPROACH not in j.at_risk_segments and j.level == OK, j.message
    assert session.plan_state.initial_positions is not None


# ------------------------------------------------------------------ the installed node over DDS
LIVE = SCENARIOS / "live"


def _live_cell(names: list[str], warn: float = 0.3) -> list[str]:
    """The installed node against a late, slow controller and a 10 Hz predictor; returns the problems."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Int32MultiArray
    from visualization_msgs.msg import Marker, MarkerArray

    from bench import reference  # the benchmarks' independent implementation of the semantics
    from paci_watchdog.ros import node as wd

    labels = json.loads((LIVE / "labels.json").read_text())
    domain = DOMAIN_ID + 3
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    exe = str(Path(sys.executable).with_name("paci_watchdog"))
    proc = subprocess.Popen([exe, "--ros-args", "-p", "uncertainty_growth_rate:=0.0", "-p", "publish_markers:=false"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node("paci_live_peer", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    log: list[tuple[float, list[int]]] = []
    node.create_subscription(Int32MultiArray, "/paci_watchdog/at_risk_segments",
                             lambda m: log.append((time.time(), list(m.data))), wd.LATCHED_VERDICT_QOS)
    checks: list[str] = []
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: checks.extend(
        v.value for status in m.status for v in status.values if v.key == "check"), wd.STREAM_QOS)
    plan_pub = node.create_publisher(wd.JointTrajectory, "/plan", wd.PLAN_QOS)
    obs_pub = node.create_publisher(MarkerArray, "/obstacles", wd.OBSTACLES_QOS)
    js_pub = node.create_publisher(JointState, "/joint_states", wd.JOINT_STATES_QOS)
    problems = []
    try:
        end = time.time() + 30
        while time.time() < end and not (plan_pub.get_subscription_count() and js_pub.get_subscription_count()):
            executor.spin_once(timeout_sec=0.05)
        assert plan_pub.get_subscription_count(), "the node never subscribed"
        # subscribed is not yet ready: the kernel loads (or compiles, on a fresh install) in the background, and
        # on a loaded 2-core machine the node answers late until it has; a cell starts its robot once the
        # watchdog is up, which its diagnostics tell ("check": which check runs)
        end = time.time() + 180
        while time.time() < end and not any(c != "numpy (compiled kernel loading)" for c in checks):
            executor.spin_once(timeout_sec=0.05)
        assert checks and checks[-1] == "compiled", f"the node's check: {checks[-1:]}"
        for name in names:
            data = yaml.safe_load((LIVE / f"{name}.yaml").read_text())
            motion = reference.motion_of(data)
            obstacles = [reference.obstacle_of(o) for o in data["obstacles"]]
            plan = make_plan(_robot(data), data["plan"]["joint_names"], [p["t"] for p in data["plan"]["points"]],
                             [p["positions"] for p in data["plan"]["points"]], data["robot"].get("fixed_joints"),
                             [p.get("velocities") for p in data["plan"]["points"]],
                             [p.get("accelerations") for p in data["plan"]["points"]])
            # the scenario starts 1 s after its plan is sent (taken after the plan is made: loading the robot
            # model the first time takes a second on a loaded machine, and would eat the node's lead)
            scenario_start = time.time() + 1.0
            start_ns = int(scenario_start * 1e9)
            log.clear()
            plan_pub.publish(plan_to_msg(plan, start_ns, "world"))
            next_js = next_obs = time.time()
            while (now := time.time()) - scenario_start < motion.wall_end + 0.3:
                t = now - scenario_start
                if now >= next_js:
                    q = motion.positions(motion.tau(np.array([max(t, motion.w0)])))[0]
                    js_pub.publish(_joint_state(data["plan"]["joint_names"], q, int(now * 1e9)))
                    next_js += 0.01
                if now >= next_obs:
                    obs_pub.publish(_snapshot(obstacles, max(t, -1.0), motion.wall_end, scenario_start, Marker,
                                              MarkerArray))
                    next_obs += 0.1
                executor.spin_once(timeout_sec=0.002)
            truth = labels[name]
            hits = [lab for lab in truth if lab["collision"]]
            if hits:
                at = scenario_start + min(lab["first_collision_time"] for lab in hits) - warn
                before = [d for w, d in log if w <= at]
                if not before or not before[-1]:
                    problems.append(f"{name}: executed collision not warned {warn} s ahead")
            elif min(lab["min_distance"] for lab in truth) > 0.10 and any(d for w, d in log if w >= scenario_start):
                problems.append(f"{name}: flagged although clear by more than 0.10 m")
            obs_pub.publish(MarkerArray(markers=[Marker(action=Marker.DELETEALL)]))
            pause = time.time() + 0.3
            while time.time() < pause:
                executor.spin_once(timeout_sec=0.02)
        if proc.poll() is not None:
            problems.append("the node died")
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return problems


def _robot(data):
    from paci_watchdog.tools.scenario import cached_robot

    return cached_robot(data["robot"].get("model", "ur5"), None, ())


def _snapshot(obstacles, t_now, t_end, scenario_start, marker_cls, array_cls):
    """What a live predictor publishes at t_now: every obstacle from now on every 0.1 s (a short
    prediction keeps its own horizon), each step's extents as the marker scale."""
    markers = []
    for ob in obstacles:
        horizon = ob.times[-1] - ob.times[0]
        steps = np.arange(t_now, (t_now + horizon if horizon < 1.0 else t_end) + 1e-9, 0.1)
        _, centres, semi = ob.at(steps)
        for k, (t, c, s) in enumerate(zip(steps, centres, semi, strict=True)):
            m = marker_cls(ns=ob.id, id=k, type=marker_cls.SPHERE, action=marker_cls.ADD, text="growth_rate=0.0")
            m.header.stamp, m.header.frame_id = to_stamp(int((scenario_start + t) * 1e9)), "world"
            m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in c)
            m.pose.orientation.w = 1.0
            m.scale.x, m.scale.y, m.scale.z = (float(2 * v) for v in s)
            markers.append(m)
    return array_cls(markers=markers)


def test_installed_node_warns_of_late_and_slow_executions_over_dds():
    """A few live scenarios in CI time, the controller late and slow: an approach, one that nominal timing
    misses (judged without /joint_states it is clear 0.3 s before contact) and a clear one."""
    names = ["s105_0001_ur5_approach_exec", "s105_0004_ur5_plain_exec", "s105_0005_ur5_approach_exec"]
    assert _live_cell(names) == []


def test_the_last_plans_final_state_does_not_pin_progress_to_the_new_plans_end(ur5):
    """A new plan ends where the last one ended: the stale state must not be taken as 'finished'."""
    cell, joints = _quiet_cell(ur5)
    end_pose = cell.state_at(10.0)  # the previous plan left the robot here: the new plan's last pose
    edge(cell.session).on_joint_states(_joint_state(joints, end_pose, T0 - 450_000_000), T0 - 450_000_000)
    edge(cell.session).on_obstacles(obstacles_to_markers(cell.obstacles, T0), T0 - 450_000_000)
    edge(cell.session).on_plan(plan_to_msg(cell.plan, T0), T0 - 400_000_000)
    assert cell.session.judge(T0 - 400_000_000).level == ERROR  # the robot is not where the plan starts
    judged = cell.run(1.0)
    assert all(j.level == OK for _, j in judged), [j.message for _, j in judged if j.level != OK][:1]
    assert float(judged[-1][1].values["progress (s)"].split("..")[0]) < 1.0


def test_a_live_planning_frame_change_revalidates_the_plan_and_drops_old_predictions(ur5):
    cell, _ = _quiet_cell(ur5)
    cell.start()
    assert cell.run(0.2)[-1][1].level == OK  # plan (frame '') and predictions in 'world'
    values = cell.session.config.values()
    values["planning_frame"] = "table"
    cell.session.set_config(SessionConfig.from_values(values))
    ns = T0 + 300_000_000
    j = cell.session.judge(ns)
    assert j.level == ERROR and "planning frame changed" in j.message and j.at_risk_segments
    # a plan stamped in the old frame is refused once the frame changed
    world_plan = plan_to_msg(cell.plan, T0, "world")
    edge(cell.session).on_plan(world_plan, ns)
    j = cell.session.judge(ns)
    assert j.level == ERROR and "frame 'world', expected 'table'" in j.message


def test_joint_states_first_seen_after_the_start_do_not_invent_an_approach(ur5):
    """No state when the plan arrived: a later one must not become the approach's start (the tracker would
    then place the robot at the approach's beginning while it is 1.4 s into the plan)."""
    joints, times, q = _swing(ur5, t_first=1.5)
    start = HOME + np.array([1.2, -0.4, 0.0, 0.0, 0.0, 0.0])
    truth = make_plan(ur5, joints, times, q, None, None, None, start)  # what the controller executes
    person = make_obstacle("p", 0.1, 0.1, 0.1, [0.0], [[3.0, 3.0, 3.0]])
    cell = Cell(ur5, joints, times, q, [person])
    cell.start(with_joint_states=False)
    idx = [ur5.idx_q[n] for n in joints]
    for t in np.arange(2.9, 3.2, 0.05):
        ns = T0 + int(t * 1e9)
        edge(cell.session).on_joint_states(_joint_state(joints, truth.positions_at(np.array([t]))[0, idx], ns), ns)
        edge(cell.session).on_obstacles(obstacles_to_markers([person], T0), ns)
        j = cell.session.judge(ns)
        assert APPROACH not in j.at_risk_segments or j.level == ERROR
        if j.level != ERROR:
            lo, hi = (float(v) for v in j.values["progress (s)"].split(".."))
            assert lo - 0.1 <= t <= hi + 0.1, (t, j.values["progress (s)"])
    assert cell.session.plan_state.initial_positions is None


def test_joint_states_stamped_long_before_they_arrive_are_an_error(ur5):
    """An old stamp would have the timing model count the robot as moving since then: refused."""
    cell, joints = _quiet_cell(ur5)
    cell.start()
    assert cell.run(1.0)[-1][1].level == OK
    ns = T0 + 1_000_000_000
    edge(cell.session).on_joint_states(_joint_state(joints, cell.state_at(1.0), ns - 800_000_000), ns)
    j = cell.session.judge(ns)
    assert j.level == ERROR and "joint_states are stale" in j.message and j.at_risk_segments
