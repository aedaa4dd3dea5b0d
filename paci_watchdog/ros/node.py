"""The `paci_watchdog` ROS 2 node: watches every plan against every obstacle update.

Thin on purpose: messages are converted in `conversions`, judged by the core `Watchdog`, and all
outputs are published from one place (`_publish`) so they always agree. Fail safe: whenever the
plan cannot be judged, diagnostics say ERROR and every remaining segment is flagged.
"""

from __future__ import annotations

import copy
import difflib
import math
import os
import re
import sys
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType, JumpThreshold, ROSClock, TimeJump
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSCompatibility,
    QoSPolicyKind,
    QoSProfile,
    ReliabilityPolicy,
    qos_check_compatible,
)
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Int32MultiArray, String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from paci_watchdog.check import kernels
from paci_watchdog.check.watchdog import segments_text
from paci_watchdog.core import yaml_keys
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.settings import NODE_NAME, NONE, PARAMETERS, ParameterSpec
from paci_watchdog.ros import conversions as conv
from paci_watchdog.ros.executor import NodeExecutor
from paci_watchdog.session.session import (
    CLOCK_JUMP_FORWARD_NS,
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
STREAM_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

RCLError = _rclpy.RCLError
# how a latched unheard-publisher reason ends once that publisher has left (what it sent may still run)
GONE = " (gone now, but what it sent may still be in use: until the watchdog hears this topic again)"
PUBLISHER_WATCH_PERIOD = 1.0  # s of steady time between looks at the input topics' publishers

__all__ = ["ERROR", "OK", "WARN", "PaciWatchdogNode", "main"]  # levels = DiagnosticStatus OK/WARN/ERROR


def type_name(msg_type: Any) -> str:
    """A message class's ROS type name as the graph reports it: 'trajectory_msgs/msg/JointTrajectory'."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def rcl_reason(exc: Exception) -> str:
    """rcl's error without the source locations it appends (", at /project/src/parser.c:271")."""
    return re.sub(r",? at [^,]*\.c:\d+", "", str(exc)).strip()


def undeclared_overrides(node: Node) -> list[str]:
    """Parameters given to the node (command line, parameters files) that it does not declare, each with the
    declared name it most resembles: ROS ignores them silently, so "saftey_margin: 0.5" would leave the margin
    at its default without a word. QoS overrides count (a misspelled policy is ignored the same way)."""
    declared = set(node.list_parameters([], 0).names)
    given = getattr(node, "_parameter_overrides", {})  # rclpy keeps no public list of them
    ignored = []
    for name in sorted(set(given) - declared):
        close = difflib.get_close_matches(name, declared, n=1, cutoff=0.75)
        ignored.append(f"{name} (did you mean {close[0]}?)" if close else name)
    return ignored


def params_files(args: list[str]) -> list[str]:
    """The --params-file paths among the ROS arguments of a command line (after --ros-args, until --), in order."""
    files, ros = [], False
    for i, arg in enumerate(args):
        if arg == "--ros-args":
            ros = True
        elif arg == "--":
            ros = False
        elif ros and arg == "--params-file" and i + 1 < len(args):
            files.append(args[i + 1])
    return files


class ParameterEntry(NamedTuple):
    """One parameter value in a parameters file: its section (the node key, as rcl joins it), its name
    (nested keys joined with dots, as rcl joins them: a: {b: 1} is a.b) and the line of its key."""

    section: str
    name: str
    line: int


def parameter_entries(path: str) -> list[ParameterEntry]:
    """Every parameter value a parameters file gives, in order, repeats included (rcl merges a repeated
    section and keeps a parameter's last value); none when the file cannot be read as YAML here (rcl read it:
    the node started, so there is nothing more to tell)."""
    try:
        with open(path, encoding="utf-8") as stream:
            _, keys = yaml_keys.load(stream.read())
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return []
    entries = []
    for key in keys:
        if not key.leaf or "ros__parameters" not in key.path or any(p.startswith("[") for p in key.path):
            continue
        at = key.path.index("ros__parameters")
        if at + 1 < len(key.path):
            section = "/".join(p.strip("/") for p in key.path[:at] if p.strip("/"))
            entries.append(ParameterEntry(section, ".".join(key.path[at + 1:]), key.line))
    return entries


def _typo_distance(a: str, b: str) -> int:
    """Edits (insert, delete, substitute, swap two neighbours) from a to b: optimal string alignment."""
    prev2, prev = None, list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        row = [i]
        for j, cb in enumerate(b, 1):
            d = min(prev[j] + 1, row[j - 1] + 1, prev[j - 1] + (ca != cb))
            if prev2 is not None and i > 1 and j > 1 and ca == b[j - 2] and a[i - 2] == cb:
                d = min(d, prev2[j - 2] + 1)
            row.append(d)
        prev2, prev = prev, row
    return prev[-1]


def _misspelt(key_name: str, name: str) -> bool:
    """A node key that is a typo of the node's name (at most 2 edits, 1 for names up to 6 characters): not
    another node's name that merely resembles it (watchdog_left for watchdog_right, paci_watchdog_viz)."""
    return key_name != name and _typo_distance(key_name, name) <= (1 if len(name) <= 6 else 2)


def read_parameter_files(files: list[str]) -> dict[str, list[ParameterEntry]]:
    """Each parameters file's entries (parameter_entries), read once for every check made of them."""
    return {path: parameter_entries(path) for path in files}


def unapplied_sections(node: Node, files: dict[str, list[ParameterEntry]]) -> list[str]:
    """Sections of the node's parameters files meant for it that never reached it: a misspelt node name
    ("paci_watchdg:", which ROS ignores without a word, leaving every value at its default), or a section
    for this node's name in another namespace setting its parameters when not one parameter reached it (a
    misspelt namespace). rcl decides what reached the node; a section with a wildcard (/**, *), another
    node's (another name: a file shared by several nodes), or another namespace's node of this name while
    this node has its own values (a file for several cells), is not counted."""
    declared = set(node.list_parameters([], 0).names)
    received = set(getattr(node, "_parameter_overrides", {}))  # rclpy keeps no public list of them
    name, fqn = node.get_name(), node.get_fully_qualified_name()
    found = []
    for path, entries in files.items():
        sections: dict[str, set[str]] = {}
        for entry in entries:
            sections.setdefault(entry.section, set()).add(entry.name)
        for key, names in sections.items():
            ours = sorted(names & declared)
            if "*" in key or not ours or received.issuperset(ours):  # every one reached the node (this section,
                continue  # or another): a section sharing one name with /** still lost the rest
            key_name = key.rpartition("/")[2]
            if _misspelt(key_name, name) or (key_name == name and not received):
                lost = [n for n in ours if n not in received]  # what this section alone would have set
                shown = ", ".join(lost[:3]) + (", ..." if len(lost) > 3 else "")
                found.append(f"section '{key}' of {path} ({shown}) is not for node '{fqn}'")
    return found


def section_reaches(section: str, fqn: str) -> bool:
    """Whether rcl gives a parameters-file section (its key as parameter_entries joins it) to the node of this
    fully qualified name: '**' stands for any number of namespace tokens, '*' for one token."""
    pattern = "".join("(/[^/]+)*" if token == "**" else "/[^/]+" if token == "*" else "/" + re.escape(token)
                      for token in section.split("/") if token)
    return re.fullmatch(pattern, fqn) is not None


def repeated_parameters(files: dict[str, list[ParameterEntry]], fqn: str) -> list[str]:
    """Parameters of this node's schema that a file sets more than once in one section that reaches the node
    `fqn`: rcl uses the last value without a word, so the earlier one, perhaps the one meant, is ignored. Another
    node's section (a file shared by several nodes) is that node's to report."""
    found = []
    for path, entries in files.items():
        lines: dict[tuple[str, str], list[int]] = {}
        for entry in entries:
            if entry.name in PARAMETERS and section_reaches(entry.section, fqn):
                lines.setdefault((entry.section, entry.name), []).append(entry.line)
        for (section, name), at in lines.items():
            if len(at) > 1:
                where = ", ".join(map(str, at[:-1])) + f" and {at[-1]}"
                found.append(f"'{name}' is set {len(at)} times in section '{section}' of {path} (lines {where}): "
                             f"ROS uses the last")
    return found


def unheard_publishers(node: Node, subscriptions: list[Subscription]) -> dict[str, str]:
    """Input topic -> why one or more of its publishers cannot reach the subscription: another message type,
    or QoS that rmw says cannot match (a WARNING, policies it cannot tell, is not counted)."""
    unheard: dict[str, str] = {}
    for sub in subscriptions:
        ours = type_name(sub.msg_type)
        reasons = []
        for pub in node.get_publishers_info_by_topic(sub.topic_name):
            who = ("a publisher (its node not discovered yet)" if pub.node_name == "_NODE_NAME_UNKNOWN_" else
                   f"publisher of node '{pub.node_namespace.rstrip('/')}/{pub.node_name}'")
            if pub.topic_type != ours:
                reasons.append(f"{who} sends {pub.topic_type}, the watchdog reads {ours}")
                continue
            compatibility, why = qos_check_compatible(pub.qos_profile, sub.qos_profile)
            if compatibility == QoSCompatibility.ERROR:
                why = "; ".join(part.strip() for part in why.split(";") if part.strip())
                reasons.append(f"{who} has QoS the watchdog's subscription cannot match ({why}; "
                               f"it offers {pub.qos_profile.reliability.name} {pub.qos_profile.durability.name}, "
                               f"the watchdog requests {sub.qos_profile.reliability.name} "
                               f"{sub.qos_profile.durability.name})")
        if reasons:
            unheard[sub.topic_name] = f"'{sub.topic_name}' has publishers the watchdog cannot hear: " + "; ".join(
                reasons)
    return unheard

def _descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """The ROS descriptor of a schema parameter: `ros2 param describe` shows its text, range and read-only."""
    descriptor = ParameterDescriptor(description=spec.text, read_only=spec.read_only)
    if spec.is_list or spec.choices:  # ROS ranges are for scalars: say it in words (validation enforces it)
        descriptor.additional_constraints = spec.range_text
    elif spec.min is not None and spec.max is not None and spec.kind is float:
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(spec.min), to_value=float(spec.max))]
    elif spec.min is not None and spec.max is not None and spec.kind is int:
        descriptor.integer_range = [IntegerRange(from_value=int(spec.min), to_value=int(spec.max), step=1)]
    return descriptor


