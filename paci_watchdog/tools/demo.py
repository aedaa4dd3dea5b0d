"""The demo: the watchdog node on the UR5, a plan publisher and a simulated person, over DDS.

Plays the paper's three situations (collision, crossing at different times, collision after a
curve) and a fourth where the controller runs late (the node follows /joint_states from a
simulated controller), then E, a person crossing in front of a reaching arm, with the node's speed advice
applied by the controller and without (the executed clearance of both in one picture); prints every verdict the
node publishes as it changes (and E's advised scale), and writes a picture of each.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import tempfile
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from paci_watchdog.check import kernels
from paci_watchdog.check.watchdog import Watchdog, WatchdogSettings, segments_text
from paci_watchdog.core.errors import InputError, cannot_write
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.settings import NODE_NAME
from paci_watchdog.ros import build
from paci_watchdog.ros import node as wd
from paci_watchdog.session.records import stamp_text
from paci_watchdog.session.session import WatchdogSession
from paci_watchdog.tools.bag import predicted_from
from paci_watchdog.tools.clearance import executed_clearance
from paci_watchdog.tools.situations import ADVICE_PARAMETERS, Situation, crossing_situations, paper_situations

LEVELS = {wd.OK: "OK   ", wd.WARN: "WARN ", wd.ERROR: "ERROR"}
# The paper's situations assume the robot runs exactly on schedule; D uses the default timing model
# (a controller as slow as half speed, 0.1 s early or late, followed through /joint_states). Under the
# default, B is flagged too: a half-speed arm could still meet that person.
ON_SCHEDULE = {"min_speed_scale": 1.0, "timing_tolerance": 0.0}
FACTOR_PERIOD = 0.1  # s between speed_scaling messages while the factor stands


class Stage:
    """The robot controller's plan publisher and the person's predictor, plus a listener."""

    def __init__(self, context: rclpy.Context, robot: RobotModel) -> None:
        self.robot = robot  # the simulated controller's model: maps plan joints to coordinates
        self.node = rclpy.create_node("paci_demo_stage", context=context)
        self.plan_pub = self.node.create_publisher(JointTrajectory, "plan", wd.PLAN_QOS)
        self.obstacles_pub = self.node.create_publisher(MarkerArray, "obstacles", wd.OBSTACLES_QOS)
        self.joint_states_pub = self.node.create_publisher(JointState, "joint_states", wd.JOINT_STATES_QOS)
        self.last_state: JointState | None = None  # where the simulated robot stands between situations
        self.segments: list[int] = []
        self.ttc = math.inf
        self.separation = math.inf
        self.level = wd.OK
        self.message = ""
        self.stamp = ""
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, wd.STREAM_QOS)
        # the controller's side of the speed advice: the factor it applies (from E on; after E 1, so the node never
        # finds speed_scaling stopped), and the node's advice, with the QoS the node offers it
        self.speed_scaling_pub = self.node.create_publisher(Float64, "speed_scaling", wd.SPEED_SCALING_QOS)
        self.controller: Controller | None = None
        self.factor_sent = -math.inf  # monotonic time of the last speed_scaling message
        self.session: WatchdogSession | None = None  # the node's (same process): which joint state it judged
        self.states_seen: list[tuple[int, int]] = []  # the node's newest joint state (received, stamp) as it changed
        # two arguments: rclpy passes the message info too (its DDS timestamps); its typing knows only one
        self.node.create_subscription(Float64, f"/{NODE_NAME}/safe_speed_scale", self._on_advice,  # type: ignore[arg-type]
                                      wd.SAFE_SPEED_QOS)

    def note_state(self) -> None:
        """After each callback (spin_once runs one): the node's newest joint state, kept for _on_advice."""
        state = None if self.session is None else self.session.joint_state
        if state is not None and (not self.states_seen or self.states_seen[-1][0] != state.received_ns):
            self.states_seen = [*self.states_seen[-50:], (state.received_ns, state.stamp_ns)]

    def publish_factor(self, changed: bool = False) -> None:
        """The factor the simulated controller applies, on speed_scaling (as a relay of the controller's), from E
        on: on a change, else at FACTOR_PERIOD (well within joint_states_timeout)."""
        if self.controller is None or not (self.controller.scaled or self.factor_sent > -math.inf):
            return  # A-D as before E (no relay) until E has run: then 1, or the node would find it stopped
        now = time.monotonic()
        if changed or now - self.factor_sent >= FACTOR_PERIOD:
            self.speed_scaling_pub.publish(Float64(data=self.controller.applied()))
            self.factor_sent = now

    def _on_advice(self, msg: Float64, info: dict) -> None:
        """~/safe_speed_scale: applied at once by the controller that follows it; printed as it changes."""
        controller = self.controller
        if controller is None:
            return
        now = self.node.get_clock().now().nanoseconds
        # the joint state the advice was judged from: the node's newest received before it was published (one
        # executor: no state is taken while the node judges)
        measured = next((stamp for received, stamp in reversed(self.states_seen)
                         if received < info["source_timestamp"]), None)
        if not controller.on_advice(msg.data, now, info, measured):
            return
        if controller.follows_advice:
            self.publish_factor(changed=True)  # the node hears the change at once, not at the next control step
            arrival, published, measured_ms = controller.delays_ms[-1]
            said = (f"applied{' (stop: holds its pose)' if controller.factor == 0 else ''} {arrival:.2f} ms after "
                    f"its arrival ({published:.2f} ms after the node published it, {measured_ms:.1f} ms after the "
                    "joint state it was judged from)")
        else:
            said = "ignored: the controller keeps full speed"
        print(f"  t={controller.t(now):+5.2f}s  advised speed scale {msg.data:g}: {said}", flush=True)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        """One diagnostics message holds the whole verdict: printing from it never mixes two checks."""
        status = msg.status[0]
        values = {kv.key: kv.value for kv in status.values}
        self.level = int.from_bytes(status.level, "little")
        self.message = status.message
        self.stamp = values.get("plan stamp", "")
        segments = values.get("at-risk segments", "none")
        self.segments = [] if segments == "none" else [int(v) for v in segments.split(",")]
        self.ttc = float(values.get("time to first collision (s)", "inf"))
        self.separation = float(values.get("min separation (m)", "inf"))


