"""The `paci_watchdog` ROS 2 node: watches every plan against every obstacle update.

Thin on purpose: messages are converted in `conversions`, judged by the core `Watchdog`, and all
outputs are published from one place (`_publish`) so they always agree. Fail safe: whenever the
plan cannot be judged, diagnostics say ERROR and every remaining segment is flagged.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Path
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.qos_overriding_options import QoSOverridingOptions
from std_msgs.msg import Float64, Int32MultiArray, String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from . import conversions as conv
from .errors import InputError
from .model import RobotModel, load_robot
from .obstacles import ObstaclePrediction, make_obstacle
from .plan import Plan
from .watchdog import METHODS, Verdict, Watchdog, WatchdogSettings, all_segments, remaining_segments, segments_text

NODE_NAME = "paci_watchdog"

# QoS per topic, named for what the topic is.
PLAN_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_LAST)
OBSTACLES_QOS = qos_profile_sensor_data  # BEST_EFFORT, depth 5: only the newest prediction matters
ROBOT_DESCRIPTION_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED_VERDICT_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
STREAM_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

OK, WARN, ERROR = (int.from_bytes(level, "little") for level in
                   (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR))

# Parameters that change how the sweep is built: changing one rebuilds the cached sweep.
SWEEP_PARAMETERS = {"method", "resolution", "mesh", "grid", "time_step", "arm_width", "safety_margin",
                    "joint_uncertainty", "interpolation_tolerance", "max_slab_duration", "max_slabs"}


def _float(desc: str, lo: float = 0.0, hi: float = 1e6, read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(description=desc, read_only=read_only,
                               floating_point_range=[FloatingPointRange(from_value=lo, to_value=hi)])


def _int(desc: str, lo: int, hi: int, read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(description=desc, read_only=read_only,
                               integer_range=[IntegerRange(from_value=lo, to_value=hi, step=1)])


def _text(desc: str, read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(description=desc, read_only=read_only)


_D = WatchdogSettings()
PARAMETERS: dict[str, tuple[object, ParameterDescriptor]] = {
    "robot_model": ("ur5", _text("example-robot-data robot used until a robot_description arrives", True)),
    "urdf_path": ("", _text("URDF file to load instead of robot_model (empty: use robot_model)", True)),
    "method": (_D.method, _text(f"collision method: {' or '.join(METHODS)} (conservative never misses)")),
    "resolution": (_D.resolution, _int("paper method: poses along the plan", 2, 10000)),
    "mesh": ([int(v) for v in _D.mesh], _text("paper method: Coons patch mesh [m, n], each >= 2")),
    "grid": (_D.grid, _float("paper method: grid spacing (m)", 1e-4, 10.0)),
    "time_step": (_D.time_step, _float("paper method: time step (s)", 1e-4, 10.0)),
    "arm_width": (_D.arm_width, _float("paper method: arm width (m)", 0.0, 2.0)),
    "safety_margin": (_D.safety_margin, _float("conservative: distance added around the robot (m)", 0.0, 5.0)),
    "joint_uncertainty": (_D.joint_uncertainty, _float("conservative: joint position uncertainty (rad)", 0.0, 1.0)),
    "interpolation_tolerance": (_D.interpolation_tolerance,
                                _float("conservative: bound on motion within one slab (m)", 1e-4, 1.0)),
    "max_slab_duration": (_D.max_slab_duration, _float("conservative: longest slab (s)", 1e-4, 10.0)),
    "max_slabs": (_D.max_slabs, _int("conservative: refuse plans needing more slabs than this", 1, 100_000_000)),
    "uncertainty_growth_rate": (0.05, _float("growth of every obstacle semi-axis per second of prediction (m/s)",
                                             0.0, 10.0)),
    "prediction_timeout": (1.0, _float("predictions older than this fail safe (s)", 1e-3, 3600.0)),
    "max_prediction_lead": (60.0, _float("predictions starting further ahead than this are rejected (s)",
                                         0.0, 86400.0)),
    "planning_frame": ("", _text("frame of plans and obstacles (empty: the URDF's root link)")),
    "use_marker_orientation": (False, _text("take obstacle orientation from the markers (x axis = depth)")),
    "fixed_joint_names": (["__none__"], _text("model joints the plan does not move, with fixed_joint_values")),
    "fixed_joint_values": ([0.0], _text("values of fixed_joint_names (rad or m)")),
    "check_rate": (20.0, _float("re-check rate without new input (Hz): time to collision counts down", 0.1, 1000.0)),
    "publish_markers": (True, _text("publish RViz markers on ~/markers")),
    "markers_period": (0.5, _float("minimum time between marker messages (s)", 0.0, 3600.0)),
    "path_topics": (["__none__"], _text("extra nav_msgs/Path topics, one obstacle each", True)),
    "path_sizes": ([0.0], _text("width, height, depth (m) per path topic, flattened", True)),
}


@dataclass(frozen=True)
class NodeConfig:
    """The node's parameters, frozen: a check always runs against one consistent set."""

    settings: WatchdogSettings
    growth_rate: float
    prediction_timeout: float
    max_prediction_lead: float
    planning_frame: str
    use_marker_orientation: bool
    fixed_joints: dict
    check_rate: float
    publish_markers: bool
    markers_period: float

    @staticmethod
    def from_values(values: dict) -> NodeConfig:
        names = [n for n in values["fixed_joint_names"] if n != "__none__"]
        fixed_values = list(values["fixed_joint_values"])
        if names and len(names) != len(fixed_values):
            raise InputError(f"fixed_joint_names has {len(names)} names but fixed_joint_values has "
                             f"{len(fixed_values)} values")
        mesh = list(values["mesh"])
        if len(mesh) != 2:
            raise InputError(f"mesh must be [m, n], got {mesh}")
        settings = WatchdogSettings(
            method=str(values["method"]), resolution=int(values["resolution"]), mesh=(int(mesh[0]), int(mesh[1])),
            grid=float(values["grid"]), time_step=float(values["time_step"]), arm_width=float(values["arm_width"]),
            safety_margin=float(values["safety_margin"]), joint_uncertainty=float(values["joint_uncertainty"]),
            interpolation_tolerance=float(values["interpolation_tolerance"]),
            max_slab_duration=float(values["max_slab_duration"]), max_slabs=int(values["max_slabs"]))
        fixed = {name: float(value) for name, value in zip(names, fixed_values, strict=False)}
        return NodeConfig(settings, float(values["uncertainty_growth_rate"]), float(values["prediction_timeout"]),
                          float(values["max_prediction_lead"]), str(values["planning_frame"]),
                          bool(values["use_marker_orientation"]), fixed,
                          float(values["check_rate"]), bool(values["publish_markers"]), float(values["markers_period"]))


