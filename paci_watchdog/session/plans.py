"""Building the current plan's sweep from its record, as the model, settings and measured state allow."""

from __future__ import annotations

import numpy as np

from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.progress import ProgressTracker
from paci_watchdog.core.settings import SessionConfig
from paci_watchdog.session.records import PlanMessage, plan_from_record
from paci_watchdog.session.state import JointStateSample, PlanState, same_plan

START_STATE_TOLERANCE = 1e-3  # rad or m: a start state that moved less than this keeps the sweep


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
        plan = plan_from_record(state.raw, robot, fixed, state.initial_positions)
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
    except Exception as exc:  # bad input, or MemoryError for a sweep too large, say: not judgeable, said so
        reason = (f"invalid plan: {exc}" if isinstance(exc, InputError)
                  else f"the plan's sweep could not be built: {exc!r}")
        state.plan, state.error, state.tracker = None, reason, None
        watchdog.clear_plan()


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
