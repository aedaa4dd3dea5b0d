"""The watchdog's decisions over time, shared by the live node and the offline bag replay.

It holds the current plan, the newest obstacle snapshot and the robot model, and turns them into
one Judgement at any instant: what to publish, or why the plan cannot be judged (fail safe).
It takes message-like objects (rclpy's or rosbags' message classes: same field names) and
nanosecond clocks, and never touches a ROS graph, so a bag replays exactly as the node runs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from paci_watchdog.check.watchdog import Verdict, Watchdog, all_segments, segments_text
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel, load_robot
from paci_watchdog.core.obstacles import ObstaclePrediction, make_obstacle
from paci_watchdog.core.plan import APPROACH, Plan
from paci_watchdog.core.progress import Progress, ProgressTracker
from paci_watchdog.core.settings import SessionConfig  # the schema: session and node settings, declared in settings.py
from paci_watchdog.core.timing import Timing
from paci_watchdog.ros import conversions as conv
from paci_watchdog.ros.markers import markers_cdr

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels
CLOCK_JUMP_TOLERANCE_NS = 500_000_000  # backward steps smaller than this are jitter, not a jump
# A sim clock step longer than this and than prediction_timeout is a jump: a step the predictions could not
# outlive (a fast, coarse /clock, a bag played at 40x with 1 s steps, is not one as long as they can)
CLOCK_JUMP_FORWARD_NS = 1_000_000_000
OTHER_CLOCK_S = 86_400.0  # a plan that "ended" over a day before it arrived is stamped on another clock
START_STATE_TOLERANCE = 1e-3  # rad or m: a start state that moved less than this keeps the sweep
DIAGNOSTICS_PERIOD = 1.0  # s between /diagnostics messages while the verdict stays the same (diagnostic_updater's)
# a plan whose bytes do not even say how many points it has: segments -1 (the approach) to this - 1 are flagged,
# so that at_risk_segments is never the empty list ("clear") for a plan the robot may be running
UNREADABLE_PLAN_SEGMENTS = 1000
MAX_UNJUDGED_PLANS = 8  # plans the fail-safe keeps flagged besides the newest while none of them is judged
_NUMBERS = re.compile(r"[-+\d.]+")  # a reason's numbers: the same reason with other numbers is no change


def _same_plan(a: Plan | None, b: Plan) -> bool:
    """Are two plans the same, bit for bit (so the same sweep)?"""
    if a is None:
        return False
    for f in fields(Plan):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) and isinstance(y, np.ndarray):
            if x.shape != y.shape or x.dtype != y.dtype or x.tobytes() != y.tobytes():
                return False
        elif isinstance(x, np.ndarray) or isinstance(y, np.ndarray) or x != y:
            return False
    return True


def _period_over(last_ns: int | None, now_ns: int, period: float) -> bool:
    """Is a periodic output due: never sent, period passed, or the clock went back (sim time restarted)?"""
    return last_ns is None or now_ns < last_ns or (now_ns - last_ns) * 1e-9 >= period


@dataclass
class PlanState:
    """The current plan as received: judged (plan set) or not (error set)."""

    start_ns: int
    point_count: int
    raw: conv.PlanMessage | None = None  # the message, kept to rebuild the sweep on model or parameter changes
    undecoded: bool = False  # its bytes could not be decoded: point_count is what they announce, the rest unknown
    frame_error: str | None = None
    plan: Plan | None = None
    error: str | None = None
    initial_positions: np.ndarray | None = None  # measured start state (plan joint order) the sweep was built from
    # model joints the plan does not name, as joint_states had them when it arrived (a controller that takes
    # partial goals holds them there); None: no joint_states then
    held_joints: dict[str, float] | None = None
    tracker: ProgressTracker | None = None
    start_state_judged: bool = False  # judged once on the joint_states that brought its missing start state
    approach: bool | None = None  # its first point may lie ahead of the robot (None: from raw or undecoded)
    # the plans the robot may be running instead of this one while it is not judged, newest first: a controller
    # that refuses a plan (joint_trajectory_controller: empty, unknown joints, times not increasing) keeps
    # running the one it has, and one the watchdog could not judge (another frame, say) it may have taken; the
    # fail-safe flags what remains of each too (empty: this plan is judged, or none came before it)
    previous: tuple[PlanState, ...] = ()

    def plan_time(self, now_ns: int) -> float:
        """now on this plan's clock (s from header.stamp)."""
        return (now_ns - self.start_ns) * 1e-9


@dataclass(frozen=True)
class JointStateSample:
    """The newest measured joint state: names and positions as received, measurement and receipt times."""

    names: tuple[str, ...]
    positions: np.ndarray
    stamp_ns: int
    received_ns: int

    def for_joints(self, joint_names: tuple[str, ...]) -> np.ndarray:
        """Positions in the given joint order; InputError naming the joints it lacks."""
        index = {n: i for i, n in enumerate(self.names)}
        missing = [n for n in joint_names if n not in index]
        if missing:
            raise InputError(f"joint_states lack the plan's joints {missing}")
        return self.positions[[index[n] for n in joint_names]]


@dataclass(eq=False)
class PathPrediction:
    """The newest nav_msgs/Path of one topic: checked on receipt, its age checked at every judgement."""

    topic: str
    received_ns: int
    size: np.ndarray  # (3,) width, height, depth
    stamps_ns: np.ndarray  # (S,) strictly increasing, > 0
    positions: np.ndarray  # (S, 3)
    error: str | None = None  # why it cannot be used: the watchdog fails safe while it is the newest


Values = dict[str, str]