class Controller:
    """The simulated controller of one situation: where the robot is (trajectory time tau), what it applied.

    Without speed advice (A-D) tau follows the situation's Execution. For E it runs as the Jazzy
    joint_trajectory_controller's speed scaling does: before the plan's start the robot waits at its start; from
    then on tau advances `factor` trajectory seconds per second (tau += factor dt each control step), the factor
    being the newest ~/safe_speed_scale (0 for -1 or 0: it holds its pose), applied in the callback that receives
    it (E_speed_advice), or 1 whatever is advised (E_without_advice)."""

    def __init__(self, situation: Situation, start_ns: int, robot: RobotModel) -> None:
        self.plan, self.start_ns, self.execution = situation.plan, start_ns, situation.execution
        self.scaled = situation.advice_applied is not None  # E: tau integrated from the applied factor
        self.follows_advice = situation.advice_applied is True
        self.columns = [robot.idx_q[n] for n in situation.plan.joint_names]
        self.tau = float(self.plan.window[0])
        self.factor = 1.0
        self.t_last = -math.inf
        self.log: list[tuple[float, float, np.ndarray]] = []  # (plan-clock t, factor applied, coordinates)
        self.advice: list[tuple[float, float]] = []  # (plan-clock t, advised scale) as it changed
        # ms from the advice's arrival, its publication, the joint state it was judged from, to its application
        self.delays_ms: list[tuple[float, float, float]] = []

    def t(self, clock_ns: int) -> float:
        return (clock_ns - self.start_ns) * 1e-9

    def advance(self, clock_ns: int) -> float:
        """Trajectory time at clock_ns: integrated over the steps since the last one at the factor applied."""
        t = self.t(clock_ns)
        w0, w1 = self.plan.window
        if not self.scaled:
            return float(self.execution.plan_time(np.array([t]), self.plan.window)[0])
        if t > w0:
            self.tau = min(self.tau + self.factor * max(t - max(self.t_last, w0), 0.0), w1)
        self.t_last = max(self.t_last, t)
        return self.tau

    def applied(self) -> float:
        """The factor on speed_scaling: the one integrated (E), else the Execution's scale (A-D: 1)."""
        return self.factor if self.scaled else float(self.execution.speed_scale)

    def finished(self) -> bool:
        return self.scaled and self.tau >= self.plan.window[1]

    def state(self, clock_ns: int) -> tuple[np.ndarray, np.ndarray | None]:
        """The plan's joints' positions at clock_ns and, for E, velocities (dq/dtau times the factor applied;
        A-D publish positions only, as before)."""
        tau = self.advance(clock_ns)
        if not self.scaled:
            return self.plan.positions_at(np.array([tau]))[0, self.columns], None
        h = 1e-4
        coords = self.plan.positions_at(np.array([tau - h, tau, tau + h]))
        rate = self.factor if self.plan.window[0] < self.t(clock_ns) and tau < self.plan.window[1] else 0.0
        self.log.append((self.t(clock_ns), self.factor, coords[1]))
        return coords[1, self.columns], (coords[2, self.columns] - coords[0, self.columns]) / (2 * h) * rate

    def on_advice(self, advised: float, clock_ns: int, info: dict, measured_ns: int | None) -> bool:
        """A ~/safe_speed_scale (on every check): recorded when it changed and, by a controller that follows the
        advice, applied at once (tau first integrated to now at the old factor). measured_ns: the stamp of the
        joint state it was judged from (None: not known). Returns whether it changed."""
        if self.advice and self.advice[-1][1] == advised:
            return False
        self.advice.append((self.t(clock_ns), advised))
        if self.follows_advice:
            self.advance(clock_ns)
            self.factor = max(float(advised), 0.0)
            applied = time.time_ns()  # the DDS timestamps are system time, as the node's clock
            self.delays_ms.append(((applied - info["received_timestamp"]) * 1e-6,
                                   (applied - info["source_timestamp"]) * 1e-6,
                                   math.nan if measured_ns is None else (applied - measured_ns) * 1e-6))
        return True


