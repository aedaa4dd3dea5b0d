"""Building the current plan's sweep from its record, as the model, settings and measured state allow."""

from __future__ import annotations

import contextlib

import numpy as np

from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.plan import DEGREE, CommandedState, Plan, bernstein
from paci_watchdog.core.progress import ProgressTracker
from paci_watchdog.core.settings import SessionConfig
from paci_watchdog.session.records import PlanMessage, plan_from_record
from paci_watchdog.session.state import (
    ApproachVariant,
    JointStateSample,
    PlanState,
    StartState,
    same_plan,
)

START_STATE_TOLERANCE = 1e-3  # rad or m: a start state that moved less than this keeps the sweep; two approaches
# closer than this everywhere are one (the second start is not judged apart)
START_VELOCITY_TOLERANCE = 1e-2  # rad/s or m/s: a measured start velocity that changed less keeps the sweep


def rebuild(state: PlanState, robot: RobotModel, fixed_joints: dict[str, float], watchdog: Watchdog) -> None:
    """(Re)build the sweep of a plan that was decoded; a failure marks the plan as not judgeable (state.error)."""
    if state.raw is None:
        return
    if state.frame_error:
        state.plan, state.error = None, state.frame_error
        watchdog.clear_plan()
        return
    try:
        # joints the plan does not name: as measured when it arrived, else fixed_joints, else neutral (a
        # mimic follower follows its leader: no fixed value of its own once the leader is measured)
        held = state.held_joints or {}
        fixed = {**{n: v for n, v in fixed_joints.items()
                    if not (n in robot.mimic and robot.mimic[n].leader in held)}, **held}
        starts = start_states(state)
        primary = starts[0] if starts else None
        plan = _plan_from(state.raw, robot, fixed, primary)
        judged_before, tracker = state.plan, state.tracker
        current = watchdog.plan
        if current is not None and same_plan(current, plan):
            plan = current  # the plan re-sent as it was (by a planner's latch, say): its sweep stands
        else:
            watchdog.set_plan(plan)
        state.plan, state.error, state.previous = plan, None, ()  # judged: the controller takes it too
        coordinates = np.array([robot.idx_q[n] for n in plan.joint_names])
        if tracker is None or not (same_plan(judged_before, plan) and np.array_equal(tracker.coordinates, coordinates)):
            tracker = ProgressTracker(plan, coordinates)  # else the same motion: its measured progress stands
        state.tracker = tracker
        state.alternate = _alternate(state, robot, fixed, plan, starts[1:], coordinates, watchdog)
    except Exception as exc:  # bad input, or MemoryError for a sweep too large, say: not judgeable, said so
        reason = (f"invalid plan: {exc}" if isinstance(exc, InputError)
                  else f"the plan's sweep could not be built: {exc!r}")
        state.plan, state.error, state.tracker, state.alternate = None, reason, None, None
        watchdog.clear_plan()


def _plan_from(record: PlanMessage, robot: RobotModel, fixed: dict[str, float], start: StartState | None) -> Plan:
    """The record as a plan whose approach starts from `start` (None: no start state known)."""
    if start is None:
        return plan_from_record(record, robot, fixed)
    return plan_from_record(record, robot, fixed, start.positions, start.velocities, start.accelerations)


def start_states(state: PlanState) -> list[StartState]:
    """The start states the controller may take for the plan's approach, the one the plan is built from first:
    the measured one (a closed-loop controller's: positions, and velocities where joint_states carry them for
    every joint), then the running plan's commanded state at the switch (an open-loop controller's last
    command); only the commanded one when nothing was measured; none: the approach is not known."""
    out = []
    if state.initial_positions is not None:
        out.append(StartState("measured", state.initial_positions, state.initial_velocities))
    commanded = state.commanded_start
    if commanded is not None:
        out.append(StartState("commanded", commanded.positions, commanded.velocities, commanded.accelerations))
    return out


def _alternate(state: PlanState, robot: RobotModel, fixed: dict[str, float], plan: Plan, others: list[StartState],
               coordinates: np.ndarray, watchdog: Watchdog) -> ApproachVariant | None:
    """The approach from the second start state as a plan of its own (point 0 alone: the approach only, a small
    sweep), where it lies more than START_STATE_TOLERANCE from the plan's own approach somewhere; else None."""
    if not others or not plan.has_approach or state.raw is None:
        return None
    raw = state.raw
    first = PlanMessage(raw.stamp_ns, raw.frame_id, raw.joint_names, raw.times[:1], raw.positions[:1],
                        raw.velocities[:1], raw.accelerations[:1])
    approach = _plan_from(first, robot, fixed, others[0])
    if approach_deviation(plan, approach) <= START_STATE_TOLERANCE:
        return None
    old = state.alternate
    if old is not None and same_plan(old.plan, approach):
        return old  # the same second approach: its sweep and measured progress stand
    dog = Watchdog(robot, watchdog.settings)
    dog.set_plan(approach)
    return ApproachVariant(others[0], approach, dog, ProgressTracker(approach, coordinates))


