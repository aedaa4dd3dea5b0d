"""The watchdog's decisions over time, shared by the live node and the offline bag replay.

It holds the current plan, the newest predictions and measured joint state, and the robot model, and turns
them into one Judgement at any instant: what to publish, or why the plan cannot be judged (fail safe). It
takes records (session/records.py: the ROS edge decodes every message once) and nanosecond clocks, and
never touches a ROS graph or a message class, so a bag replays exactly as the node runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel, load_robot
from paci_watchdog.core.settings import SessionConfig  # the schema: session and node settings, declared in settings.py
from paci_watchdog.session import advice, execution, freshness, plans
from paci_watchdog.session.freshness import CLOCK_JUMP_FORWARD_NS
from paci_watchdog.session.judgement import ERROR, OK, WARN, Drawn, Facts, Judgement, Values, describe, of_verdict
from paci_watchdog.session.outputs import OutputSchedule
from paci_watchdog.session.predictions import Predictions
from paci_watchdog.session.records import (
    JointStates,
    PathSamples,
    PlanMessage,
    RobotDescription,
    Undecodable,
)
from paci_watchdog.session.snapshot import ObstacleSnapshot
from paci_watchdog.session.state import JointStateSample, PlanState, running

__all__ = ["CLOCK_JUMP_FORWARD_NS", "ERROR", "OK", "WARN", "Judgement", "SessionConfig", "WatchdogSession",
           "initial_robot"]
Record = PlanMessage | ObstacleSnapshot | JointStates | PathSamples | RobotDescription | Undecodable
_KINDS = {PlanMessage: "plan", ObstacleSnapshot: "obstacles", JointStates: "joint_states", PathSamples: "path",
          RobotDescription: "robot_description"}  # as Undecodable.kind names them


def initial_robot(config: SessionConfig, package_dirs: list[str] | None = None) -> RobotModel:
    """The model a session starts with, until a robot_description replaces it: urdf_path, else robot_model."""
    return load_robot(config.robot_model, config.urdf_path or None, package_dirs)


class WatchdogSession:
    """Records in (feed); a Judgement at any instant out (judge), and which outputs it is due (due_outputs)."""

    def __init__(self, robot: RobotModel, config: SessionConfig | None = None) -> None:
        self.robot = robot
        self.config = config or SessionConfig()
        self.watchdog = Watchdog(robot, self.config.settings)
        self.plan_state: PlanState | None = None
        self.predictions = Predictions()
        self.robot_error: str | None = None
        self.ignored_plan: str | None = None  # why the newest plan was ignored, as the controller ignores it
        self.latest_now_ns: int | None = None
        self.clock_error: str | None = None
        self.plans_received = 0
        self.joint_state: JointStateSample | None = None
        self.joint_states_received = 0
        self.joint_state_error: str | None = None
        self.applied_speed = advice.AppliedSpeed()  # speed_scaling: the factor the controller applies (the node's)
        self.internal_errors: dict[str, str] = {}  # callback name -> why it failed (cleared when it next works)
        # input topic -> why a publisher on it cannot reach the watchdog (incompatible QoS or type): never heard
        self.unheard_publishers: dict[str, str] = {}
        self.ignored_parameters: str | None = None  # given to the node but not declared by it (typos), said
        self.schedule = OutputSchedule()
        self.last_judged_ns: int | None = None  # when judge() last ran: the timer skips a tick right after it

    @property
    def planning_frame(self) -> str:
        return self.config.planning_frame or self.robot.root_frame

    @property
    def snapshots_received(self) -> int:
        return self.predictions.snapshots_received

    @property
    def ignored_marker_types(self) -> set[int]:
        return self.predictions.ignored_marker_types

    # ----------------------------------------------------------------- input
    def feed(self, record: Record, now_ns: int) -> bool:
        """Take one input record; judge now? Plans, predictions, robot descriptions: yes; joint_states only when
        they bring the start state a plan's approach waited for (the node and the bag replay both ask)."""
        kind = record.kind if isinstance(record, Undecodable) else _KINDS.get(type(record))
        if kind == "robot_description":
            self._take_robot(record)  # type: ignore[arg-type]
            return True
        self.observe_clock(now_ns)
        if kind == "joint_states":
            self._take_joint_states(record, now_ns)  # type: ignore[arg-type]
            return self.start_state_arrived(now_ns)
        if kind == "plan":
            self._take_plan(record, now_ns)  # type: ignore[arg-type]
        elif kind == "obstacles":
            if self.predictions.take_snapshot(record, now_ns):  # type: ignore[arg-type]
                self.clock_error = None  # new predictions after a clock jump
        elif kind == "path":
            if self.predictions.take_path(record, now_ns):  # type: ignore[arg-type]
                self.clock_error = None  # as a snapshot clears it
        else:
            raise TypeError(f"not a session record: {type(record).__name__}")
        return True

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
            state.frame_error = plans.frame_error(state.raw, self.planning_frame)
            self._rebuild_plan()
        if self.predictions.snapshot is not None or self.predictions.paths:
            self.predictions.drop(f"the planning frame changed from '{old_frame}' to '{self.planning_frame}': "
                                  "predictions in the old frame were dropped; waiting for new ones", only_seen=False)

    def _take_robot(self, description: RobotDescription) -> None:
        """Replace the model; robot_error (failing safe) when the URDF is unusable. The message carries the
        URDF's XML itself: anything else (empty, a file name) is refused, never opened as a path."""
        urdf_xml = description.urdf_xml
        try:
            if not urdf_xml.lstrip().startswith("<"):
                shown = repr(urdf_xml[:40]) + ("..." if len(urdf_xml) > 40 else "")
                raise InputError(f"it is not URDF XML: {'empty' if not urdf_xml.strip() else shown}")
            robot = load_robot(urdf=urdf_xml, package_dirs=list(description.package_dirs))
        except InputError as exc:
            self.robot_error = f"robot_description rejected: {exc}"
            return
        old_frame = self.planning_frame
        self.robot, self.robot_error = robot, None
        self.watchdog = Watchdog(robot, self.config.settings)
        if self.planning_frame != old_frame:
            self._frame_changed(old_frame)
        self._rebuild_plan()

    def observe_clock(self, now_ns: int) -> None:
        """Notice the clock going backwards (sim time restarted, a bag looping): everything stamped
        before the jump is discarded, and the watchdog fails safe until a new plan and predictions arrive."""
        latest = self.latest_now_ns
        if latest is not None and freshness.jumped_back(latest, now_ns):
            self._new_timeline(f"the clock jumped back by {(latest - now_ns) * 1e-9:.2f} s", now_ns)
        else:
            self.latest_now_ns = now_ns if latest is None else max(now_ns, latest)

    def clock_jumped_forward(self, jump_ns: int, now_ns: int) -> None:
        """The clock leapt ahead (told by the node's clock): the nominal schedule would count the plan as run
        through the leap and the predictions as current; handled as a backward jump, unless a coarse tick."""
        if not freshness.is_forward_jump(jump_ns, self.config):
            return
        if self.plan_state is None and self.predictions.snapshot is None and not self.predictions.paths:
            self.latest_now_ns = now_ns  # nothing stamped yet (the sim clock starting): no timeline to leave
            return
        self._new_timeline(f"the clock jumped forward by {jump_ns * 1e-9:.2f} s", now_ns)

    def _new_timeline(self, what: str, now_ns: int) -> None:
        """Everything stamped on the old timeline is discarded: fail safe until new plans and predictions."""
        self.clock_error = f"{what}: plan and predictions from before the jump were discarded; waiting for new ones"
        self.predictions.drop(self.clock_error, only_seen=True)  # a new path must not make these obstacles vanish
        old = self.plan_state
        if old is not None:  # not judged again, but what it may still move through is flagged
            self.plan_state = PlanState(start_ns=old.start_ns, point_count=old.point_count, error=self.clock_error,
                                        undecoded=old.undecoded, approach=old.may_approach(), previous=running(old))
            self.watchdog.clear_plan()
        self.latest_now_ns = now_ns  # re-anchored on the new timeline

    def _take_plan(self, record: PlanMessage | Undecodable, now_ns: int) -> None:
        """A JointTrajectory: header.stamp is the plan's start (zero: on receipt); replaces the old plan. One
        that could not be decoded replaces it too, with a plan that cannot be judged (every segment flagged)."""
        self.plans_received += 1
        self.ignored_plan = None
        previous = running(self.plan_state)
        if isinstance(record, Undecodable):  # flag the segments the message says it has
            self.plan_state = PlanState(start_ns=now_ns, point_count=record.point_count, undecoded=True,
                                        error=f"invalid plan: {record.reason}", previous=previous)
            self.watchdog.clear_plan()
            return
        self.ignored_plan = freshness.ended_on_arrival(record, now_ns)
        other_clock = freshness.on_other_clock(record, now_ns)
        if other_clock:
            self.ignored_plan = None
            self.plan_state = PlanState(start_ns=record.stamp_ns, point_count=record.point_count, raw=record,
                                        error=other_clock, previous=previous)
            self.watchdog.clear_plan()
            return
        if self.ignored_plan is not None:
            return  # as the controller does: the plan it runs (or none) stays the one judged
        state = PlanState(start_ns=record.stamp_ns or now_ns, point_count=record.point_count, raw=record,
                          frame_error=plans.frame_error(record, self.planning_frame), previous=previous)
        self.plan_state = state
        plans.seed_arrival(state, plans.fresh(self.joint_state, now_ns, self.config), self.robot)
        self._rebuild_plan()

    def _seed_held_joints(self, state: PlanState, now_ns: int) -> None:
        """A plan that arrived before any joint_states: its unnamed joints from the first fresh sample."""
        if state.held_joints is not None or state.raw is None:
            return
        sample = plans.fresh(self.joint_state, now_ns, self.config)
        if sample is None:
            return
        state.held_joints = sample.held_joints(state.raw, self.robot)
        if state.held_joints:
            self._rebuild_plan()

    def _rebuild_plan(self) -> None:
        if self.plan_state is not None:
            plans.rebuild(self.plan_state, self.robot, self.config.fixed_joints, self.watchdog)

    def _seed_start_state(self, state: PlanState, now_ns: int) -> None:
        """The approach starts from the measured state: the newest one when the plan arrives, and it
        follows the robot until the plan starts (rebuilding the sweep when the robot moved)."""
        if plans.follow_measured_start(state, plans.fresh(self.joint_state, now_ns, self.config), now_ns):
            self._rebuild_plan()

    def _take_joint_states(self, record: JointStates | Undecodable, now_ns: int) -> None:
        """A sensor_msgs/JointState: the robot's measured state (other joints are ignored)."""
        self.joint_states_received += 1
        if isinstance(record, Undecodable):
            self.joint_state_error = f"joint_states rejected: {record.reason}"
            return
        self.joint_state_error = None
        self.joint_state = JointStateSample(record.names, record.positions, record.stamp_ns or now_ns, now_ns,
                                            record.velocities)

    def start_state_arrived(self, now_ns: int) -> bool:
        """Did the newest joint_states bring the start state that the current plan's approach waited for (the
        plan arrived before any joint_states)? True once per plan: judged at once then, so that the approach's
        fail-safe flag lasts until the robot's state arrives, not until the next snapshot."""
        state, sample = self.plan_state, plans.fresh(self.joint_state, now_ns, self.config)
        if (state is None or state.start_state_judged or state.initial_positions is not None
                or plans.measured_start_state(state, sample, now_ns) is None):
            return False
        state.start_state_judged = True
        return True

    # --------------------------------------------------------------- outputs
    def due_outputs(self, judgement: Judgement, now_ns: int) -> list[str]:
        """The outputs due, at-risk segments first (OutputSchedule); the edge builds each, then output_sent."""
        state, cfg = self.plan_state, self.config
        return self.schedule.due(judgement, now_ns, None if state is None else state.start_ns,
                                 cfg.markers_period if cfg.publish_markers else None, cfg.speed_advice)

    def output_sent(self, name: str, now_ns: int) -> None:
        self.schedule.sent(name, now_ns)

    def drawn(self, judgement: Judgement) -> Drawn:
        """What this judgement's markers show."""
        state = self.plan_state
        window = state.plan.window if state and state.plan else (0.0, 1.0)
        return Drawn(self.watchdog.drawing(judgement.verdict), judgement.obstacles, self.planning_frame, window)

    # --------------------------------------------------------------- judging
    def judge(self, now_ns: int) -> Judgement:
        """The judgement at now_ns; never raises (a bug becomes a fail-safe ERROR)."""
        self.last_judged_ns = now_ns
        self.observe_clock(now_ns)
        try:
            judgement = advice.idle(self._judge(now_ns), self.config)
        except Exception as exc:
            judgement = self._fail_safe(f"internal error: {exc!r}", now_ns)
        judgement.advice_on = self.config.speed_advice
        return judgement

    def timer_due(self, now_ns: int) -> bool:
        """Does a re-check timer tick at now_ns judge? Not within half a check period after the last judgement
        (snapshots faster than check_rate keep the verdict fresh); the node's and the bag replay's timers ask."""
        last = self.last_judged_ns
        return last is None or not 0 <= now_ns - last < 0.5e9 / self.config.check_rate

    def _fail_safe(self, reason: str, now_ns: int) -> Judgement:
        """ERROR, every segment the robot may still move through flagged (execution.flagged_segments); time to
        collision 0 and separation -inf whatever is flagged: an ERROR never publishes the numbers of "clear"."""
        measured = self.joint_state is not None or bool(self.joint_state_error) or self.config.require_joint_states
        segments = execution.flagged_segments(self.plan_state, now_ns, self.config, measured)
        return Judgement(ERROR, f"cannot judge: {reason}", segments, 0.0, -math.inf,
                         self._values(self.plan_state, segments))

    def _values(self, state: PlanState | None, segments: list[int], *more: Values | Callable[[], Values]
                ) -> Callable[[], Values]:
        """A judgement's diagnostics key-values, described when first read (Judgement.values): what may change
        before then (counts, resolution, model, ignored inputs) is taken now; `more` (dicts or functions) follow."""
        facts = Facts(self.plans_received, self.predictions.snapshots_received, self.joint_states_received,
                      self.watchdog.resolution, self.robot, self.planning_frame, self.ignored_plan,
                      self.ignored_parameters, self.predictions.ignored_marker_types, self.config,
                      None if state is None else state.held_joints)  # held_joints: replaced, not changed

        def values() -> Values:
            out = describe(state, segments, facts)
            for part in more:
                out.update(part if isinstance(part, dict) else part())
            return out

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
            timing, timing_values = execution.timing(state, self.joint_state, self.joint_state_error, now_ns,
                                                      self.config)
            checked = advice.follow(timing, timing_values, self.applied_speed, state.start_ns, now_ns, self.config)
        except InputError as exc:
            return self._fail_safe(str(exc), now_ns)
        if timing.progress_lo - timing.tolerance >= plan.window[1] or (
                not timing.measured and timing.now > plan.window[1]):
            return Judgement(OK, "plan finished", [], math.inf, math.inf, self._values(state, [], timing_values))
        try:
            obstacles = self.predictions.on_plan_clock(state.start_ns, now_ns, self.config, self.clock_error)
            verdict = execution.check(state, self.watchdog, obstacles, checked)
        except InputError as exc:
            return self._fail_safe(str(exc), now_ns)
        judgement = of_verdict(verdict, obstacles, timing.now,
                               plan.window[0] if execution.unchecked_approach(state, timing) else None,
                               lambda segments, more: self._values(state, segments, timing_values, more))
        return advice.advised(judgement, self.watchdog, obstacles, timing, self.config)  # the advice's own timing
