"""The `paci_watchdog` ROS 2 node: watches every plan against every obstacle update.

Thin on purpose: messages are decoded into records at the edge (`decode`), judged by the session, and all
outputs are built (`build`) and published from one place (`_publish`) so they always agree. Fail safe: whenever the
plan cannot be judged, diagnostics say ERROR and every remaining segment is flagged.
"""

from __future__ import annotations

import copy
import math
import re
import signal
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSPolicyKind,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.signals import SignalHandlerOptions, install_signal_handlers
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Int32MultiArray, String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from paci_watchdog.check import kernels
from paci_watchdog.check.watchdog import segments_text
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.settings import NODE_NAME, PARAMETERS
from paci_watchdog.ros import build
from paci_watchdog.ros import parameters as params
from paci_watchdog.ros.clock_watch import ClockWatch
from paci_watchdog.ros.decode import Edge, ament_package_dirs
from paci_watchdog.ros.graph import PUBLISHER_WATCH_PERIOD, PublisherWatch
from paci_watchdog.session.session import (
    ERROR,
    OK,
    WARN,
    Judgement,
    SessionConfig,
    WatchdogSession,
    initial_robot,
)

# QoS per topic, named for what the topic is.
PLAN_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST)
# Sensor-data style (BEST_EFFORT, VOLATILE) with depth 1: each snapshot replaces all earlier ones, so a
# backlog is useless; under load the node judges the newest prediction, never a queue of stale ones.
OBSTACLES_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE,
                           history=HistoryPolicy.KEEP_LAST)
# Measured joint state: the sensor-data profile (BEST_EFFORT, VOLATILE, depth 5); a BEST_EFFORT reader
# also matches the RELIABLE joint_state_broadcaster. Only the newest state is used.
JOINT_STATES_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                              durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
ROBOT_DESCRIPTION_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED_VERDICT_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
# ~/safe_speed_scale: latched like the verdict, so a switching logic that starts late reads the current advice
SAFE_SPEED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
# speed_scaling (the factor the controller applies): every factor in order, as a broadcaster or relay publishes it
SPEED_SCALING_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                               history=HistoryPolicy.KEEP_LAST)
STREAM_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

__all__ = ["ERROR", "OK", "WARN", "PaciWatchdogNode", "main"]  # levels = DiagnosticStatus OK/WARN/ERROR