def _ros_value(value: object) -> object:
    """A schema value as rclpy declares it (lists, not tuples)."""
    return list(value) if isinstance(value, tuple) else value


def declare_schema_parameters(node: Node) -> dict[str, Any]:
    """Declare every schema parameter on a node (its default and descriptor); their values by name.

    A value from the command line or a parameters file that ROS refuses for the declared type or range,
    or leaves without a type (an empty list), is an InputError naming the parameter: the node cannot
    start with it, and says so in one line (run()), not with rclpy's traceback."""
    for name, spec in PARAMETERS.items():
        try:
            node.declare_parameter(name, _ros_value(spec.default), _descriptor(spec))
        except InvalidParameterTypeException as exc:
            integer_for_double = spec.kind is float and "of type 'INTEGER'" in str(exc)
            hint = " (a double needs its decimal point: 1.0, not 1)" if integer_for_double else ""
            raise InputError(f"parameter '{name}': {exc}{hint}") from None
        except InvalidParameterValueException as exc:
            raise InputError(f"parameter '{name}': {exc}") from None
    try:
        return {name: node.get_parameter(name).value for name in PARAMETERS}
    except ParameterUninitializedException as exc:
        raise InputError(f"{exc}: an empty list has no type in ROS, write [{NONE}] for none") from None