@dataclass
class PlanState:
    """The current plan as received: judged (plan set) or not (error set)."""

    start_ns: int
    point_count: int
    raw: JointTrajectory | None = None
    frame_error: str | None = None
    plan: Plan | None = None
    error: str | None = None
    received_ns: int = 0


class PaciWatchdogNode(Node):
    """Subscribes to plans and obstacle predictions; publishes at-risk segments and diagnostics."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        for name, (default, descriptor) in PARAMETERS.items():
            self.declare_parameter(name, default, descriptor)
        self.config = NodeConfig.from_values(self._parameter_values())
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.robot: RobotModel = self._initial_robot()
        self.watchdog = Watchdog(self.robot, self.config.settings)
        self.plan_state: PlanState | None = None
        self.snapshot: conv.ObstacleSnapshot | None = None
        self.snapshot_received_ns: int | None = None
        self.snapshot_error: str | None = None
        self.path_obstacles: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.robot_error: str | None = None
        self.last_latency_ms = 0.0
        self.last_judgement: conv.Judgement | None = None
        self._last_markers_ns = 0
        self._warned: dict[str, float] = {}

        overrides = QoSOverridingOptions.with_default_policies()
        self.at_risk_pub = self.create_publisher(Int32MultiArray, "~/at_risk_segments", LATCHED_VERDICT_QOS)
        self.ttc_pub = self.create_publisher(Float64, "~/time_to_collision", STREAM_QOS)
        self.separation_pub = self.create_publisher(Float64, "~/min_separation", STREAM_QOS)
        self.markers_pub = self.create_publisher(MarkerArray, "~/markers", STREAM_QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STREAM_QOS)
        self.create_subscription(JointTrajectory, "plan", self._on_plan, PLAN_QOS, qos_overriding_options=overrides)
        # Obstacle snapshots arrive at high rates: rclpy's conversion of a MarkerArray into Python objects
        # costs about 3x the rosbags CDR reader (bench: 2.8 vs 1.0 ms for 51 markers), so take the raw bytes.
        raw_reader = _fast_marker_reader()
        callback = self._on_obstacles if raw_reader is None else (lambda data: self._on_obstacles(raw_reader(data)))
        self.create_subscription(MarkerArray, "obstacles", callback, OBSTACLES_QOS, raw=raw_reader is not None,
                                 qos_overriding_options=overrides)
        self.create_subscription(String, "robot_description", self._on_robot_description, ROBOT_DESCRIPTION_QOS)
        self._create_path_subscriptions()
        self.timer = self.create_timer(1.0 / self.config.check_rate, self._on_timer)
        self.get_logger().info(f"watching plans for robot '{self.robot.name}' in frame '{self.planning_frame}' "
                               f"with method '{self.config.settings.method}'")

    # ------------------------------------------------------------ parameters
    def _parameter_values(self) -> dict:
        return {name: self.get_parameter(name).value for name in PARAMETERS}

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        values = self._parameter_values()
        values.update({p.name: p.value for p in parameters if p.name in PARAMETERS})
        try:
            NodeConfig.from_values(values)
        except (InputError, ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        parameters = [p for p in parameters if p.name in PARAMETERS]  # QoS overrides are read at start-up only
        if not parameters:
            return
        old = self.config
        self.config = NodeConfig.from_values(self._parameter_values())
        if self.config.check_rate != old.check_rate:
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / self.config.check_rate, self._on_timer)
        if self.config.settings != old.settings or self.config.fixed_joints != old.fixed_joints:
            self.watchdog = Watchdog(self.robot, self.config.settings)
            self._rebuild_plan()
        self.get_logger().info("parameters updated: " + ", ".join(f"{p.name}={p.value}" for p in parameters))
        self._evaluate()

    # ----------------------------------------------------------------- robot
    def _initial_robot(self) -> RobotModel:
        urdf = str(self.get_parameter("urdf_path").value)
        return load_robot(str(self.get_parameter("robot_model").value), urdf or None, conv.ament_package_dirs())

    @property
    def planning_frame(self) -> str:
        return self.config.planning_frame or self.robot.root_frame

    def _on_robot_description(self, msg: String) -> None:
        try:
            robot = load_robot(urdf=msg.data, package_dirs=conv.ament_package_dirs())
        except InputError as exc:
            self.robot_error = f"robot_description rejected: {exc}"
            self.get_logger().error(self.robot_error)
            self._evaluate()
            return
        self.robot, self.robot_error = robot, None
        self.watchdog = Watchdog(self.robot, self.config.settings)
        self.get_logger().info(f"robot model replaced from robot_description: '{robot.name}', "
                               f"{len(robot.joint_names)} joints, frame '{self.planning_frame}'")
        self._rebuild_plan()
        self._evaluate()

    # ------------------------------------------------------------------ plan
    def _on_plan(self, msg: JointTrajectory) -> None:
        now = self._now_ns()
        start = conv.stamp_ns(msg.header.stamp) or now
        # the message is kept to rebuild the sweep on model or parameter changes
        state = PlanState(start_ns=start, point_count=len(msg.points), raw=msg, received_ns=now)
        frame = msg.header.frame_id.lstrip("/")
        if frame and frame != self.planning_frame.lstrip("/"):
            state.frame_error = f"plan is in frame '{msg.header.frame_id}', expected '{self.planning_frame}'"
        self.plan_state = state
        self._rebuild_plan()
        self._evaluate()

    def _rebuild_plan(self) -> None:
        """(Re)build the sweep of the current plan; a failure marks the plan as not judgeable."""
        state = self.plan_state
        if state is None or state.raw is None:
            return
        if state.frame_error:
            state.plan, state.error = None, state.frame_error
            self.watchdog.clear_plan()
            return
        try:
            plan = conv.plan_from_msg(state.raw, self.robot, self.config.fixed_joints)
            self.watchdog.set_plan(plan)
            state.plan, state.error = plan, None
        except InputError as exc:
            state.plan, state.error = None, f"invalid plan: {exc}"
            self.watchdog.clear_plan()

    # ------------------------------------------------------------- obstacles
    def _on_obstacles(self, msg: MarkerArray | None) -> None:
        """A MarkerArray (rclpy's or the rosbags reader's: same field names), or None when unreadable."""
        received = self._now_ns()
        if msg is None:
            self.snapshot, self.snapshot_error = None, "obstacle prediction rejected: message could not be decoded"
            self.snapshot_received_ns = received
            self._evaluate()
            return
        try:
            snapshot = conv.obstacles_from_markers(msg, self.planning_frame, self.config.use_marker_orientation)
        except InputError as exc:
            self.snapshot, self.snapshot_error = None, f"obstacle prediction rejected: {exc}"
            self.snapshot_received_ns = received
            self._evaluate()
            return
        if snapshot.ignored_types:
            self._warn_throttled("marker_types", f"ignored obstacle markers of types {sorted(snapshot.ignored_types)}"
                                 " (only SPHERE, CUBE and CYLINDER describe obstacles)")
        self.snapshot, self.snapshot_error, self.snapshot_received_ns = snapshot, None, received
        self._evaluate()

    def _create_path_subscriptions(self) -> None:
        topics = [t for t in self.get_parameter("path_topics").value if t != "__none__"]
        sizes = list(self.get_parameter("path_sizes").value)
        if not topics:
            return
        if len(sizes) != 3 * len(topics):
            self.get_logger().error(f"path_sizes needs width, height, depth for each of {len(topics)} path topics;"
                                    f" got {len(sizes)} numbers: path obstacles disabled")
            return
        for i, topic in enumerate(topics):
            size = np.array(sizes[3 * i: 3 * i + 3], dtype=float)
            self.create_subscription(Path, topic, lambda msg, t=topic, s=size: self._on_path(t, s, msg),
                                     OBSTACLES_QOS)

    def _on_path(self, topic: str, size: np.ndarray, msg: Path) -> None:
        stamps = np.array([conv.stamp_ns(p.header.stamp) for p in msg.poses], dtype=np.int64)
        positions = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in msg.poses])
        self.path_obstacles[topic] = (stamps, positions.reshape(-1, 3), size)
        self._evaluate()

    # --------------------------------------------------------------- judging
    def _on_timer(self) -> None:
        self._evaluate()

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _obstacles_on_plan_clock(self, plan_start_ns: int, now_ns: int) -> list[ObstaclePrediction]:
        """Anchor the newest predictions on the plan's clock; InputError when they cannot be trusted."""
        if self.snapshot_error:
            raise InputError(self.snapshot_error)
        cfg = self.config
        obstacles: list[ObstaclePrediction] = []
        if self.snapshot is not None:
            age = (now_ns - (self.snapshot_received_ns or now_ns)) * 1e-9
            newest = self.snapshot.newest_ns
            if age > cfg.prediction_timeout:
                raise InputError(f"obstacle predictions are stale: the last arrived {age:.2f} s ago "
                                 f"(prediction_timeout {cfg.prediction_timeout} s)")
            if newest is not None and (now_ns - newest) * 1e-9 > cfg.prediction_timeout:
                raise InputError(f"obstacle predictions are stale: their newest step is {(now_ns - newest) * 1e-9:.2f}"
                                 f" s in the past")
            oldest = self.snapshot.oldest_ns
            if oldest is not None and (oldest - now_ns) * 1e-9 > cfg.max_prediction_lead:
                raise InputError(f"obstacle predictions are future-dated: they start {(oldest - now_ns) * 1e-9:.1f} s"
                                 f" ahead (max_prediction_lead {cfg.max_prediction_lead} s); check the clocks")
            obstacles = self.snapshot.anchored(plan_start_ns, cfg.growth_rate)
        for topic, (stamps, positions, size) in self.path_obstacles.items():
            if len(stamps) == 0:
                continue
            if np.any(stamps <= 0):
                raise InputError(f"path obstacle '{topic}' has poses without stamps")
            obstacles.append(make_obstacle(topic, size[0], size[1], size[2], (stamps - plan_start_ns) * 1e-9,
                                           positions, cfg.growth_rate, 0.0))
        return obstacles

    def _evaluate(self) -> None:
        """Judge the current plan now and publish; never raises (a bug becomes a fail-safe ERROR)."""
        start = time.perf_counter()
        now = self._now_ns()
        try:
            judgement, verdict, obstacles = self._judge(now)
        except Exception as exc:  # noqa: BLE001 - the node must never crash: fail safe and say why
            self.get_logger().error(f"internal error while judging the plan: {exc!r}")
            judgement = self._fail_safe(f"internal error: {exc!r}", now)
            verdict, obstacles = None, []
        self.last_latency_ms = (time.perf_counter() - start) * 1e3
        judgement.values["last check latency (ms)"] = f"{self.last_latency_ms:.3f}"
        self._publish(judgement, verdict, obstacles, now)

    def _fail_safe(self, reason: str, now_ns: int) -> conv.Judgement:
        state = self.plan_state
        if state is None:
            segments: list[int] = []
        elif state.plan is not None:
            segments = remaining_segments(state.plan, (now_ns - state.start_ns) * 1e-9)
        else:
            segments = all_segments(state.point_count)
        self._warn_throttled(reason.split(":")[0], f"cannot judge the plan, flagging {len(segments)} segments: "
                             f"{reason}", error=True)
        return conv.Judgement(ERROR, f"cannot judge: {reason}", segments, 0.0 if segments else math.inf,
                              -math.inf if segments else math.inf, self._base_values(state, segments))

    def _base_values(self, state: PlanState | None, segments: list[int]) -> dict[str, str]:
        return {"plan stamp": f"{state.start_ns * 1e-9:.9f}" if state else "none",
                "at-risk segments": ",".join(map(str, segments)) or "none",
                "method": self.config.settings.method,
                "resolution": str(self.watchdog.resolution),
                "planning frame": self.planning_frame,
                "robot": self.robot.name}

    def _judge(self, now_ns: int) -> tuple[conv.Judgement, Verdict | None, list[ObstaclePrediction]]:
        state = self.plan_state
        if self.robot_error and state is not None:
            return self._fail_safe(self.robot_error, now_ns), None, []
        if state is None:
            values = self._base_values(None, [])
            return conv.Judgement(OK, "waiting for a plan", [], math.inf, math.inf, values), None, []
        if state.error or state.plan is None:
            return self._fail_safe(state.error or "plan not built", now_ns), None, []
        t_now = (now_ns - state.start_ns) * 1e-9
        if t_now > state.plan.times[-1]:
            values = self._base_values(state, [])
            return conv.Judgement(OK, "plan finished", [], math.inf, math.inf, values), None, []
        try:
            obstacles = self._obstacles_on_plan_clock(state.start_ns, now_ns)
            verdict = self.watchdog.check(obstacles, t_from=t_now)
        except InputError as exc:
            return self._fail_safe(str(exc), now_ns), None, []
        segments = verdict.at_risk_segments
        first = verdict.first_collision_time
        ttc = max(first - t_now, 0.0) if first is not None else math.inf
        separation = verdict.min_separation
        separation = math.inf if separation is None else float(separation)
        values = self._base_values(state, segments)
        values.update({"time to first collision (s)": f"{ttc:.3f}", "min separation (m)": f"{separation:.3f}",
                       "closest obstacle": verdict.closest_obstacle or "none", "obstacles": str(len(obstacles))})
        if verdict.collision:
            hit = min((o for o in verdict.obstacles if o.collision), key=lambda o: o.first_collision_time)
            message = f"collision predicted with '{hit.id}' in {ttc:.2f} s on segments {segments_text(segments)}"
            return conv.Judgement(WARN, message, segments, ttc, separation, values), verdict, obstacles
        message = "clear" if obstacles else "clear (no obstacle predictions)"
        return conv.Judgement(OK, message, [], math.inf, separation, values), verdict, obstacles

    # ------------------------------------------------------------- publishing
    def _publish(self, judgement: conv.Judgement, verdict: Verdict | None, obstacles: list[ObstaclePrediction],
                 now_ns: int) -> None:
        stamp = conv.to_stamp(now_ns)
        changed = self.last_judgement is None or self.last_judgement.at_risk_segments != judgement.at_risk_segments
        self.at_risk_pub.publish(conv.at_risk_msg(judgement.at_risk_segments))
        self.ttc_pub.publish(conv.float_msg(judgement.time_to_collision))
        self.separation_pub.publish(conv.float_msg(judgement.min_separation))
        self.diagnostics_pub.publish(conv.diagnostics_msg(judgement, stamp, self.get_fully_qualified_name()))
        if changed and judgement.level == WARN:
            self.get_logger().warn(judgement.message)
        self.last_judgement = judgement
        cfg = self.config
        if cfg.publish_markers and (now_ns - self._last_markers_ns) * 1e-9 >= cfg.markers_period:
            self._last_markers_ns = now_ns
            state = self.plan_state
            duration = float(state.plan.times[-1] - state.plan.times[0]) if state and state.plan else 1.0
            self.markers_pub.publish(conv.markers_msg(verdict, self.watchdog.sweep, obstacles, self.planning_frame,
                                                      stamp, duration))

    def _warn_throttled(self, key: str, message: str, period: float = 2.0, error: bool = False) -> None:
        now = time.monotonic()
        if now - self._warned.get(key, -math.inf) >= period:
            self._warned[key] = now
            (self.get_logger().error if error else self.get_logger().warn)(message)


def _fast_marker_reader():
    """A bytes -> MarkerArray-like reader from rosbags' CDR deserializer, or None without rosbags."""
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        return None
    store = get_typestore(Stores.ROS2_JAZZY)

    def read(data: bytes):
        try:
            return store.deserialize_cdr(data, "visualization_msgs/msg/MarkerArray")
        except Exception:  # noqa: BLE001 - a malformed message fails safe in the callback
            return None

    return read


def main(args: list[str] | None = None) -> None:
    """Entry point of `ros2 run paci_watchdog paci_watchdog`."""
    rclpy.init(args=args)
    node = None
    try:
        node = PaciWatchdogNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()