class PaciWatchdogNode(Node):
    """Subscribes to plans and obstacle predictions; publishes at-risk segments and diagnostics."""

    def __init__(self, command_line: list[str] | None = None, **kwargs) -> None:
        """command_line: the command line rclpy was started with (its parameters files, and those of rclpy's
        node-local cli_args, are looked through for sections that never reached this node); kwargs: rclpy
        Node's (cli_args among them, as rclpy takes them)."""
        super().__init__(NODE_NAME, **kwargs)
        local = list(kwargs.get("cli_args") or [])
        self._cli_args = ([*command_line] if kwargs.get("use_global_arguments", True) and command_line else [])
        self._cli_args += ["--", *local]  # rcl reads ROS arguments after --ros-args in each list
        values = params.declare_schema_parameters(self)
        config = SessionConfig.from_values(values)
        self.add_on_set_parameters_callback(lambda changes: params.validate_change(self._parameter_values(), changes))
        self.add_post_set_parameters_callback(self._guarded("parameters", self._apply_parameters))
        self.session = WatchdogSession(initial_robot(config, ament_package_dirs()), config)
        self.edge = Edge(self.session)  # every input decoded once into a record, then fed to the session
        self.last_latency_ms = 0.0
        self.last_judgement: Judgement | None = None
        self._warned: dict[str, float] = {}
        self._hardware_id = self.get_fully_qualified_name()  # the diagnostics' hardware_id

        # history, depth, reliability and durability of the inputs can be overridden at start-up, e.g.
        # qos_overrides./plan.subscription.durability:=transient_local to pick up a latched plan
        overrides = QoSOverridingOptions([QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH, QoSPolicyKind.RELIABILITY,
                                          QoSPolicyKind.DURABILITY])
        # No QoS event handlers on the outputs (create_publisher below): each is a waitable the executor re-adds to
        # its wait set on every message; a subscriber requesting an incompatible QoS or type is told on its side.
        self.publishers_by_output = {  # keyed like WatchdogSession.outputs; at-risk segments first
            "at_risk_segments": self.create_publisher(Int32MultiArray, "~/at_risk_segments", LATCHED_VERDICT_QOS),
            "time_to_collision": self.create_publisher(Float64, "~/time_to_collision", STREAM_QOS),
            "min_separation": self.create_publisher(Float64, "~/min_separation", STREAM_QOS),
            "safe_speed_scale": self.create_publisher(Float64, "~/safe_speed_scale", SAFE_SPEED_QOS),
            "diagnostics": self.create_publisher(DiagnosticArray, "/diagnostics", STREAM_QOS),
            "markers": self.create_publisher(MarkerArray, "~/markers", STREAM_QOS),
        }
        # The executor takes the messages ready in one wake in the order of their subscriptions: joint_states,
        # then predictions, then plans, so that a plan arriving with them (at start-up, say) is judged with the
        # robot's state (its approach starts there) and the predictions, not flagged for want of them.
        self._graph = PublisherWatch()  # the inputs, watched for publishers they cannot hear (_watch_publishers)
        self._input(JointState, "joint_states", self._on_joint_states, JOINT_STATES_QOS)
        # Obstacle snapshots arrive at high rates: take the raw CDR bytes and decode them straight into
        # arrays (decode.Edge, through the layout cache), never into per-marker Python objects (bench/ingest.py).
        self._input(MarkerArray, "obstacles", self._on_obstacles, OBSTACLES_QOS, raw=True,
                    qos_overriding_options=overrides)
        self._input(JointTrajectory, "plan", self._on_plan, PLAN_QOS, raw=True,
                    qos_overriding_options=overrides)  # CDR bytes: decoded into arrays
        # after the plan: a factor that came with it judges again at once when it changed (_on_speed_scaling)
        self._input(Float64, "speed_scaling", self._on_speed_scaling, SPEED_SCALING_QOS)
        self._input(String, "robot_description", self._on_robot_description, ROBOT_DESCRIPTION_QOS,
                    latch=False)  # sent once, latched by its publisher: nothing would ever clear a latch
        self._create_path_subscriptions()
        self._start_timer()
        self.clock_watch = ClockWatch(self, self.session, self._guarded, self._evaluate)  # leaps and a stopped clock
        self.create_timer(PUBLISHER_WATCH_PERIOD, self._guarded("publisher watch", self._watch_publishers),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"watching plans for robot '{self.robot.name}' in frame '{self.planning_frame}' "
                               f"with method '{self.config.settings.method}'")
        self._warn_uncovered_links()
        # what ROS drops without a word (a misspelt name or node key, a value set twice): in every /diagnostics
        self.session.ignored_parameters = params.report(self, values, params.params_files(self._cli_args))

    def create_publisher(self, msg_type, topic: str, qos_profile: QoSProfile | int, *,
                         event_callbacks: PublisherEventCallbacks | None = None, **options: Any) -> Publisher:
        """rclpy's Node.create_publisher, without QoS event handlers unless asked for: rclpy's own /parameter_events
        publisher (created by Node.__init__ through this method) came with two, the only ones on an output. Each is
        a waitable that rclpy's executor re-adds to its wait set on every wake; a subscriber requesting an
        incompatible QoS or type is told on its side (docs/performance.md, issue 28)."""
        if event_callbacks is None:
            event_callbacks = PublisherEventCallbacks(use_default_callbacks=False)
        return super().create_publisher(msg_type, topic, qos_profile, event_callbacks=event_callbacks, **options)

    def _warn_uncovered_links(self) -> None:
        if self.robot.links_without_collision:
            self.get_logger().warn(f"links without collision geometry are not checked: "
                                   f"{', '.join(self.robot.links_without_collision)} (the URDF draws them)")

    # ------------------------------------------------------------ parameters
    @property
    def config(self) -> SessionConfig:
        return self.session.config

    def _start_timer(self) -> None:
        self.timer = self.create_timer(1.0 / self.config.check_rate, self._guarded("timer", self._on_timer))

    def _parameter_values(self) -> dict:
        return {name: self.get_parameter(name).value for name in PARAMETERS}

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        parameters = [p for p in parameters if p.name in PARAMETERS]  # QoS overrides are read at start-up only
        if not parameters:
            return
        old_rate = self.config.check_rate
        self.session.set_config(SessionConfig.from_values(self._parameter_values()))
        if self.config.check_rate != old_rate:
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self._start_timer()
        self.get_logger().info("parameters updated: " + ", ".join(f"{p.name}={p.value}" for p in parameters))
        self._evaluate()

    # ----------------------------------------------------------------- robot
    @property
    def robot(self) -> RobotModel:
        return self.session.robot

    @property
    def planning_frame(self) -> str:
        return self.session.planning_frame

    def _guarded(self, name: str, callback):
        """A callback that can never take the node down: a failure fails safe with its reason."""

        def run(*args) -> None:
            try:
                callback(*args)
            except Exception as exc:
                if not self.context.ok():
                    return  # SIGINT/SIGTERM shut the context down mid-callback: a clean exit, not a failure
                reason = f"internal error in the {name} callback: {exc!r}"
                self.session.internal_errors[name] = reason
                self.get_logger().error(reason)
            else:
                if self.session.internal_errors.pop(name, None) is None:
                    return
            try:  # judged again: the fail-safe verdict (at-risk segments first), or the recovery
                self._evaluate()
            except Exception as exc:  # _evaluate records an output it cannot publish; anything else: said, never
                if self.context.ok():  # the node's end
                    self.get_logger().error(f"internal error judging after the {name} callback: {exc!r}")

        return run

    def _on_robot_description(self, msg: String) -> None:
        judge = self.edge.on_robot_description(msg.data, self._now_ns())
        if self.session.robot_error:
            self.get_logger().error(self.session.robot_error)
        else:
            self.get_logger().info(f"robot model replaced from robot_description: '{self.robot.name}', "
                                   f"{len(self.robot.joint_names)} joints, frame '{self.planning_frame}'")
            self._warn_uncovered_links()
        if judge:
            self._evaluate()

    def _on_joint_states(self, msg: JointState) -> None:
        """Stored: judging runs on the timer and on new predictions, not at the joint_states rate; but at once
        when they bring the start state a plan's approach waited for (it stays flagged until judged)."""
        if self.edge.on_joint_states(msg, self._now_ns()):
            self._evaluate()

    def _on_speed_scaling(self, msg: Float64) -> None:
        """The speed scale the controller applies: the checks bound the robot's rate by it (session/advice.py);
        judged at once when it changed."""
        if self.session.applied_speed.take(msg.data, self._now_ns(), self.config):
            self._evaluate()

    def _on_plan(self, msg: bytes | JointTrajectory) -> None:
        """A plan's CDR bytes (decoded without a loop over its points) or a JointTrajectory object."""
        if self.edge.on_plan(msg, self._now_ns()):
            self._evaluate()

    def _on_obstacles(self, msg: bytes | MarkerArray) -> None:
        """A MarkerArray's CDR bytes (or a MarkerArray object: same handling); bad bytes fail safe."""
        judge = self.edge.on_obstacles(msg, self._now_ns())
        if self.session.ignored_marker_types:
            self._warn_throttled("marker_types", f"ignored obstacle markers of types "
                                 f"{sorted(self.session.ignored_marker_types)} (only SPHERE, CUBE and CYLINDER "
                                 "describe obstacles)")
        if judge:
            self._evaluate()

    def _create_path_subscriptions(self) -> None:
        topics = self.config.path_topic_names
        sizes = list(self.config.path_sizes)  # three per topic, positive (SessionConfig refuses anything else)
        for i, topic in enumerate(topics):
            try:  # a name rclpy refuses would stop the node with its traceback: one line, exit 2
                self.resolve_topic_name(topic)
            except Exception as exc:
                raise InputError(f"parameter 'path_topics': '{topic}' is not a valid topic name: "
                                 f"{params.rcl_reason(exc)}") from None
            size = np.array(sizes[3 * i: 3 * i + 3], dtype=float)
            self._input(Path, topic, lambda msg, t=topic, s=size: self._on_path(t, s, msg), OBSTACLES_QOS,
                        name=f"path {topic}")

    def _input(self, msg_type: type, topic: str, callback: Callable, qos: QoSProfile, name: str | None = None,
               latch: bool = True, **options: Any) -> None:
        """Subscribe to an input, guarded, and watch it for publishers it cannot hear: a discovered publisher
        with incompatible QoS or another type is checked at once (_watch_publishers), not a period later.
        latch: an unheard publisher stays an ERROR after it has left (what it sent may still be in use), until
        the topic is heard again; not for a topic whose publisher sends once (robot_description).

        The profile is copied: QoS overrides are applied to the profile passed in, which would otherwise change
        the module's constant for every later node of the process."""
        def unheard(_info: object) -> None:
            self._watch_publishers()

        topic_name = ""  # the resolved name, read once the subscription exists (rclpy asks rcl on every read)

        def heard(msg: Any) -> None:
            self._heard(topic_name)
            callback(msg)

        events = SubscriptionEventCallbacks(incompatible_qos=self._guarded("publisher watch", unheard),
                                            incompatible_type=self._guarded("publisher watch", unheard))
        try:
            subscription = self.create_subscription(msg_type, topic, self._guarded(name or topic, heard),
                                                    copy.copy(qos), event_callbacks=events, **options)
        except Exception as exc:  # rclpy and rcl refuse an override value in several ways (a depth of -1, 5.0)
            overridden = any(n.startswith("qos_overrides.") for n in params.overrides(self))
            if "qos_overriding_options" not in options or not overridden:
                raise
            raise InputError(f"QoS override of '{topic}': {exc}") from None  # cannot start: one line, exit 2
        topic_name = subscription.topic_name
        self._graph.add(subscription, latch)

    def _watch_publishers(self) -> None:
        """Fail safe while any publisher on an input topic cannot reach the watchdog (a BEST_EFFORT planner, another
        message type: its plans never arrive while the robot runs them), and after it is gone until the watchdog
        hears that topic again (graph.PublisherWatch)."""
        unheard = self._graph.look(self, self.session.unheard_publishers)
        if unheard != self.session.unheard_publishers:
            self.session.unheard_publishers = unheard
            self._evaluate()  # the fail-safe verdict logs the reason

    def _heard(self, topic: str) -> None:
        """A message arrived on an input topic: an unheard publisher that has gone from it is superseded."""
        if topic in self.session.unheard_publishers and self._graph.heard(self, topic):
            self.session.unheard_publishers.pop(topic, None)  # the callback judges next

    def _on_path(self, topic: str, size: np.ndarray, msg: Path) -> None:
        if self.edge.on_path(topic, size, msg, self._now_ns()):
            self._evaluate()

    # --------------------------------------------------------------- judging
    def _on_timer(self) -> None:
        """Judge without new input (time to collision counts down, inputs that stopped fail safe); not when
        an input was judged within the last half period (snapshots at a higher rate keep the verdict fresh)."""
        if self.session.timer_due(self._now_ns()):
            self._evaluate()

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _evaluate(self, again: bool = True) -> None:
        """Judge the current plan now and publish everything from this one judgement.

        An output that cannot be built or published is an internal error ("outputs") until a judgement
        publishes every output due: judged again at once (the fail-safe verdict, its at-risk segments
        first) and on every judgement after it, never left as a log line behind a verdict that looks fine."""
        start = time.perf_counter()
        now = self._now_ns()
        judgement = self.session.judge(now)
        self.last_latency_ms = (time.perf_counter() - start) * 1e3
        judgement.extra["last check latency (ms)"] = f"{self.last_latency_ms:.3f}"
        judgement.extra["check"] = kernels.state()
        if judgement.level == ERROR:  # throttled per reason: the same reason with other numbers is one key
            segments = judgement.at_risk_segments
            self._warn_throttled(re.sub(r"[-+\d.]+", "#", judgement.message),
                                 f"{judgement.message}; flagging segments {segments_text(segments)}", error=True)
        try:
            self._publish(judgement, now)
        except Exception as exc:
            self.last_judgement = judgement
            if not self.context.ok():
                return  # shut down mid-publish: the clean exit racing the shutdown
            reason = f"internal error publishing the outputs: {exc!r}"
            if self.session.internal_errors.get("outputs") != reason:
                self.get_logger().error(reason)
            self.session.internal_errors["outputs"] = reason
            if again:
                self._evaluate(again=False)
        else:
            if self.session.internal_errors.pop("outputs", None) is not None and again:
                self._evaluate(again=False)  # every output published again: judged without the error

    # ------------------------------------------------------------- publishing
    def _publish(self, judgement: Judgement, now_ns: int) -> None:
        """The judgement's outputs that are due (WatchdogSession.due_outputs), at-risk segments first: each
        message is built (build.output_bytes, as the bag replay builds it) just before it is published, so the
        verdict leaves before the rest is built."""
        changed = self.last_judgement is None or self.last_judgement.at_risk_segments != judgement.at_risk_segments
        publishers = self.publishers_by_output
        for name in self.session.due_outputs(judgement, now_ns):
            data = build.output_bytes(name, judgement, self.session, now_ns, self._hardware_id)
            self.session.output_sent(name, now_ns)  # counted as sent once built
            publishers[name].publish(data)
        if changed and judgement.level == WARN:
            self.get_logger().warn(judgement.message)
        self.last_judgement = judgement

    def _warn_throttled(self, key: str, message: str, period: float = 2.0, error: bool = False) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) >= period:
            self._warned[key] = now
            # one call site per severity: rclpy refuses a call site whose severity changes
            if error:
                self.get_logger().error(message)
            else:
                self.get_logger().warn(message)