def _timing_parameters(watchdog: wd.PaciWatchdogNode, situation: Situation) -> str:
    """The situation's timing model (and E's speed advice) on the node (live parameters); returns a line saying
    which. A-D run with the advice off, as the node's default."""
    values: dict[str, Any] = dict(ON_SCHEDULE) if situation.on_schedule else {
        name: wd.PARAMETERS[name].default for name in ON_SCHEDULE}
    said = dict(values)
    if situation.advice_applied is None:
        values.update({name: wd.PARAMETERS[name].default for name in ADVICE_PARAMETERS})
    else:
        values.update(ADVICE_PARAMETERS)
        said.update(ADVICE_PARAMETERS)
    watchdog.set_parameters([Parameter(name, value=value) for name, value in values.items()])
    return ", ".join(f"{name} {value}" for name, value in said.items())


def _play(situation: Situation, stage: Stage, executor: SingleThreadedExecutor, watchdog: wd.PaciWatchdogNode,
          lead: float = 1.0) -> dict:
    """Run one situation in real time; print each verdict change; return what was seen."""
    node = stage.node
    start = node.get_clock().now().nanoseconds + int(lead * 1e9)
    plan = situation.plan
    joints = list(plan.joint_names)
    controller = stage.controller = Controller(situation, start, stage.robot)

    def publish_state(clock_ns: int) -> None:  # the controller's joint_state_broadcaster, and its factor
        q, v = controller.state(clock_ns)
        state = JointState(name=joints, position=[float(x) for x in q])
        if v is not None:
            state.velocity = [float(x) for x in v]
        state.header.stamp = build.to_stamp(clock_ns)
        stage.joint_states_pub.publish(state)
        stage.last_state = state
        stage.publish_factor()

    execution = situation.execution
    # how much longer than planned it runs: E's length depends on the advice applied (predicted far enough for a
    # run at a third of the plan's speed; the loop ends when the controller has finished the plan)
    late = 2.0 * (plan.window[1] - plan.window[0]) if controller.scaled else execution.end(plan.window) - plan.window[1]
    t_end = plan.window[1] + late + 1.0

    def predictions(clock_ns: int) -> MarkerArray:  # the person's predictor: from the present on, held to t_end
        return build.obstacles_to_markers(predicted_from(situation.obstacles, (clock_ns - start) * 1e-9, t_end), start)

    timing = _timing_parameters(watchdog, situation)
    print(f"\n=== {situation.name}: {situation.description} "
          f"({'a collision is coming' if situation.expect_collision else 'no collision should be predicted'})")
    print(f"  timing model: {timing}")
    if execution.start_delay or execution.speed_scale != 1.0:
        nominal = Watchdog(stage.robot, WatchdogSettings())
        nominal.set_plan(plan)
        said = nominal.check(situation.obstacles)
        print(f"  (nominal timing, without /joint_states, would say: "
              f"{'collision' if said.collision else 'clear'}; the controller runs {execution.start_delay:.1f} s "
              f"late at {execution.speed_scale:.0%} speed)")
    # This situation's predictions go out before its plan (the last situation's person would otherwise still
    # stand there: obstacles never vanish), judged against the finished plan with the robot standing where that
    # plan left it, each taken before the next is sent (rclpy's spin_once runs one callback: a queue of old
    # states would otherwise still be waiting when the plan arrives). Then the robot is placed at this plan's
    # start, that state is taken, and the plan goes out: the plan's approach starts there and no plan is judged
    # against a robot that left it (the watchdog's ERROR "not following the plan").
    session = watchdog.session
    for _ in range(5):
        states = session.joint_states_received + (stage.last_state is not None)
        snapshots = session.snapshots_received + 1
        if stage.last_state is not None:
            stage.last_state.header.stamp = build.to_stamp(node.get_clock().now().nanoseconds)
            stage.joint_states_pub.publish(stage.last_state)
        stage.publish_factor(changed=True)
        stage.obstacles_pub.publish(predictions(node.get_clock().now().nanoseconds))
        deadline = time.monotonic() + 1.0
        while (session.joint_states_received < states or session.snapshots_received < snapshots) and (
                time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.01)
    placed = node.get_clock().now().nanoseconds
    publish_state(placed)  # taken before the plan goes out: the plan, judged on arrival, is judged from there (the
    deadline = time.monotonic() + 1.0  # state, best effort, was seen taken after the reliable plan sent just after it)
    while (session.joint_state is None or session.joint_state.stamp_ns != placed) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)  # nothing judges meanwhile: a state alone does not, no snapshot is sent
    stage.plan_pub.publish(build.plan_to_msg(plan, start))
    deadline = time.monotonic() + 1.0  # taken before the next snapshot goes out (one queued between them would
    while (session.plan_state is None or session.plan_state.start_ns != start) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)  # be judged first, against the finished plan)
    stamp = stamp_text(start)
    end = time.monotonic() + lead + float(plan.times[-1]) + 0.3
    next_prediction = 0.0
    last_line, last_print = None, -math.inf
    seen: dict[str, Any] = {"warned": False, "segments": set(), "first_ttc": None}
    end += late
    next_state = 0.0
    while time.monotonic() < end:
        now = time.monotonic()
        if controller.finished():
            end = min(end, now + 0.3)
        if now >= next_prediction:  # the person's predictor sends a fresh snapshot at 20 Hz
            stage.obstacles_pub.publish(predictions(node.get_clock().now().nanoseconds))
            next_prediction = now + 0.05
        if now >= next_state:  # 100 Hz
            publish_state(node.get_clock().now().nanoseconds)
            next_state = now + 0.01
        executor.spin_once(timeout_sec=0.01)  # always the same timeout: rclpy keeps the ready callbacks of one wait
        stage.note_state()  # across calls only while the arguments stay the same (else the first ready one starves
        if stage.stamp != stamp:  # the rest: the node's joint_states went unread for seconds)
            continue
        t_plan = (node.get_clock().now().nanoseconds - start) * 1e-9
        ttc = "   -  " if math.isinf(stage.ttc) else f"{stage.ttc:5.2f}s"
        sep = " inf " if math.isinf(stage.separation) else f"{stage.separation:+.2f}m"
        line = (LEVELS.get(stage.level, "?"), segments_text(stage.segments))
        if line != last_line or now - last_print >= 0.5:  # on every change, else twice a second
            print(f"  t={t_plan:+5.2f}s  {line[0]}  at-risk segments: {line[1]:<8} time to collision: {ttc}  "
                  f"min separation: {sep}  | {stage.message}", flush=True)
            last_line, last_print = line, now
        if stage.level == wd.WARN:
            seen["warned"] = True
            seen["segments"].update(stage.segments)
            if seen["first_ttc"] is None:
                seen["first_ttc"] = stage.ttc
    seen["controller"] = controller
    return seen