class Judgement:
    """What is published for one check, computed once so every output agrees.

    Its diagnostics key-values are described when first read (`values`), not before the verdict leaves: the
    node publishes the at-risk segments first and /diagnostics is due at most once a second while nothing
    changes. What they show is taken when judged (WatchdogSession._values); `extra` holds what the node adds."""

    def __init__(self, level: int, message: str, at_risk_segments: list[int], time_to_collision: float,
                 min_separation: float, values: Values | Callable[[], Values], verdict: Verdict | None = None,
                 obstacles: list[ObstaclePrediction] | None = None) -> None:
        self.level, self.message, self.at_risk_segments = level, message, at_risk_segments
        self.time_to_collision, self.min_separation = time_to_collision, min_separation
        self.verdict, self.obstacles = verdict, [] if obstacles is None else obstacles
        self.extra: Values = {}
        self._describe: Callable[[], Values] | None = None if isinstance(values, dict) else values
        self._values: Values | None = values if isinstance(values, dict) else None

    @property
    def values(self) -> Values:
        """The diagnostics key-values, with the node's `extra` (described once, on first read)."""
        if self._values is None:
            assert self._describe is not None
            self._values = self._describe()
        if self.extra:
            self._values.update(self.extra)
            self.extra = {}
        return self._values

    def __repr__(self) -> str:
        return (f"Judgement(level={self.level}, message={self.message!r}, at_risk_segments={self.at_risk_segments}, "
                f"time_to_collision={self.time_to_collision}, min_separation={self.min_separation})")


class _Facts(NamedTuple):
    """What a judgement's diagnostics show that may change before they are described (WatchdogSession._values)."""

    plans: int
    predictions: int
    joint_states: int
    resolution: int
    robot: RobotModel
    frame: str
    ignored_plan: str | None
    ignored_parameters: str | None
    ignored_marker_types: set[int]
    config: SessionConfig
    held_joints: dict[str, float] | None


def initial_robot(config: SessionConfig) -> RobotModel:
    """The model a session starts with, until a robot_description replaces it: urdf_path, else robot_model."""
    return load_robot(config.robot_model, config.urdf_path or None, conv.ament_package_dirs())