def approach_deviation(a: Plan, b: Plan) -> float:
    """An upper bound of the largest per-joint distance between two plans' approaches (the Bernstein range of their
    difference polynomial over the approach): 0 for the same approach, inf when one has none."""
    if not (a.has_approach and b.has_approach) or a.joint_coeffs is None or b.joint_coeffs is None:
        return np.inf
    if a.piece_end[0] != b.piece_end[0]:
        return np.inf
    duration = float(a.piece_end[0] - a.piece_start[0])
    difference = (a.joint_coeffs[0] - b.joint_coeffs[0]) * duration ** np.arange(DEGREE + 1)[:, None]  # in u
    return float(np.abs(bernstein(difference)).max(initial=0.0))


def seed_arrival(state: PlanState, sample: JointStateSample | None, robot: RobotModel) -> None:
    """A new plan's start states on arrival: the fresh measured state (positions, velocities where every joint's is
    measured), the model joints it does not name as measured, and the commanded state of the plan it replaces
    when that one was judged and still running at this one's start (the approach an open-loop controller runs)."""
    raw = state.raw
    if raw is None:
        return
    if sample is not None and raw.joint_names:
        with contextlib.suppress(InputError):  # the judgement says which joints are missing
            state.initial_positions = sample.for_joints(raw.joint_names)
            state.initial_velocities = sample.velocities_for(raw.joint_names)
    if sample is not None:
        state.held_joints = sample.held_joints(raw, robot)
    state.commanded_start = commanded_at_switch(state)


def commanded_at_switch(state: PlanState) -> CommandedState | None:
    """The commanded state of the plan this one replaces at this one's start (its plan time 0), on that plan's
    clock; None when this one has no approach, that plan was not judged (the controller may run another), had
    ended by then, or does not command every joint of this one."""
    before = state.previous[0] if len(state.previous) == 1 else None
    if before is None or before.plan is None or state.raw is None or not state.raw.joint_names:
        return None
    if not state.may_approach():
        return None  # points[0] at time 0: no approach, so no start state to take
    switch = before.plan_time(state.start_ns)
    if not switch < before.plan.window[1]:
        return None  # it had ended: the robot stands at its last point, as measured
    try:
        return before.plan.commanded_state(switch).for_joints(state.raw.joint_names)
    except InputError:
        return None  # a joint it does not command: only the measured start


def measured_start_state(state: PlanState, sample: JointStateSample | None, now_ns: int) -> np.ndarray | None:
    """The newest measured state (a fresh sample) of the plan's joints while its approach can still start from it
    (the plan has not started), else None."""
    if sample is None or state.raw is None or not state.raw.joint_names or not state.may_approach():
        return None
    if state.plan_time(now_ns) >= 0.0:
        return None  # the approach has started (or its start state is unknown): never re-invented from later states
    try:
        return sample.for_joints(state.raw.joint_names)
    except InputError:
        return None  # reported by the judgement: the plan's joints are not all measured


def start_state_moved(state: PlanState, measured: np.ndarray) -> bool:
    """Has the robot moved from the start state the sweep was built from (by more than START_STATE_TOLERANCE)?"""
    if state.initial_positions is None:
        return True
    return not np.abs(measured - state.initial_positions).max() <= START_STATE_TOLERANCE


def follow_measured_start(state: PlanState, sample: JointStateSample | None, now_ns: int) -> bool:
    """Until the plan starts, its measured start state follows the newest fresh joint_states (positions and
    velocities); True when it moved (the sweep is to be rebuilt)."""
    measured = measured_start_state(state, sample, now_ns)
    if measured is None or sample is None or state.raw is None:
        return False
    velocities = sample.velocities_for(state.raw.joint_names)
    moved = start_state_moved(state, measured) or _velocities_changed(state.initial_velocities, velocities)
    if moved:
        state.initial_positions, state.initial_velocities = measured, velocities
    return moved


def _velocities_changed(before: np.ndarray | None, now: np.ndarray | None) -> bool:
    if before is None or now is None:
        return (before is None) != (now is None)
    return not np.abs(now - before).max(initial=0.0) <= START_VELOCITY_TOLERANCE


def fresh(sample: JointStateSample | None, now_ns: int, config: SessionConfig) -> JointStateSample | None:
    """The newest joint state if it arrived within joint_states_timeout, else None."""
    if sample is None or (now_ns - sample.received_ns) * 1e-9 > config.joint_states_timeout:
        return None
    return sample


def frame_error(record: PlanMessage, planning_frame: str) -> str | None:
    """Why a plan cannot be judged in this planning frame (its own is another; empty: the planning frame)."""
    frame = record.frame_id.lstrip("/")
    if frame and frame != planning_frame.lstrip("/"):
        return f"plan is in frame '{record.frame_id}', expected '{planning_frame}'"
    return None