def parameters_from_file(path: str, node_name: str = "/" + NODE_NAME, ignored: list[str] | None = None
                         ) -> dict[str, Any]:
    """The values the node starting with `--ros-args --params-file path` under the fully qualified name
    node_name gets: rcl's own parser and matching (namespaces, nested keys, /** and * wildcards, file order),
    the node's own declarations (types, ranges); names it does not declare are ignored, as the node ignores
    them (`ignored`, when given, gets them as undeclared_overrides names them, as the node logs them). For the
    bag replay: a context of its own, nothing subscribed or published, shut down at once."""
    if not os.path.isfile(path):
        raise InputError(f"parameters file {path}: not found")
    namespace, _, name = node_name.rpartition("/")
    context = rclpy.Context()
    try:
        rclpy.init(args=[NODE_NAME, "--ros-args", "--params-file", path], context=context)
    except Exception as exc:  # rcl's parser: malformed YAML, mixed-type lists, keys it cannot match
        raise InputError(f"parameters file {path} is refused by ROS: {rcl_reason(exc)}") from None
    try:
        node = Node(name, namespace=namespace or "/", context=context, enable_rosout=False,
                    start_parameter_services=False)
        try:
            values = declare_schema_parameters(node)
            if ignored is not None:
                ignored.extend(name for name in undeclared_overrides(node)
                               if not name.startswith("qos_overrides."))  # the replay subscribes to nothing
                entries = read_parameter_files([path])
                ignored.extend(unapplied_sections(node, entries))
                ignored.extend(repeated_parameters(entries, node.get_fully_qualified_name()))
            return values
        finally:
            node.destroy_node()
    except InputError as exc:
        raise InputError(f"parameters file {path}: {exc}") from None
    except Exception as exc:  # an invalid node name or namespace
        raise InputError(f"parameters file {path} for node '{node_name}': {exc}") from None
    finally:
        rclpy.try_shutdown(context=context)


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
        values = declare_schema_parameters(self)
        config = SessionConfig.from_values(values)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._guarded("parameters", self._apply_parameters))
        self.session = WatchdogSession(initial_robot(config), config)
        self.last_latency_ms = 0.0
        self.last_judgement: Judgement | None = None
        self._warned: dict[str, float] = {}
        self._hardware_id = self.get_fully_qualified_name()  # the diagnostics' hardware_id

        # history, depth, reliability and durability of the inputs can be overridden at start-up, e.g.
        # qos_overrides./plan.subscription.durability:=transient_local to pick up a latched plan
        overrides = QoSOverridingOptions([QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH, QoSPolicyKind.RELIABILITY,
                                          QoSPolicyKind.DURABILITY])
        # No QoS event handlers on the outputs: each is a waitable the executor re-adds to its wait set on every
        # message (about 4 us each); a subscriber requesting an incompatible QoS or type is told on its side.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self.publishers_by_output = {  # keyed like WatchdogSession.outputs; at-risk segments first
            "at_risk_segments": self.create_publisher(Int32MultiArray, "~/at_risk_segments", LATCHED_VERDICT_QOS,
                                                      event_callbacks=quiet),
            "time_to_collision": self.create_publisher(Float64, "~/time_to_collision", STREAM_QOS,
                                                       event_callbacks=quiet),
            "min_separation": self.create_publisher(Float64, "~/min_separation", STREAM_QOS, event_callbacks=quiet),
            "diagnostics": self.create_publisher(DiagnosticArray, "/diagnostics", STREAM_QOS, event_callbacks=quiet),
            "markers": self.create_publisher(MarkerArray, "~/markers", STREAM_QOS, event_callbacks=quiet),
        }
        # The executor takes the messages ready in one wake in the order of their subscriptions: joint_states,
        # then predictions, then plans, so that a plan arriving with them (at start-up, say) is judged with the
        # robot's state (its approach starts there) and the predictions, not flagged for want of them.
        self._inputs: list[Subscription] = []  # watched for publishers they cannot hear (_watch_publishers)
        self._unheard_now: dict[str, str] = {}  # the last look at the graph (session.unheard_publishers: latched)
        self._latching: set[str] = set()  # input topics whose unheard publishers stay an ERROR after they leave
        self._input(JointState, "joint_states", self._on_joint_states, JOINT_STATES_QOS)
        # Obstacle snapshots arrive at high rates: take the raw CDR bytes and decode them straight into
        # arrays (conversions.read_marker_array_cdr), never into per-marker Python objects (bench/ingest.py).
        self._input(MarkerArray, "obstacles", self._on_obstacles, OBSTACLES_QOS, raw=True,
                    qos_overriding_options=overrides)
        self._input(JointTrajectory, "plan", self._on_plan, PLAN_QOS, raw=True,
                    qos_overriding_options=overrides)  # CDR bytes: decoded into arrays
        self._input(String, "robot_description", self._on_robot_description, ROBOT_DESCRIPTION_QOS,
                    latch=False)  # sent once, latched by its publisher: nothing would ever clear a latch
        self._create_path_subscriptions()
        self._start_timer()
        # a sim clock that leaps ahead would make the nominal schedule run through the leap (backward jumps the
        # session sees itself); one that stops is watched on the steady clock, which it cannot stop
        self._jump_handler = self.get_clock().create_jump_callback(
            JumpThreshold(min_forward=Duration(nanoseconds=CLOCK_JUMP_FORWARD_NS), min_backward=None,
                          on_clock_change=False), post_callback=self._guarded("clock jump", self._on_clock_jump))
        self._ros_time_seen: tuple[int, float] | None = None  # (ROS time, steady time when it last changed)
        self.create_timer(1.0, self._guarded("clock watch", self._watch_clock),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(PUBLISHER_WATCH_PERIOD, self._guarded("publisher watch", self._watch_publishers),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f"watching plans for robot '{self.robot.name}' in frame '{self.planning_frame}' "
                               f"with method '{self.config.settings.method}'")
        self._warn_uncovered_links()
        self._report_parameters(values)

    def _report_parameters(self, values: dict[str, Any]) -> None:
        """Say at start-up which parameters differ from their defaults, and which given ones this node ignores
        (a misspelled name in a parameters file or on the command line: ROS drops it without a word)."""
        changed = [f"{name}={value}" for name, value in values.items() if value != _ros_value(PARAMETERS[name].default)]
        self.get_logger().info("parameters not at their defaults: " + (", ".join(changed) or "none"))
        undeclared = undeclared_overrides(self)
        if undeclared:
            self.get_logger().warn(f"ignored parameters (this node does not declare them): {', '.join(undeclared)}")
        files = read_parameter_files(params_files(self._cli_args))  # each read once for both checks
        unapplied = unapplied_sections(self, files)
        for section in unapplied:
            self.get_logger().warn(f"parameters file section ignored: {section} (ROS gives it to no node of that "
                                   "name; this node keeps its defaults for those parameters)")
        repeated = repeated_parameters(files, self.get_fully_qualified_name())
        for repeat in repeated:
            self.get_logger().warn(f"parameters file sets a parameter more than once: {repeat}")
        if undeclared or unapplied or repeated:  # all in every /diagnostics message
            self.session.ignored_parameters = ", ".join([*undeclared, *unapplied, *repeated])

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

    def _validate_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Refuse a change (with the schema's reason) unless the whole resulting set is valid; use_sim_time is
        read at start-up only (a switch of clocks mid-plan would move every stamp's meaning)."""
        if any(p.name == "use_sim_time" for p in parameters):
            return SetParametersResult(successful=False, reason="use_sim_time is read at start-up only")
        values = self._parameter_values()
        values.update({p.name: p.value for p in parameters if p.name in PARAMETERS})
        try:
            SessionConfig.from_values(values)
        except (InputError, ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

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
        error = self.session.on_robot_description(msg.data, conv.ament_package_dirs())
        if error:
            self.get_logger().error(error)
        else:
            self.get_logger().info(f"robot model replaced from robot_description: '{self.robot.name}', "
                                   f"{len(self.robot.joint_names)} joints, frame '{self.planning_frame}'")
            self._warn_uncovered_links()
        self._evaluate()

    def _on_joint_states(self, msg: JointState) -> None:
        """Stored: judging runs on the timer and on new predictions, not at the joint_states rate; but at once
        when they bring the start state a plan's approach waited for (it stays flagged until judged)."""
        now = self._now_ns()
        self.session.on_joint_states(msg, now)
        if self.session.start_state_arrived(now):
            self._evaluate()

    def _on_plan(self, msg: bytes | JointTrajectory) -> None:
        """A plan's CDR bytes (decoded without a loop over its points) or a JointTrajectory object."""
        self.session.on_plan(msg, self._now_ns())
        self._evaluate()

    def _on_obstacles(self, msg: bytes | MarkerArray) -> None:
        """A MarkerArray's CDR bytes (or a MarkerArray object: same handling); bad bytes fail safe."""
        self.session.on_obstacles(msg, self._now_ns())
        if self.session.ignored_marker_types:
            self._warn_throttled("marker_types", f"ignored obstacle markers of types "
                                 f"{sorted(self.session.ignored_marker_types)} (only SPHERE, CUBE and CYLINDER "
                                 "describe obstacles)")
        self._evaluate()

    def _create_path_subscriptions(self) -> None:
        topics = self.config.path_topic_names
        sizes = list(self.config.path_sizes)  # three per topic, positive (SessionConfig refuses anything else)
        for i, topic in enumerate(topics):
            try:  # a name rclpy refuses would stop the node with its traceback: one line, exit 2
                self.resolve_topic_name(topic)
            except Exception as exc:
                raise InputError(f"parameter 'path_topics': '{topic}' is not a valid topic name: "
                                 f"{rcl_reason(exc)}") from None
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

        def heard(msg: Any) -> None:
            self._heard(subscription.topic_name)
            callback(msg)

        events = SubscriptionEventCallbacks(incompatible_qos=self._guarded("publisher watch", unheard),
                                            incompatible_type=self._guarded("publisher watch", unheard))
        try:
            subscription = self.create_subscription(msg_type, topic, self._guarded(name or topic, heard),
                                                    copy.copy(qos), event_callbacks=events, **options)
        except Exception as exc:  # rclpy and rcl refuse an override value in several ways (a depth of -1, 5.0)
            overridden = any(n.startswith("qos_overrides.") for n in getattr(self, "_parameter_overrides", {}))
            if "qos_overriding_options" not in options or not overridden:
                raise
            raise InputError(f"QoS override of '{topic}': {exc}") from None  # cannot start: one line, exit 2
        self._inputs.append(subscription)
        if latch:
            self._latching.add(subscription.topic_name)

    def _watch_publishers(self) -> None:
        """Fail safe while any publisher on an input topic cannot reach the watchdog, and after it is gone until
        the watchdog hears that topic again.

        A planner whose plan publisher is BEST_EFFORT (the watchdog's plan subscription is RELIABLE), or that
        publishes another message type on the topic, is matched by nothing: its plans never arrive, and the
        watchdog would say "waiting for a plan" while the robot runs them. A planner that sent one plan and left
        (`ros2 topic pub --once`, one publisher per request) leaves that plan running: the ERROR stays until a
        message on the topic arrives from a publisher it hears (a plan that replaces the unseen one); not on
        robot_description, which its publisher sends once, latched, so nothing would ever clear it. Checked on
        the ROS graph every PUBLISHER_WATCH_PERIOD and on the middleware's incompatible QoS or type events."""
        self._unheard_now = unheard_publishers(self, self._inputs)
        latched = dict(self.session.unheard_publishers)
        for topic, reason in self._unheard_now.items():
            latched[topic] = reason
        for topic, reason in list(latched.items()):
            if topic in self._unheard_now or reason.endswith(GONE):
                continue
            if topic in self._latching:
                latched[topic] = reason + GONE
            else:  # robot_description: sent once, latched by its publisher; nothing is heard on it again
                del latched[topic]
        if latched != self.session.unheard_publishers:
            self.session.unheard_publishers = latched
            self._evaluate()  # the fail-safe verdict logs the reason

    def _heard(self, topic: str) -> None:
        """A message arrived on an input topic: an unheard publisher that has gone from it is superseded. Its
        departure is looked up on the graph now (only while that topic is latched), not at the last periodic
        look: a plan sent right after that publisher left is the one the controller runs."""
        if topic not in self.session.unheard_publishers:
            return
        still = unheard_publishers(self, [s for s in self._inputs if s.topic_name == topic])
        self._unheard_now = {**{t: r for t, r in self._unheard_now.items() if t != topic}, **still}
        if topic not in still:
            self.session.unheard_publishers.pop(topic, None)  # the callback judges next

    def _on_path(self, topic: str, size: np.ndarray, msg: Path) -> None:
        self.session.on_path(topic, size, msg, self._now_ns())
        self._evaluate()

    # --------------------------------------------------------------- judging
    def _on_timer(self) -> None:
        """Judge without new input (time to collision counts down, inputs that stopped fail safe); not when
        an input was judged within the last half period (snapshots at a higher rate keep the verdict fresh)."""
        if self.session.timer_due(self._now_ns()):
            self._evaluate()

    def _on_clock_jump(self, jump: TimeJump) -> None:
        self.session.clock_jumped_forward(jump.delta.nanoseconds, self._now_ns())
        self._evaluate()

    def _watch_clock(self) -> None:
        """Under use_sim_time, a /clock that has not advanced for prediction_timeout of wall time (stopped, or
        never started) fails safe: the timer on ROS time would stop with it and leave the last verdict latched."""
        now, steady = self._now_ns(), time.monotonic()
        if self._ros_time_seen is None or self._ros_time_seen[0] != now:
            self._ros_time_seen = (now, steady)
        stalled = steady - self._ros_time_seen[1]
        errors = self.session.internal_errors
        clock = self.get_clock()
        if isinstance(clock, ROSClock) and clock.ros_time_is_active and stalled > self.config.prediction_timeout:
            reason = (f"the ROS clock has not advanced for {stalled:.1f} s of wall time (use_sim_time: is /clock "
                      "published?)")
            first = "clock" not in errors
            errors["clock"] = reason
            if first:
                self.get_logger().error(reason)
            self._evaluate()
        elif errors.pop("clock", None) is not None:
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
        """The judgement's outputs that are due (WatchdogSession.output_builders), at-risk segments first:
        each message is built just before it is published, so the verdict leaves before the rest is built."""
        changed = self.last_judgement is None or self.last_judgement.at_risk_segments != judgement.at_risk_segments
        publishers = self.publishers_by_output
        for name, build in self.session.output_builders(judgement, now_ns, self._hardware_id):
            publishers[name].publish(build())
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
    """Spin the node until shutdown with NodeExecutor (rclpy.spin's SingleThreadedExecutor, leaner per wake).

    PACI_WATCHDOG_EXECUTOR=rclpy spins rclpy's own SingleThreadedExecutor instead (NodeExecutor builds on
    rclpy 7.1's executor internals: the way back if another rclpy release changes them)."""
    if os.environ.get("PACI_WATCHDOG_EXECUTOR", "").strip().lower() == "rclpy":
        node.get_logger().info("PACI_WATCHDOG_EXECUTOR=rclpy: spinning rclpy's SingleThreadedExecutor")
        rclpy.spin(node)
        return
    executor = NodeExecutor(context=node.context)
    executor.add_node(node)
    try:
        executor.spin()
    finally:
        executor.shutdown()


def run(spin: Callable[[PaciWatchdogNode], None], args: list[str] | None = None, warm_up: bool = True) -> None:
    """Start rclpy and the node, spin it, and exit cleanly however the spin ends (benchmarks pass other spins)."""
    try:
        rclpy.init(args=args)  # a bad command line raises here, as rclpy says it
    except KeyboardInterrupt:  # a Ctrl-C before rclpy's own handlers are in: nothing started yet
        rclpy.try_shutdown()
        return
    except RCLError as exc:  # rcl refuses the arguments: a parameters file it cannot open or parse, say
        rclpy.logging.get_logger(NODE_NAME).fatal(f"cannot start: {rcl_reason(exc)}")
        raise SystemExit(2) from None
    node = None
    try:
        if warm_up:
            kernels.start_warm_up()  # load (or compile) the narrow-phase kernel off the first verdict's path
        node = PaciWatchdogNode(command_line=sys.argv if args is None else args)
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