@dataclass
class ExecutedRun:
    """One run of E as executed: plan-clock times, the plan's joint positions the controller published, the factor
    it applied, the advice it heard, and the true clearance to the person (tools/clearance.py)."""

    joint_names: list[str]
    t: np.ndarray
    positions: np.ndarray
    factor: np.ndarray
    advice: list[tuple[float, float]]
    clearance: np.ndarray
    delays_ms: list[tuple[float, float, float]]

    def said(self, situation: Situation, change_time: float) -> tuple[str, bool]:
        """The verdict line's end, and whether the run went as expected: contact as labelled, every advice applied
        within speed_change_time of its arrival (what the node's model of this controller assumes)."""
        least = float(self.clearance.min())
        ok = (least <= 0.0) == situation.expect_contact
        text = f"; executed clearance: least {least:+.3f} m ({'CONTACT' if least <= 0 else 'clear'})"
        # the advice that moved the robot: received after the plan's start (before it the robot waits at its start
        # whatever the factor). The node's model lets it keep its rate speed_change_time after the measurement it
        # judged: the delay from that joint state to the application (unknown counts as too late)
        applied = zip(self.advice, self.delays_ms, strict=True) if self.delays_ms else ()  # followed: one per advice
        moving = np.array([d for (t, _), d in applied if t >= 0.0])
        if len(moving):
            arrival, measured = moving[:, 0].max(), np.nan_to_num(moving[:, 2], nan=np.inf).max()
            in_time = measured <= change_time * 1e3
            ok = ok and bool(in_time)
            text += (f"; the {len(moving)} advice(s) while the plan ran applied at most {arrival:.2f} ms after their "
                     f"arrival, {measured:.1f} ms after the joint state judged (speed_change_time "
                     f"{change_time * 1e3:g} ms: {'within' if in_time else 'EXCEEDED, outside the model'})")
        return text, ok

    def to_json(self) -> dict:
        return {"joint_names": self.joint_names, "t": self.t.tolist(), "positions": self.positions.tolist(),
                "factor": self.factor.tolist(), "advice": [list(a) for a in self.advice],
                "clearance": self.clearance.tolist(), "delays_ms": [list(d) for d in self.delays_ms]}


