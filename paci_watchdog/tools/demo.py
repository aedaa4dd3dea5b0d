"""The demo: the watchdog node on the UR5, a plan publisher and a simulated person, over DDS.

Plays the paper's three situations (collision, crossing at different times, collision after a
curve) and a fourth where the controller runs late (the node follows /joint_states from a
simulated controller), prints every verdict the node publishes as it changes, and writes a
picture of each.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import tempfile
import time
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from paci_watchdog.check import kernels
from paci_watchdog.check.watchdog import Watchdog, WatchdogSettings, segments_text
from paci_watchdog.core.errors import InputError, cannot_write
from paci_watchdog.core.model import RobotModel
from paci_watchdog.ros import build
from paci_watchdog.ros import node as wd
from paci_watchdog.session.records import stamp_text
from paci_watchdog.tools.bag import predicted_from
from paci_watchdog.tools.situations import Situation, paper_situations

LEVELS = {wd.OK: "OK   ", wd.WARN: "WARN ", wd.ERROR: "ERROR"}
# The paper's situations assume the robot runs exactly on schedule; D uses the default timing model
# (a controller as slow as half speed, 0.1 s early or late, followed through /joint_states). Under the
# default, B is flagged too: a half-speed arm could still meet that person.
ON_SCHEDULE = {"min_speed_scale": 1.0, "timing_tolerance": 0.0}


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


def _timing_parameters(watchdog: wd.PaciWatchdogNode, situation: Situation) -> str:
    """The situation's timing model on the node (live parameters); returns a line saying which."""
    values = ON_SCHEDULE if situation.on_schedule else {
        name: wd.PARAMETERS[name].default for name in ON_SCHEDULE}
    watchdog.set_parameters([Parameter(name, value=value) for name, value in values.items()])
    return ", ".join(f"{name} {value}" for name, value in values.items())


def _play(situation: Situation, stage: Stage, executor: SingleThreadedExecutor, watchdog: wd.PaciWatchdogNode,
          lead: float = 1.0) -> dict:
    """Run one situation in real time; print each verdict change; return what was seen."""
    node = stage.node
    start = node.get_clock().now().nanoseconds + int(lead * 1e9)
    plan = situation.plan
    joints = list(plan.joint_names)
    columns = [stage.robot.idx_q[n] for n in joints]

    def publish_state(clock_ns: int) -> None:  # the controller's joint_state_broadcaster
        q = plan.positions_at(situation.execution.plan_time(np.array([(clock_ns - start) * 1e-9]), plan.window))[
            0, columns]
        state = JointState(name=joints, position=[float(v) for v in q])
        state.header.stamp = build.to_stamp(clock_ns)
        stage.joint_states_pub.publish(state)
        stage.last_state = state

    execution = situation.execution
    late = execution.end(plan.window) - plan.window[1]  # how much longer than planned it runs
    t_end = plan.window[1] + late + 1.0

    def predictions(clock_ns: int) -> MarkerArray:  # the person's predictor: from the present on, held to t_end
        return build.obstacles_to_markers(predicted_from(situation.obstacles, (clock_ns - start) * 1e-9, t_end), start)

    timing = _timing_parameters(watchdog, situation)
    # This situation's predictions go out before its plan (the last situation's person would otherwise still
    # stand there: obstacles never vanish), judged against the finished plan with the robot standing where that
    # plan left it, each taken before the next is sent (rclpy's spin_once runs one callback: a queue of old
    # states would otherwise still be waiting when the plan arrives). Then the robot is placed at this plan's
    # start and the plan goes out at once: taken in one wake, joint_states first, so the plan's approach starts
    # there and no plan is judged against a robot that left it (the watchdog's ERROR "not following the plan").
    session = watchdog.session
    for _ in range(5):
        states = session.joint_states_received + (stage.last_state is not None)
        snapshots = session.snapshots_received + 1
        if stage.last_state is not None:
            stage.last_state.header.stamp = build.to_stamp(node.get_clock().now().nanoseconds)
            stage.joint_states_pub.publish(stage.last_state)
        stage.obstacles_pub.publish(predictions(node.get_clock().now().nanoseconds))
        deadline = time.monotonic() + 1.0
        while (session.joint_states_received < states or session.snapshots_received < snapshots) and (
                time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.01)
    publish_state(node.get_clock().now().nanoseconds)
    stage.plan_pub.publish(build.plan_to_msg(plan, start))
    deadline = time.monotonic() + 1.0  # taken before the next snapshot goes out (one queued between them would
    while (session.plan_state is None or session.plan_state.start_ns != start) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)  # be judged first, against the finished plan)
    stamp = stamp_text(start)
    end = time.monotonic() + lead + float(plan.times[-1]) + 0.3
    next_prediction = 0.0
    last_line, last_print = None, -math.inf
    seen: dict[str, Any] = {"warned": False, "segments": set(), "first_ttc": None}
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
    end += late
    next_state = 0.0
    while time.monotonic() < end:
        now = time.monotonic()
        if now >= next_prediction:  # the person's predictor sends a fresh snapshot at 20 Hz
            stage.obstacles_pub.publish(predictions(node.get_clock().now().nanoseconds))
            next_prediction = now + 0.05
        if now >= next_state:  # 100 Hz
            publish_state(node.get_clock().now().nanoseconds)
            next_state = now + 0.01
        executor.spin_once(timeout_sec=0.01)
        if stage.stamp != stamp:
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
    return seen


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
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(watchdog)
    executor.add_node(stage.node)
    failures = played = 0
    interrupted = False
    situations: list[Situation] = []
    try:
        deadline = time.monotonic() + 10.0
        while stage.plan_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        situations = paper_situations(watchdog.robot)
        while True:
            for situation in situations:
                seen = _play(situation, stage, executor, watchdog)
                ok = seen["warned"] == situation.expect_collision
                failures += not ok
                played += 1
                verdict = "collision predicted" if seen["warned"] else "no collision predicted"
                print(f"  -> {verdict} ({'as expected' if ok else 'NOT AS EXPECTED'})"
                      + (f"; segments {segments_text(sorted(seen['segments']))}, first warning "
                         f"{seen['first_ttc']:.2f} s ahead" if seen["warned"] else ""))
            if not forever:
                break
        if pictures:  # after the live part, so drawing never delays the predictor
            from paci_watchdog.tools.plot import plot_judgement

            print()
            for situation in situations:
                path = plot_judgement(watchdog.robot, situation.plan, situation.obstacles, WatchdogSettings(),
                                      os.path.join(out_dir, f"{situation.name}.png"), situation.description)
                print(f"picture: {path}")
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