def main(args: list[str] | None = None) -> None:
    """Entry point of `ros2 run paci_watchdog paci_watchdog`."""
    run(spin, args)


def spin(node: Node) -> None:
    """Spin the node until shutdown with rclpy's SingleThreadedExecutor (what rclpy.spin does).

    Not rclpy.experimental.EventsExecutor: in four same-run A/Bs (3-5 runs each) it cost 21-42 % less of the
    node's CPU per obstacle message, but end to end p99 was not 20 % lower (10 people -11 % to +18 %; 5 runs:
    9.04 vs 7.64 ms), the gain issue 28 asks before another executor may be the default
    (bench/results/latency_issue28.json, docs/performance.md); and run under it the process
    test test_short_load_every_plan_judged_newest_prediction_kept_memory_flat (obstacles at ~1 kHz, plans at
    10 Hz) once counted fewer plans received than sent (passed alone; not explained yet)."""
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        executor.spin()
    finally:
        executor.shutdown()


def run(spin: Callable[[PaciWatchdogNode], None], args: list[str] | None = None, warm_up: bool = True) -> None:
    """Start rclpy and the node, spin it, and exit cleanly however the spin ends (benchmarks pass other spins):
    as ros2/demos' nodes, plus one line and exit code 2 for what the node cannot start with.

    SIGINT or SIGTERM never raise here. While the node is built, rclpy's handlers are not in yet: a signal is
    recorded, and the node is destroyed unspun. From the spin on, rclpy's handlers shut the context down (the
    spin ends) and chain to the recorder. A KeyboardInterrupt would land wherever the main thread is: in an
    import the node makes (the robot model, the type description service) Python prints it as "Exception
    ignored" from importlib's module-lock callback, and in rclpy.init it left the context half made."""
    stopped: list[int] = []
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, lambda received, _frame: stopped.append(received))
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)  # a bad command line raises here
    except RuntimeError as exc:  # rcl refuses the arguments (RCLError): a parameters file it cannot open or parse
        rclpy.logging.get_logger(NODE_NAME).fatal(f"cannot start: {params.rcl_reason(exc)}")
        raise SystemExit(2) from None
    node = None
    try:
        if warm_up:
            kernels.start_warm_up()  # load (or compile) the narrow-phase kernel off the first verdict's path
        node = PaciWatchdogNode(command_line=sys.argv if args is None else args)
        install_signal_handlers(SignalHandlerOptions.ALL)
        if not stopped:
            spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except InputError as exc:  # parameters or a robot model it cannot start with: one line, no traceback
        rclpy.logging.get_logger(NODE_NAME).fatal(f"cannot start: {exc}")
        raise SystemExit(2) from None
    except Exception:
        # SIGINT/SIGTERM shut the context down while a callback was publishing or the executor was
        # waiting: that is the clean exit racing the shutdown, not a failure
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()