def executed_run(robot: RobotModel, situation: Situation, controller: Controller) -> ExecutedRun:
    """What the controller did, from its own record, and the executed clearance to the person's true motion."""
    t = np.array([row[0] for row in controller.log])
    coords = np.array([row[2] for row in controller.log])
    return ExecutedRun(list(situation.plan.joint_names), t, coords[:, controller.columns],
                       np.array([row[1] for row in controller.log]), list(controller.advice),
                       executed_clearance(robot, coords, t, situation.obstacles[0]), list(controller.delays_ms))


def speed_advice_picture(runs: dict[str, ExecutedRun], out_dir: str) -> str:
    """E's picture (tools/plot.py) and its runs as executed (E_executed.json beside it: the test's truth input)."""
    from paci_watchdog.tools.plot import plot_speed_advice

    path = os.path.join(out_dir, "E_executed.json")
    try:
        with open(path, "w") as f:
            json.dump({name: run.to_json() for name, run in runs.items()}, f)
    except OSError as exc:
        raise cannot_write(path, exc) from None
    return plot_speed_advice(runs, os.path.join(out_dir, "E_speed_advice.png"))


def writable_folder(path: str) -> None:
    """The pictures' folder, made and written to before the live run: one that cannot be written is named at
    once, not after a minute of situations."""
    folder = os.path.abspath(path)  # '' is the current folder, as the pictures' os.path.join(path, name) is
    try:
        os.makedirs(folder, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise cannot_write(path, exc) from None


def run_demo(out_dir: str = "out/demo", forever: bool = False, pictures: bool = True) -> int:
    """Start the node and the stage in one process (own Context, loopback DDS); play the situations."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    domain = demo_domain(os.environ.get("ROS_DOMAIN_ID", ""))
    if pictures:
        writable_folder(out_dir)
    if not kernels.ready(wait=False):  # the situations are live: a first check that compiles would be seconds late
        print("paci_watchdog demo: loading the compiled check (compiled once per install: up to a minute the first "
              "time) ...", flush=True)
        kernels.ready()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    print(f"paci_watchdog demo: starting the watchdog node (UR5, conservative method) on ROS_DOMAIN_ID={domain}")
    watchdog = wd.PaciWatchdogNode(context=context, parameter_overrides=[
        Parameter("publish_markers", value=False), Parameter("uncertainty_growth_rate", value=0.0)])
    stage = Stage(context, watchdog.robot)
    stage.session = watchdog.session
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(watchdog)
    executor.add_node(stage.node)
    failures = played = 0
    interrupted = False
    situations: list[Situation] = []
    runs: dict[str, ExecutedRun] = {}  # E's runs as the controller executed them (name: with advice, without)
    try:
        deadline = time.monotonic() + 10.0
        while stage.plan_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        situations = paper_situations(watchdog.robot) + crossing_situations(watchdog.robot)
        while True:
            for situation in situations:
                seen = _play(situation, stage, executor, watchdog)
                ok = seen["warned"] == situation.expect_collision
                executed = ""
                if situation.expect_contact is not None and seen.get("controller") is not None:
                    run = runs[situation.name] = executed_run(watchdog.robot, situation, seen["controller"])
                    executed, fine = run.said(situation, ADVICE_PARAMETERS["speed_change_time"])
                    ok = ok and fine
                failures += not ok
                played += 1
                verdict = "collision predicted" if seen["warned"] else "no collision predicted"
                print(f"  -> {verdict} ({'as expected' if ok else 'NOT AS EXPECTED'})"
                      + (f"; segments {segments_text(sorted(seen['segments']))}, first warning "
                         f"{seen['first_ttc']:.2f} s ahead" if seen["warned"] else "") + executed)
            if not forever:
                break
        if pictures:  # after the live part, so drawing never delays the predictor
            from paci_watchdog.tools.plot import plot_judgement

            print()
            for situation in situations:
                if situation.expect_contact is not None:
                    continue  # E: one picture of both runs, below
                path = plot_judgement(watchdog.robot, situation.plan, situation.obstacles, WatchdogSettings(),
                                      os.path.join(out_dir, f"{situation.name}.png"), situation.description)
                print(f"picture: {path}")
            if runs:
                print(f"picture: {speed_advice_picture(runs, out_dir)}")
    except KeyboardInterrupt:
        print("\ninterrupted")
        interrupted = True
    finally:
        executor.shutdown()
        watchdog.destroy_node()
        stage.node.destroy_node()
        rclpy.try_shutdown(context=context)
    if interrupted:  # what was not played was not seen as expected: never "every situation as expected"
        drawing = not forever and 0 < played == len(situations)  # every one played: at the pictures
        print(f"\ndemo interrupted: {played} situation(s) played to the end ({played - failures} as expected, "
              f"{failures} not), {'not all pictures drawn' if drawing else 'the rest not played'}")
        return INTERRUPTED
    print(f"\ndemo finished: {played - failures if not forever else 'all'} situation(s) as expected, "
          f"{failures} not")
    return 0 if failures == 0 else 1


INTERRUPTED = 130  # the exit code of a command stopped by Ctrl-C (as cli.main returns for one)
MAX_DOMAIN_ID = 232  # Fast DDS computes its ports from the domain: beyond this it ends the process without a word


def demo_domain(value: str) -> int:
    """The demo's ROS domain from ROS_DOMAIN_ID: unset or empty (as rcl reads an empty one), a random one in
    100-200, away from a cell's; anything else must be a domain id, else bad input naming it."""
    if not value.strip():
        return random.randint(100, 200)
    try:
        domain = int(value)
    except ValueError:
        domain = -1
    if not 0 <= domain <= MAX_DOMAIN_ID:
        raise InputError(f"ROS_DOMAIN_ID={value!r} is not a ROS domain id (an integer in 0..{MAX_DOMAIN_ID})")
    return domain


def add_parser(sub: argparse._SubParsersAction) -> None:
    demo = sub.add_parser("demo", help="run the watchdog node with a plan publisher and a simulated person")
    demo.add_argument("--out", default="out/demo", help="folder for the pictures (default: %(default)s)")
    demo.add_argument("--forever", action="store_true", help="repeat the situations until Ctrl-C")
    demo.add_argument("--no-pictures", action="store_true", help="skip the pictures")
    demo.set_defaults(func=lambda args: run_demo(args.out, args.forever, not args.no_pictures))
