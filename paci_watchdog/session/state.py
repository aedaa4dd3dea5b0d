"""What the session holds about each input between judgements: the plan, the measured joint state, paths."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields

import numpy as np

from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.plan import CommandedState, Plan, name_order
from paci_watchdog.core.progress import ProgressTracker
from paci_watchdog.session.records import PlanMessage

MAX_UNJUDGED_PLANS = 8  # plans the fail-safe keeps flagged besides the newest while none of them is judged


@dataclass(frozen=True)
class StartState:
    """One start state the controller may take for a plan's approach (plan joint order): the measured one (closed
    loop) or the running plan's last command (open loop). velocities / accelerations None: not known (at rest)."""

    source: str  # "measured" or "commanded": said in diagnostics
    positions: np.ndarray
    velocities: np.ndarray | None = None
    accelerations: np.ndarray | None = None


@dataclass
class ApproachVariant:
    """The approach from the other start state where the two differ: point 0 alone from that start (a plan of
    the approach only, its own small sweep and tracker), judged besides the plan, its verdicts joined to it."""

    start: StartState
    plan: Plan
    watchdog: Watchdog
    tracker: ProgressTracker
    following: bool = True  # the newest joint_states lay within tracking_tolerance of it (or none came yet)


@dataclass
class PlanState:
    """The current plan as received: judged (plan set) or not (error set)."""

    start_ns: int
    point_count: int
    raw: PlanMessage | None = None  # the record, kept to rebuild the sweep on model or parameter changes
    undecoded: bool = False  # its bytes could not be decoded: point_count is what they announce, the rest unknown
    frame_error: str | None = None
    plan: Plan | None = None
    error: str | None = None
    initial_positions: np.ndarray | None = None  # measured start state (plan joint order) the sweep was built from
    initial_velocities: np.ndarray | None = None  # its velocities, None: joint_states carried none for every joint
    # the running plan's commanded state at this plan's start (plan joint order) when this one replaced it while
    # it ran: where an open-loop controller starts the approach from
    commanded_start: CommandedState | None = None
    alternate: ApproachVariant | None = None  # the approach from the other start, where the two differ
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

    def may_approach(self) -> bool:
        """May its first point lie ahead of the robot (a motion from wherever the robot is to point 0)?"""
        if self.approach is not None:
            return self.approach
        if self.raw is None:  # a plan that could not be decoded: its first point may lie ahead
            return self.undecoded and self.point_count > 0
        return self.raw.point_count > 0 and bool(self.raw.times[0] > 0)


def running(state: PlanState | None) -> tuple[PlanState, ...]:
    """The plans the robot may be running while `state` is the newest, newest first: state itself when it
    was judged; else state (the controller may have taken it) and those it may have kept instead (at most
    MAX_UNJUDGED_PLANS: a longer run of plans the watchdog cannot judge keeps the newest of them)."""
    if state is None:
        return ()
    may_run = (state,) if state.plan is not None else (state, *state.previous)[:MAX_UNJUDGED_PLANS]
    return tuple(dataclasses.replace(p, previous=()) for p in may_run)  # flat: no chain of older states kept


def same_plan(a: Plan | None, b: Plan) -> bool:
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


def unnamed_joints(record: PlanMessage, robot: RobotModel) -> list[str]:
    """Model joints the plan does not name (mimic followers excluded: they follow their leader)."""
    named = set(record.joint_names)
    return [n for n in robot.joint_names if n not in named and n not in robot.mimic]


@dataclass(frozen=True)
class JointStateSample:
    """The newest measured joint state: names, positions (and velocities) as received, measurement and receipt
    times."""

    names: tuple[str, ...]
    positions: np.ndarray
    stamp_ns: int
    received_ns: int
    velocities: np.ndarray | None = None  # NaN where not finite; None: the message carried none

    def velocities_for(self, joint_names: tuple[str, ...]) -> np.ndarray | None:
        """Velocities in the given joint order, None unless every one of them is measured (and finite)."""
        if self.velocities is None:
            return None
        idx, missing = name_order(self.names, joint_names)
        if missing:
            return None
        values = self.velocities[idx]
        return values if np.isfinite(values).all() else None

    def for_joints(self, joint_names: tuple[str, ...]) -> np.ndarray:
        """Positions in the given joint order; InputError naming the joints it lacks."""
        idx, missing = name_order(self.names, joint_names)
        if missing:
            raise InputError(f"joint_states lack the plan's joints {missing}")
        return self.positions[idx]

    def held_joints(self, record: PlanMessage, robot: RobotModel) -> dict[str, float]:
        """The measured positions of the model joints the plan does not name (a controller holds them there)."""
        measured = dict(zip(self.names, self.positions.tolist(), strict=True))
        return {n: measured[n] for n in unnamed_joints(record, robot) if n in measured}


@dataclass(eq=False)
class PathPrediction:
    """The newest nav_msgs/Path of one topic: checked on receipt, its age checked at every judgement."""

    topic: str
    received_ns: int
    size: np.ndarray  # (3,) width, height, depth
    stamps_ns: np.ndarray  # (S,) strictly increasing, > 0
    positions: np.ndarray  # (S, 3)
    error: str | None = None  # why it cannot be used: the watchdog fails safe while it is the newest