class WatchdogSession:
    """Plan, predictions and model in; a Judgement at any instant out."""

    def __init__(self, robot: RobotModel, config: SessionConfig | None = None) -> None:
        self.robot = robot
        self.config = config or SessionConfig()
        self.watchdog = Watchdog(robot, self.config.settings)
        self.plan_state: PlanState | None = None
        self.snapshot: conv.ObstacleSnapshot | None = None
        self.snapshot_received_ns: int | None = None
        self.snapshot_error: str | None = None
        self.path_obstacles: dict[str, PathPrediction] = {}
        self.robot_error: str | None = None
        self.ignored_marker_types: set[int] = set()
        self.ignored_plan: str | None = None  # why the newest plan was ignored, as the controller ignores it
        self.latest_now_ns: int | None = None
        self.clock_error: str | None = None
        self.plans_received = 0
        self.snapshots_received = 0
        self.paths_received = 0
        self.joint_state: JointStateSample | None = None
        self.joint_states_received = 0
        self.joint_state_error: str | None = None
        self.internal_errors: dict[str, str] = {}  # callback name -> why it failed (cleared when it next works)
        # input topic -> why a publisher on it cannot reach the watchdog (incompatible QoS or type): its plans or
        # predictions would never arrive, and the watchdog would judge without them
        self.unheard_publishers: dict[str, str] = {}
        self.ignored_parameters: str | None = None  # given to the node but not declared by it (typos), said
        self._last_markers_ns: int | None = None
        self._last_diagnostics_ns: int | None = None
        self._diagnostics_key: tuple | None = None  # what the last /diagnostics said, numbers aside
        self._anchored: tuple[tuple, list[ObstaclePrediction]] | None = None  # reused by timer re-checks
        self._predictions_version = 0  # bumped whenever snapshot or path obstacles change
        self.last_judged_ns: int | None = None  # when judge() last ran: the timer skips a tick right after it
        self._marker_reader = conv.MarkerArrayReader()

    @property
    def planning_frame(self) -> str:
        return self.config.planning_frame or self.robot.root_frame

    # ----------------------------------------------------------------- input
    def set_config(self, config: SessionConfig) -> None:
        """Switch to a new set of settings; the sweep is rebuilt only if a rebuilds-sweep parameter changed."""
        old_frame = self.planning_frame
        old, self.config = self.config, config
        if self.planning_frame != old_frame:
            self._frame_changed(old_frame)
        if config.sweep_key() != old.sweep_key():
            self.watchdog = Watchdog(self.robot, config.settings)
            self._rebuild_plan()

    def _frame_changed(self, old_frame: str) -> None:
        """The planning frame changed: the stored plan's frame is checked again, and predictions that
        were validated against the old frame are dropped (fail safe until new ones arrive)."""
        state = self.plan_state
        if state is not None and state.raw is not None:
            state.frame_error = self._plan_frame_error(state.raw)
            self._rebuild_plan()
        if self.snapshot is not None or self.path_obstacles:
            reason = (f"the planning frame changed from '{old_frame}' to '{self.planning_frame}': "
                      "predictions in the old frame were dropped; waiting for new ones")
            self.snapshot, self.snapshot_received_ns = None, None
            self.snapshot_error = reason
            self._drop_paths(reason)
            self._predictions_version += 1

    def _drop_paths(self, reason: str) -> None:
        """Path predictions that can no longer be used fail safe per topic until that topic publishes again
        (forgetting them would make their obstacles vanish)."""
        for topic, path in self.path_obstacles.items():
            self.path_obstacles[topic] = PathPrediction(topic, path.received_ns, path.size, np.empty(0, dtype=np.int64),
                                                        np.empty((0, 3)), f"path '{topic}': {reason}")

    @staticmethod
    def _ended_by(record: conv.PlanMessage, now_ns: int) -> float:
        """How long before now_ns a plan with a non-zero stamp ended (s; <= 0: it has not, or stamp 0)."""
        if not record.stamp_ns or not record.point_count or not np.isfinite(record.times[-1]):
            return 0.0  # stamp 0: from receipt; a plan without points fails on its own
        return (now_ns - record.stamp_ns) * 1e-9 - float(record.times[-1])

    @staticmethod
    def _ended_on_arrival(record: conv.PlanMessage, now_ns: int) -> str | None:
        """Why the Jazzy joint_trajectory_controller ignores this plan (it keeps what it runs): a non-zero
        stamp whose plan ends before now; None when it takes it."""
        ended = WatchdogSession._ended_by(record, now_ns)
        if ended <= 0.0:
            return None
        return (f"a plan stamped {conv.stamp_text(record.stamp_ns)} ended {ended:.2f} s before it arrived: a "
                "joint_trajectory_controller on this clock ignores it and keeps its plan, and so does the watchdog "
                "(one on another clock would run it: check the clocks, use_sim_time)")

    def _plan_frame_error(self, record: conv.PlanMessage) -> str | None:
        frame = record.frame_id.lstrip("/")
        if frame and frame != self.planning_frame.lstrip("/"):
            return f"plan is in frame '{record.frame_id}', expected '{self.planning_frame}'"
        return None

    def on_robot_description(self, urdf_xml: str, package_dirs: list[str]) -> str | None:
        """Replace the model; returns the error (and keeps failing safe) when the URDF is unusable. The message
        carries the URDF's XML itself: anything else (empty, a file name) is refused, never opened as a path."""
        try:
            if not urdf_xml.lstrip().startswith("<"):
                shown = repr(urdf_xml[:40]) + ("..." if len(urdf_xml) > 40 else "")
                raise InputError(f"it is not URDF XML: {'empty' if not urdf_xml.strip() else shown}")
            robot = load_robot(urdf=urdf_xml, package_dirs=package_dirs)
        except InputError as exc:
            self.robot_error = f"robot_description rejected: {exc}"
            return self.robot_error
        old_frame = self.planning_frame
        self.robot, self.robot_error = robot, None
        self.watchdog = Watchdog(robot, self.config.settings)
        if self.planning_frame != old_frame:
            self._frame_changed(old_frame)
        self._rebuild_plan()
        return None

    def observe_clock(self, now_ns: int) -> None:
        """Notice the clock going backwards (sim time restarted, a bag looping): everything stamped
        before the jump is discarded, and the watchdog fails safe until a new plan and predictions arrive."""
        if self.latest_now_ns is not None and now_ns < self.latest_now_ns - CLOCK_JUMP_TOLERANCE_NS:
            self._new_timeline(f"the clock jumped back by {(self.latest_now_ns - now_ns) * 1e-9:.2f} s", now_ns)
        else:
            self.latest_now_ns = now_ns if self.latest_now_ns is None else max(now_ns, self.latest_now_ns)

    def clock_jumped_forward(self, jump_ns: int, now_ns: int) -> None:
        """The clock leapt ahead (a sim clock starting or skipping, a bag played from later): the nominal
        schedule would count the plan as run through the leap and the predictions as current. Told by the
        node's clock (a jump handler); handled as a backward jump is. A step no longer than
        prediction_timeout (and CLOCK_JUMP_FORWARD_NS) is a coarse clock's tick, not a jump."""
        if jump_ns <= max(CLOCK_JUMP_FORWARD_NS, self.config.prediction_timeout * 1e9):
            return
        if self.plan_state is None and self.snapshot is None and not self.path_obstacles:
            self.latest_now_ns = now_ns  # nothing stamped yet (the sim clock starting): no timeline to leave
            return
        self._new_timeline(f"the clock jumped forward by {jump_ns * 1e-9:.2f} s", now_ns)

    def _new_timeline(self, what: str, now_ns: int) -> None:
        """Everything stamped on the old timeline is discarded: fail safe until new plans and predictions."""
        self.clock_error = f"{what}: plan and predictions from before the jump were discarded; waiting for new ones"
        if self.snapshot is not None or self.snapshot_error is not None:  # as paths: until /obstacles sends
            self.snapshot_error = self.clock_error  # again (a new path must not make these obstacles vanish)
        self.snapshot, self.snapshot_received_ns = None, None
        self._drop_paths(self.clock_error)
        self._predictions_version += 1
        old = self.plan_state
        if old is not None:  # not judged again, but what it may still move through is flagged
            self.plan_state = PlanState(start_ns=old.start_ns, point_count=old.point_count, error=self.clock_error,
                                        undecoded=old.undecoded, approach=self._may_approach(old),
                                        previous=self._running(old))
            self.watchdog.clear_plan()
        self.latest_now_ns = now_ns  # re-anchored on the new timeline

    def on_plan(self, msg: conv.PlanInput, now_ns: int) -> None:
        """A JointTrajectory (a message object, its CDR bytes or a PlanMessage): header.stamp is the plan's
        start (zero: on receipt); replaces the old plan. Bytes that cannot be decoded replace it too, with a
        plan that cannot be judged (fail safe: every segment flagged)."""
        self.observe_clock(now_ns)
        self.plans_received += 1
        self.ignored_plan = None
        running = self._running(self.plan_state)
        try:
            record = conv.plan_message(msg)
        except InputError as exc:  # bytes that cannot be decoded: flag the segments the message says it has
            self.plan_state = PlanState(start_ns=now_ns, point_count=getattr(exc, "point_count", 0),
                                        undecoded=True, error=f"invalid plan: {exc}", previous=running)
            self.watchdog.clear_plan()
            return
        self.ignored_plan = self._ended_on_arrival(record, now_ns)
        ended = self._ended_by(record, now_ns)
        if ended > OTHER_CLOCK_S:  # not a late (or latched) plan: another clock, which a controller may share
            self.ignored_plan = None
            self.plan_state = PlanState(start_ns=record.stamp_ns, point_count=record.point_count, raw=record,
                                        error=f"a plan stamped {conv.stamp_text(record.stamp_ns)} ended {ended:.0f} s "
                                        f"before it arrived (more than a day): the planner is on another clock; "
                                        "check the clocks, use_sim_time", previous=running)
            self.watchdog.clear_plan()
            return
        if self.ignored_plan is not None:
            return  # as the controller does: the plan it runs (or none) stays the one judged
        state = PlanState(start_ns=record.stamp_ns or now_ns, point_count=record.point_count, raw=record,
                          frame_error=self._plan_frame_error(record), previous=running)
        self.plan_state = state
        sample = self._fresh_joint_state(now_ns)
        if sample is not None and record.joint_names:
            with contextlib.suppress(InputError):  # the judgement says which joints are missing
                state.initial_positions = sample.for_joints(record.joint_names)
        if sample is not None:
            state.held_joints = self._held_joints(record, sample)
        self._rebuild_plan()

    @staticmethod
    def _running(state: PlanState | None) -> tuple[PlanState, ...]:
        """The plans the robot may be running while `state` is the newest, newest first: state itself when it
        was judged; else state (the controller may have taken it) and those it may have kept instead (at most
        MAX_UNJUDGED_PLANS: a longer run of plans the watchdog cannot judge keeps the newest of them)."""
        if state is None:
            return ()
        may_run = (state,) if state.plan is not None else (state, *state.previous)[:MAX_UNJUDGED_PLANS]
        return tuple(dataclasses.replace(p, previous=()) for p in may_run)  # flat: no chain of older states kept

    def _unnamed_joints(self, record: conv.PlanMessage, robot: RobotModel | None = None) -> list[str]:
        """Model joints the plan does not name (mimic followers excluded: they follow their leader)."""
        named, robot = set(record.joint_names), robot or self.robot
        return [n for n in robot.joint_names if n not in named and n not in robot.mimic]

    def _held_joints(self, record: conv.PlanMessage, sample: JointStateSample) -> dict[str, float]:
        measured = dict(zip(sample.names, sample.positions.tolist(), strict=True))
        return {n: measured[n] for n in self._unnamed_joints(record) if n in measured}

    def _seed_held_joints(self, state: PlanState, now_ns: int) -> None:
        """A plan that arrived before any joint_states: its unnamed joints from the first fresh sample."""
        if state.held_joints is not None or state.raw is None:
            return
        sample = self._fresh_joint_state(now_ns)
        if sample is None:
            return
        state.held_joints = self._held_joints(state.raw, sample)
        if state.held_joints:
            self._rebuild_plan()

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
            # joints the plan does not name: as measured when it arrived, else fixed_joints, else neutral (a
            # mimic follower follows its leader: no fixed value of its own once the leader is measured)
            held = state.held_joints or {}
            fixed = {**{n: v for n, v in self.config.fixed_joints.items()
                        if not (n in self.robot.mimic and self.robot.mimic[n].leader in held)}, **held}
            plan = conv.plan_from_msg(state.raw, self.robot, fixed, state.initial_positions)
            judged_before, tracker = state.plan, state.tracker
            current = self.watchdog.plan
            if current is not None and _same_plan(current, plan):
                plan = current  # the plan re-sent as it was (by a planner's latch, say): its sweep stands
            else:
                self.watchdog.set_plan(plan)
            state.plan, state.error, state.previous = plan, None, ()  # judged: the controller takes it too
            coordinates = np.array([self.robot.idx_q[n] for n in plan.joint_names])
            if tracker is None or not (_same_plan(judged_before, plan)
                                       and np.array_equal(tracker.coordinates, coordinates)):
                tracker = ProgressTracker(plan, coordinates)  # else the same motion: its measured progress stands
            state.tracker = tracker
        except Exception as exc:  # bad input, or MemoryError for a sweep too large, say: not judgeable, said so
            reason = (f"invalid plan: {exc}" if isinstance(exc, InputError)
                      else f"the plan's sweep could not be built: {exc!r}")
            state.plan, state.error, state.tracker = None, reason, None
            self.watchdog.clear_plan()

    def _fresh_joint_state(self, now_ns: int) -> JointStateSample | None:
        sample = self.joint_state
        if sample is None or (now_ns - sample.received_ns) * 1e-9 > self.config.joint_states_timeout:
            return None
        return sample

    def _measured_start_state(self, state: PlanState, now_ns: int) -> np.ndarray | None:
        """The newest measured state of the plan's joints while its approach can still start from it (the
        plan has not started), else None."""
        sample = self._fresh_joint_state(now_ns)
        if sample is None or state.raw is None or not state.raw.joint_names or not self._may_approach(state):
            return None
        if state.plan_time(now_ns) >= 0.0:
            return None  # the approach has started (or its start state is unknown): never re-invented from later states
        try:
            return sample.for_joints(state.raw.joint_names)
        except InputError:
            return None  # reported by the judgement: the plan's joints are not all measured

    def _seed_start_state(self, state: PlanState, now_ns: int) -> None:
        """The approach starts from the measured state: the newest one when the plan arrives, and it
        follows the robot until the plan starts (rebuilding the sweep when the robot moved)."""
        measured = self._measured_start_state(state, now_ns)
        if measured is None:
            return
        if state.initial_positions is not None and (
                np.abs(measured - state.initial_positions).max() <= START_STATE_TOLERANCE):
            return
        state.initial_positions = measured
        self._rebuild_plan()

    def on_joint_states(self, msg, now_ns: int) -> None:
        """A sensor_msgs/JointState: the robot's measured state (other joints are ignored)."""
        self.observe_clock(now_ns)
        self.joint_states_received += 1
        try:
            names, positions = conv.joint_state_arrays(msg)
        except InputError as exc:
            self.joint_state_error = f"joint_states rejected: {exc}"
            return
        self.joint_state_error = None
        self.joint_state = JointStateSample(names, positions, conv.stamp_ns(msg.header.stamp) or now_ns, now_ns)

    def start_state_arrived(self, now_ns: int) -> bool:
        """Did the newest joint_states bring the start state that the current plan's approach waited for (the
        plan arrived before any joint_states)? True once per plan: the node judges at once then, so that the
        approach's fail-safe flag lasts until the robot's state arrives, not until the next snapshot."""
        state = self.plan_state
        if (state is None or state.start_state_judged or state.initial_positions is not None
                or self._measured_start_state(state, now_ns) is None):
            return False
        state.start_state_judged = True
        return True

    def on_obstacles(self, msg, now_ns: int) -> None:
        """A MarkerArray snapshot: replaces all predictions.

        msg: a MarkerArray object, its serialized CDR bytes (the node's and the bag's raw path, decoded
        into arrays without per-field Python work), or None when it could not be decoded."""
        self.observe_clock(now_ns)
        self._predictions_version += 1
        self.snapshots_received += 1
        self.snapshot_received_ns = now_ns
        if msg is None:
            self.snapshot, self.snapshot_error = None, "obstacle prediction rejected: message could not be decoded"
            return
        try:
            if isinstance(msg, (bytes, bytearray, memoryview)):  # a message laid out as the last is read faster
                snapshot = self._marker_reader.read(msg, self.planning_frame, self.config.use_marker_orientation)
            else:
                snapshot = conv.obstacles_from_markers(msg, self.planning_frame, self.config.use_marker_orientation)
        except InputError as exc:
            self.snapshot, self.snapshot_error = None, f"obstacle prediction rejected: {exc}"
            return
        self.ignored_marker_types = snapshot.ignored_types
        self.snapshot, self.snapshot_error, self.clock_error = snapshot, None, None

    def on_path(self, topic: str, size: np.ndarray, msg, now_ns: int) -> None:
        """A nav_msgs/Path as one obstacle: pose stamps are the times, size = width, height, depth.

        Checked as marker snapshots are (frames, NaN, stamps on receipt; age and lead when judged),
        since a path in another frame or from long ago would otherwise be judged as current."""
        self.observe_clock(now_ns)
        self.paths_received += 1
        self._predictions_version += 1
        try:
            stamps, positions = conv.path_from_msg(msg, self.planning_frame, f"path '{topic}'")
            error = None
        except InputError as exc:
            stamps, positions, error = np.empty(0, dtype=np.int64), np.empty((0, 3)), f"path prediction rejected: {exc}"
        self.path_obstacles[topic] = PathPrediction(topic, now_ns, np.asarray(size, dtype=float), stamps, positions,
                                                    error)
        if error is None:
            self.clock_error = None  # new predictions after a clock jump, as a snapshot clears it

    # --------------------------------------------------------------- outputs
    def outputs(self, judgement: Judgement, now_ns: int, hardware_id: str) -> dict[str, object]:
        """Every message due for one judgement, keyed by output name (see output_builders).

        The node publishes these and the bag replay records them: both from this one place."""
        return {name: build() for name, build in self.output_builders(judgement, now_ns, hardware_id)}

    def output_builders(self, judgement: Judgement, now_ns: int,
                        hardware_id: str) -> Iterator[tuple[str, Callable[[], object]]]:
        """The outputs due for one judgement, at-risk segments first, each message built when called; yielded
        one by one, so whatever decides the later ones (is diagnostics due?) runs after the verdict has left.

        at_risk_segments, time_to_collision and min_separation: every judgement. diagnostics: when the
        verdict changes (level, at-risk segments, the reason without its numbers, the plan), else once per
        DIAGNOSTICS_PERIOD, as /diagnostics is read (aggregators, rqt_robot_monitor). markers: at most
        once per markers_period. Every message is serialized bytes (CDR, as rclpy publishes and rosbag2
        records them: at_risk_cdr, float64_cdr, diagnostics_cdr, markers_cdr)."""
        yield "at_risk_segments", lambda: conv.at_risk_cdr(judgement.at_risk_segments)
        yield "time_to_collision", lambda: conv.float64_cdr(judgement.time_to_collision)
        yield "min_separation", lambda: conv.float64_cdr(judgement.min_separation)
        state = self.plan_state
        key = (judgement.level, tuple(judgement.at_risk_segments), _NUMBERS.sub("#", judgement.message),
               None if state is None else state.start_ns)
        if key != self._diagnostics_key or _period_over(self._last_diagnostics_ns, now_ns, DIAGNOSTICS_PERIOD):
            yield "diagnostics", lambda: self._built(conv.diagnostics_cdr(judgement, now_ns, hardware_id),
                                                     _diagnostics_key=key, _last_diagnostics_ns=now_ns)
        cfg = self.config
        if cfg.publish_markers and _period_over(self._last_markers_ns, now_ns, cfg.markers_period):
            window = state.plan.window if state and state.plan else (0.0, 1.0)
            yield "markers", lambda: self._built(markers_cdr(self.watchdog.drawing(judgement.verdict),
                                                             judgement.obstacles, self.planning_frame, now_ns,
                                                             window), _last_markers_ns=now_ns)

    def _built(self, data: bytes, **sent: object) -> bytes:
        """An output counts as sent (its bookkeeping `sent` set) once built: one whose building failed is
        due again at the next judgement, not a period later."""
        for name, value in sent.items():
            setattr(self, name, value)
        return data

    # --------------------------------------------------------------- judging
    def judge(self, now_ns: int) -> Judgement:
        """The judgement at now_ns; never raises (a bug becomes a fail-safe ERROR)."""
        self.last_judged_ns = now_ns
        self.observe_clock(now_ns)
        try:
            return self._judge(now_ns)
        except Exception as exc:
            return self._fail_safe(f"internal error: {exc!r}", now_ns)

    def timer_due(self, now_ns: int) -> bool:
        """Does a re-check timer tick at now_ns judge? Not within half a check period after the last judgement
        (snapshots arriving faster than check_rate keep the verdict fresh); the node's timer and the bag
        replay's simulated one both ask here."""
        last = self.last_judged_ns
        return last is None or not 0 <= now_ns - last < 0.5e9 / self.config.check_rate

    def _obstacles_on_plan_clock(self, plan_start_ns: int, now_ns: int) -> list[ObstaclePrediction]:
        """Anchor the newest predictions on the plan's clock; InputError when they cannot be trusted."""
        if self.snapshot_error:
            raise InputError(self.snapshot_error)
        if self.clock_error:
            raise InputError(self.clock_error)
        cfg = self.config
        if cfg.require_predictions:
            if self.snapshots_received == 0 and self.paths_received == 0:
                raise InputError("no predictions yet")
            silent = [t for t in cfg.path_topic_names if t not in self.path_obstacles]
            if silent:  # a configured source that never spoke: its person would be missing, not absent
                raise InputError(f"no predictions yet on the path topics {silent}")
        obstacles: list[ObstaclePrediction] = []
        if self.snapshot is not None:
            age = (now_ns - (self.snapshot_received_ns or now_ns)) * 1e-9
            if age > cfg.prediction_timeout:
                raise InputError(f"obstacle predictions are stale: the last arrived {age:.2f} s ago "
                                 f"(prediction_timeout {cfg.prediction_timeout} s)")
            stalest, earliest, latest, _ = self.snapshot.stamp_limits()  # each obstacle's must be current
            if stalest is not None and (now_ns - stalest[0]) * 1e-9 > cfg.prediction_timeout:
                raise InputError(f"obstacle predictions are stale: the newest step of '{stalest[1]}' is "
                                 f"{(now_ns - stalest[0]) * 1e-9:.2f} s in the past "
                                 f"(prediction_timeout {cfg.prediction_timeout} s)")
            if earliest is not None and (now_ns - earliest[0]) * 1e-9 > cfg.prediction_timeout:
                raise InputError(f"obstacle predictions are stale: '{earliest[1]}' starts "
                                 f"{(now_ns - earliest[0]) * 1e-9:.2f} s in the past (prediction_timeout "
                                 f"{cfg.prediction_timeout} s): a prediction starts at the present; check the clocks")
            if latest is not None and (latest[0] - now_ns) * 1e-9 > cfg.max_prediction_lead:
                raise InputError(f"obstacle predictions are future-dated: '{latest[1]}' starts "
                                 f"{(latest[0] - now_ns) * 1e-9:.1f} s ahead (max_prediction_lead "
                                 f"{cfg.max_prediction_lead} s); check the clocks")
        for path in self.path_obstacles.values():
            self._check_path(path, now_ns)
        key = (self._predictions_version, plan_start_ns, cfg.growth_rate)
        if self._anchored is not None and self._anchored[0] == key:
            return self._anchored[1]  # the same inputs as the last check: only the time moved on
        if self.snapshot is not None:
            obstacles = self.snapshot.anchored(plan_start_ns, cfg.growth_rate)
        for path in self.path_obstacles.values():
            if len(path.stamps_ns):  # an empty path: nobody on that topic
                width, height, depth = path.size
                obstacles.append(make_obstacle(path.topic, width, height, depth,
                                               (path.stamps_ns - plan_start_ns) * 1e-9, path.positions,
                                               cfg.growth_rate, 0.0))
        self._anchored = (key, obstacles)
        return obstacles

    def _check_path(self, path: PathPrediction, now_ns: int) -> None:
        """A path's newest message must be usable now, with the same age and lead limits as snapshots."""
        if path.error:
            raise InputError(path.error)
        cfg = self.config
        age = (now_ns - path.received_ns) * 1e-9
        if age > cfg.prediction_timeout:
            raise InputError(f"path '{path.topic}' is stale: it last arrived {age:.2f} s ago "
                             f"(prediction_timeout {cfg.prediction_timeout} s)")
        if not len(path.stamps_ns):
            return
        behind = (now_ns - int(path.stamps_ns[-1])) * 1e-9
        if behind > cfg.prediction_timeout:
            raise InputError(f"path '{path.topic}' is stale: its newest pose is {behind:.2f} s in the past "
                             f"(prediction_timeout {cfg.prediction_timeout} s)")
        behind = (now_ns - int(path.stamps_ns[0])) * 1e-9
        if behind > cfg.prediction_timeout:
            raise InputError(f"path '{path.topic}' is stale: it starts {behind:.2f} s in the past (prediction_timeout "
                             f"{cfg.prediction_timeout} s): a prediction starts at the present; check the clocks")
        ahead = (int(path.stamps_ns[0]) - now_ns) * 1e-9
        if ahead > cfg.max_prediction_lead:
            raise InputError(f"path '{path.topic}' is future-dated: it starts {ahead:.1f} s ahead "
                             f"(max_prediction_lead {cfg.max_prediction_lead} s); check the clocks")

    def _fail_safe(self, reason: str, now_ns: int) -> Judgement:
        """ERROR, every segment not yet executed flagged (all of them when the plan is unreadable; -1 without a
        plan), and those of the plan running before it when this one could not be judged; time to collision 0 and
        separation -inf whatever is flagged: an ERROR never publishes the numbers of "clear"."""
        state = self.plan_state
        # without a plan: segment -1, the motion to whatever plan comes (an empty list would read as clear)
        segments = self._unexecuted_segments(state, now_ns) if state is not None else [APPROACH]
        if state is not None and state.plan is None and state.previous:
            segments = sorted({*segments, *(s for p in state.previous for s in self._unexecuted_segments(p, now_ns))})
        return Judgement(ERROR, f"cannot judge: {reason}", segments, 0.0, -math.inf, self._values(state, segments))

    def _unexecuted_segments(self, state: PlanState, now_ns: int) -> list[int]:
        """The segments of one plan the robot may still move through."""
        if state.plan is None:
            if state.undecoded and not state.point_count:
                return all_segments(UNREADABLE_PLAN_SEGMENTS + 1, approach=True)
            # a lone point is a motion even at time 0: the controller goes there from wherever the robot is
            return all_segments(state.point_count, approach=self._may_approach(state) or state.point_count == 1)
        progress = state.tracker.last if state.tracker is not None else None
        if progress is not None:
            executed_to = progress.lo - self.config.timing_tolerance
        elif self.joint_state is not None or self.joint_state_error or self.config.require_joint_states:
            # the robot's progress is measured, but not on this plan yet (a rebuilt sweep, states refused
            # or off the plan): it may be anywhere behind schedule, never judged by the nominal one
            executed_to = state.plan.window[0]
        else:
            executed_to = state.plan_time(now_ns)  # no joint_states: the nominal schedule, as judged
        segments = state.plan.remaining_segments(executed_to)
        if self._unchecked_approach(state, Timing.nominal(state.plan_time(now_ns), state.plan.window)):
            segments = [APPROACH, *segments]
        return segments

    @staticmethod
    def _may_approach(state: PlanState) -> bool:
        if state.approach is not None:
            return state.approach
        if state.raw is None:  # a plan that could not be decoded: its first point may lie ahead
            return state.undecoded and state.point_count > 0
        return state.raw.point_count > 0 and bool(state.raw.times[0] > 0)

    def _timing(self, state: PlanState, now_ns: int) -> tuple[Timing, dict[str, str]]:
        """Where the robot can be in its plan from now on: from joint_states when they arrive, else the
        nominal schedule. InputError when the robot's execution cannot be trusted (fail safe)."""
        cfg, plan = self.config, state.plan
        if plan is None or state.tracker is None:  # judge() times only a plan that was built
            raise InputError("no valid plan to time")
        t_now = state.plan_time(now_ns)
        if self.joint_state_error:
            raise InputError(self.joint_state_error)
        sample = self.joint_state
        if sample is None:
            if cfg.require_joint_states:
                raise InputError("no joint_states yet (require_joint_states is true)")
            return Timing.nominal(t_now, plan.window), {"timing": "nominal (no joint_states)"}
        age = (now_ns - sample.received_ns) * 1e-9
        if age > cfg.joint_states_timeout:
            raise InputError(f"joint_states stopped: the last arrived {age:.2f} s ago "
                             f"(joint_states_timeout {cfg.joint_states_timeout} s)")
        measured_at = (sample.stamp_ns - state.start_ns) * 1e-9
        if measured_at > t_now + cfg.joint_states_timeout:
            raise InputError(f"joint_states are future-dated by {measured_at - t_now:.2f} s; check the clocks")
        if t_now - measured_at > cfg.joint_states_timeout:
            # the timing model would count the robot as moving since that old stamp: slabs it is in now
            # would look passed
            raise InputError(f"joint_states are stale: the newest was measured {t_now - measured_at:.2f} s ago "
                             f"(joint_states_timeout {cfg.joint_states_timeout} s); check the clocks")
        progress: Progress = state.tracker.update(min(measured_at, t_now), sample.for_joints(plan.joint_names),
                                                  cfg.tracking_tolerance)
        values = {"timing": "measured (joint_states)", "progress (s)": f"{progress.lo:.3f}..{progress.hi:.3f}",
                  "progress rate": "n/a" if progress.rate is None else f"{progress.rate:.2f}",
                  "tracking error": f"{progress.error:.4f} ({progress.worst_joint})"}
        if not progress.tracking:
            raise InputError(f"the robot is not following the plan: joint '{progress.worst_joint}' is "
                             f"{progress.error:.3f} from every pose it can have reached (plan times "
                             f"{progress.searched[0]:.2f}..{progress.searched[1]:.2f} s; tracking_tolerance "
                             f"{cfg.tracking_tolerance})")
        timing = Timing(t_now, progress.lo, progress.hi, cfg.min_speed_scale, cfg.timing_tolerance, progress.at)
        values["lag behind schedule (s)"] = f"{timing.lag(plan.window[0]):.3f}"
        return timing, values

    def _unchecked_approach(self, state: PlanState, timing: Timing) -> bool:
        """A plan whose first point is in the future moves from wherever the robot is: without that
        start state its approach is unknown, so it is flagged until its time has passed."""
        plan = state.plan
        if plan is None:
            return True  # nothing to tell: flag it
        return (not plan.has_approach and plan.times[0] > 0 and timing.now < plan.times[0]
                and state.initial_positions is None)

    def _values(self, state: PlanState | None, segments: list[int],
                *more: Values | Callable[[], Values]) -> Callable[[], Values]:
        """A judgement's diagnostics key-values, described when first read (Judgement.values): what may change
        before then (the counts, the sweep's resolution, the model, the ignored inputs) is taken now; `more`
        (dicts, or functions giving one) follow the common ones."""
        facts = _Facts(self.plans_received, self.snapshots_received, self.joint_states_received,
                       self.watchdog.resolution, self.robot, self.planning_frame, self.ignored_plan,
                       self.ignored_parameters, self.ignored_marker_types, self.config,
                       None if state is None else state.held_joints)  # held_joints: replaced, not changed

        def describe() -> Values:
            values = self._described(state, segments, facts)
            for part in more:
                values.update(part if isinstance(part, dict) else part())
            return values

        return describe

    def _described(self, state: PlanState | None, segments: list[int], facts: _Facts) -> Values:
        config, robot, held_joints = facts.config, facts.robot, facts.held_joints
        values = {"plan stamp": conv.stamp_text(state.start_ns) if state else "none",
                  "at-risk segments": ",".join(map(str, segments)) or "none",
                  "method": config.settings.method,
                  "resolution": str(facts.resolution),
                  "planning frame": facts.frame,
                  "robot": robot.name,
                  "plans received": str(facts.plans),
                  "predictions received": str(facts.predictions),
                  "joint_states received": str(facts.joint_states)}
        if state is not None and state.raw is not None and (unnamed := self._unnamed_joints(state.raw, robot)):
            held, fixed = held_joints or {}, config.fixed_joints
            values["joints not in the plan"] = ", ".join(
                f"{n} ({'joint_states' if n in held else 'fixed_joints' if n in fixed else 'neutral'})"
                for n in unnamed)
        if facts.ignored_plan:
            values["ignored plan"] = facts.ignored_plan
        if facts.ignored_parameters:
            values["ignored parameters"] = facts.ignored_parameters
        if robot.links_without_collision:  # drawn but never checked: the URDF must contain the robot
            values["links without collision geometry"] = ", ".join(robot.links_without_collision)
        if facts.ignored_marker_types:  # markers that describe no obstacle here: said, not silently dropped
            values["ignored marker types"] = (", ".join(map(str, sorted(facts.ignored_marker_types)))
                                              + " (only SPHERE 2, CUBE 1 and CYLINDER 3 are obstacles)")
        return values

    def _judge(self, now_ns: int) -> Judgement:
        state = self.plan_state
        if now_ns <= 0:  # ROS time 0: use_sim_time and no /clock yet; nothing can be placed on the plan's clock
            return self._fail_safe("the clock reads 0 (use_sim_time and no /clock yet)", now_ns)
        if self.internal_errors:
            return self._fail_safe("; ".join(self.internal_errors.values()), now_ns)
        if self.unheard_publishers:
            return self._fail_safe("; ".join(self.unheard_publishers.values()), now_ns)
        if self.robot_error:  # with or without a plan: no plan that comes can be judged on this model
            return self._fail_safe(self.robot_error, now_ns)
        if state is None:
            return Judgement(OK, "waiting for a plan", [], math.inf, math.inf, self._values(None, []))
        if state.error or state.plan is None:
            return self._fail_safe(state.error or "plan not built", now_ns)
        self._seed_held_joints(state, now_ns)
        self._seed_start_state(state, now_ns)
        if state.error or state.plan is None:
            return self._fail_safe(state.error or "plan not built", now_ns)
        plan = state.plan
        try:
            timing, timing_values = self._timing(state, now_ns)
        except InputError as exc:
            return self._fail_safe(str(exc), now_ns)
        if timing.progress_lo - timing.tolerance >= plan.window[1] or (
                not timing.measured and timing.now > plan.window[1]):
            return Judgement(OK, "plan finished", [], math.inf, math.inf, self._values(state, [], timing_values))
        try:
            obstacles = self._obstacles_on_plan_clock(state.start_ns, now_ns)
            verdict = self.watchdog.check(obstacles, timing)
        except InputError as exc:
            return self._fail_safe(str(exc), now_ns)
        t_now = timing.now
        segments = verdict.at_risk_segments
        first = verdict.first_collision_time
        ttc = max(first - t_now, 0.0) if first is not None else math.inf
        separation = verdict.min_separation
        separation = math.inf if separation is None else float(separation)
        unchecked = self._unchecked_approach(state, timing)
        if unchecked:
            segments = sorted({APPROACH, *segments})
            ttc = min(ttc, max(plan.window[0] - t_now, 0.0))
        values = self._values(state, segments, timing_values, lambda: {
            "time to first collision (s)": f"{ttc:.3f}", "min separation (m)": f"{separation:.3f}",
            "closest obstacle": verdict.closest_obstacle or "none", "obstacles": str(len(obstacles))})
        if unchecked:
            return Judgement(WARN, "approach (segment -1) not checked: the robot's start state is unknown "
                             "(no joint_states when the plan arrived)", segments, ttc, separation, values, verdict,
                             obstacles)
        if verdict.collision:
            hit = min((o for o in verdict.obstacles if o.collision),
                      key=lambda o: math.inf if o.first_collision_time is None else o.first_collision_time)
            message = f"collision predicted with '{hit.id}' in {ttc:.2f} s on segments {segments_text(segments)}"
            return Judgement(WARN, message, segments, ttc, separation, values, verdict, obstacles)
        message = "clear" if obstacles else "clear (no obstacle predictions)"
        return Judgement(OK, message, [], math.inf, separation, values, verdict, obstacles)
