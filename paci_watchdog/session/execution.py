"""Where the robot can be in its plan: timing from joint_states (or the nominal schedule), and the
segments it may still move through, which the fail-safe flags."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

import numpy as np

from paci_watchdog.check.watchdog import ObstacleVerdict, Verdict, Watchdog, all_segments
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.obstacles import ObstaclePrediction
from paci_watchdog.core.plan import APPROACH
from paci_watchdog.core.progress import Progress
from paci_watchdog.core.settings import SessionConfig
from paci_watchdog.core.timing import Timing
from paci_watchdog.session import freshness
from paci_watchdog.session.plans import START_STATE_TOLERANCE
from paci_watchdog.session.state import JointStateSample, PlanState

# a plan whose bytes do not even say how many points it has: segments -1 (the approach) to this - 1 are flagged,
# so that at_risk_segments is never the empty list ("clear") for a plan the robot may be running
UNREADABLE_PLAN_SEGMENTS = 1000


def timing(state: PlanState, sample: JointStateSample | None, sample_error: str | None, now_ns: int,
           cfg: SessionConfig) -> tuple[Timing, dict[str, str]]:
    """Where the robot can be in its plan from now on: from joint_states when they arrive, else the
    nominal schedule. InputError when the robot's execution cannot be trusted (fail safe)."""
    plan = state.plan
    if plan is None or state.tracker is None:  # judge() times only a plan that was built
        raise InputError("no valid plan to time")
    t_now = state.plan_time(now_ns)
    if sample_error:
        raise InputError(sample_error)
    if sample is None:
        if cfg.require_joint_states:
            raise InputError("no joint_states yet (require_joint_states is true)")
        return Timing.nominal(t_now, plan.window), {"timing": "nominal (no joint_states)"}
    measured_at = freshness.check_joint_states(sample, state.start_ns, now_ns, cfg)
    at, positions = min(measured_at, t_now), sample.for_joints(plan.joint_names)
    progress: Progress = state.tracker.update(at, positions, cfg.tracking_tolerance)
    alternate = state.alternate
    if alternate is not None:  # the approach from the other start: the robot may be following either
        other = alternate.tracker.update(at, positions, cfg.tracking_tolerance)
        alternate.following = other.tracking
        progress = _either(progress, other)
    values = {"timing": "measured (joint_states)", "progress (s)": f"{progress.lo:.3f}..{progress.hi:.3f}",
              "progress rate": "n/a" if progress.rate is None else f"{progress.rate:.2f}",
              "tracking error": f"{progress.error:.4f} ({progress.worst_joint})"}
    if not progress.tracking:
        raise InputError(f"the robot is not following the plan: joint '{progress.worst_joint}' is "
                         f"{progress.error:.3f} from every pose it can have reached (plan times "
                         f"{progress.searched[0]:.2f}..{progress.searched[1]:.2f} s; tracking_tolerance "
                         f"{cfg.tracking_tolerance})")
    result = Timing(t_now, progress.lo, progress.hi, cfg.min_speed_scale, cfg.timing_tolerance, progress.at,
                    at_start=_at_start(state, positions))
    values["lag behind schedule (s)"] = f"{result.lag(plan.window[0]):.3f}"
    return result, values


def _at_start(state: PlanState, positions: np.ndarray) -> bool:
    """Is the robot measured at the pose of the window's start of either approach (within START_STATE_TOLERANCE)?
    Then it waits for the stamp and keeps the schedule's lead: the tracker's progress_hi lies a sample step past
    w0 even for a robot at rest there, which would otherwise read as running the plan early (Timing)."""
    trackers = [state.tracker, None if state.alternate is None else state.alternate.tracker]
    return any(t is not None and np.abs(positions - t.poses[0]).max(initial=0.0) <= START_STATE_TOLERANCE
               for t in trackers)


def _either(main: Progress, other: Progress) -> Progress:
    """The progress on a plan whose approach may start from two states: the span of the approaches the robot
    follows (within tracking_tolerance), else the closer miss (reported as not following)."""
    if main.tracking and other.tracking:
        best = main if main.error <= other.error else other
        return Progress(main.at, min(main.lo, other.lo), max(main.hi, other.hi),
                        (min(main.searched[0], other.searched[0]), max(main.searched[1], other.searched[1])),
                        best.error, best.worst_joint, True, main.rate if main.rate is not None else other.rate)
    if other.tracking or (not main.tracking and other.error < main.error):
        return other
    return main


def check(state: PlanState, watchdog: Watchdog, obstacles: Iterable[ObstaclePrediction], timing: Timing) -> Verdict:
    """The plan's verdict, joined with that of its approach from the other start state when there is one and the
    robot may be following it (not measured, or measured within tracking_tolerance of it): the union is flagged."""
    obstacles = list(obstacles)
    verdict = watchdog.check(obstacles, timing)
    alternate = state.alternate
    if alternate is not None and not (timing.measured and not alternate.following) and (
            timing.progress_lo - timing.tolerance < alternate.plan.window[1]):  # else its approach is behind the robot
        verdict = joined(verdict, alternate.watchdog.check(obstacles, timing))
    plan = watchdog.plan
    if plan is None:
        return from_knot(verdict, None)
    # remaining_segments(t)[0] without listing every remaining segment (a tenth of the node's work per message)
    piece = int(plan.piece_at(np.array([timing.progress_lo - timing.tolerance]))[0])
    return from_knot(verdict, int(plan.piece_segment[piece]))


def from_knot(verdict: Verdict, first: int | None) -> Verdict:
    """At a point's time the robot is in the segment that starts there (as the controller reports it): a slab that
    ends exactly where the executed part ends can still be occupied at that instant, but its segment is done, so
    what it flags is the first remaining segment's (the same pose: point i ends segment i - 1 and starts i)."""
    if first is None or all(not o.at_risk_segments or o.at_risk_segments[0] >= first for o in verdict.obstacles):
        return verdict
    moved = [dataclasses.replace(o, at_risk_segments=sorted({max(s, first) for s in o.at_risk_segments}))
             for o in verdict.obstacles]
    return dataclasses.replace(verdict, obstacles=moved)


def joined(verdict: Verdict, other: Verdict) -> Verdict:
    """Per obstacle the union of two verdicts: colliding if either is, the earlier first collision, every segment
    at risk in either, the smaller separation; the detail (drawn) is the first verdict's."""
    extra = {o.id: o for o in other.obstacles}
    merged = []
    for o in verdict.obstacles:
        b = extra.pop(o.id, None)
        if b is None:
            merged.append(o)
            continue
        times = [t for t in (o.first_collision_time, b.first_collision_time) if t is not None]
        separations = [s for s in (o.min_separation, b.min_separation) if s is not None]
        merged.append(ObstacleVerdict(o.id, o.collision or b.collision, min(times) if times else None,
                                      sorted({*o.at_risk_segments, *b.at_risk_segments}),
                                      min(separations) if separations else None, o.detail))
    merged.extend(extra.values())
    return Verdict(merged, verdict.method, verdict.resolution, verdict.check_ms + other.check_ms)


def unchecked_approach(state: PlanState, timing: Timing) -> bool:
    """A plan whose first point is in the future moves from wherever the robot is: without that
    start state its approach is unknown, so it is flagged until its time has passed."""
    plan = state.plan
    if plan is None:
        return True  # nothing to tell: flag it
    return (not plan.has_approach and plan.times[0] > 0 and timing.now < plan.times[0]
            and state.initial_positions is None and state.commanded_start is None)


def unexecuted_segments(state: PlanState, now_ns: int, cfg: SessionConfig, measured: bool) -> list[int]:
    """The segments of one plan the robot may still move through. measured: the robot's progress is measured
    (joint_states arrived, were refused, or are required)."""
    if state.plan is None:
        if state.undecoded and not state.point_count:
            return all_segments(UNREADABLE_PLAN_SEGMENTS + 1, approach=True)
        # a lone point is a motion even at time 0: the controller goes there from wherever the robot is
        return all_segments(state.point_count, approach=state.may_approach() or state.point_count == 1)
    progress = state.tracker.last if state.tracker is not None else None
    if progress is not None:
        executed_to = progress.lo - cfg.timing_tolerance
    elif measured:
        # the robot's progress is measured, but not on this plan yet (a rebuilt sweep, states refused
        # or off the plan): it may be anywhere behind schedule, never judged by the nominal one
        executed_to = state.plan.window[0]
    else:
        executed_to = state.plan_time(now_ns)  # no joint_states: the nominal schedule, as judged
    segments = state.plan.remaining_segments(executed_to)
    if unchecked_approach(state, Timing.nominal(state.plan_time(now_ns), state.plan.window)):
        segments = [APPROACH, *segments]
    return segments


def flagged_segments(state: PlanState | None, now_ns: int, cfg: SessionConfig, measured: bool) -> list[int]:
    """What the fail-safe flags: every segment not yet executed (all of them when the plan is unreadable; -1
    without a plan), and those of the plans running before it when this one could not be judged."""
    if state is None:  # the motion to whatever plan comes (an empty list would read as clear)
        return [APPROACH]
    segments = unexecuted_segments(state, now_ns, cfg, measured)
    if state.plan is None and state.previous:
        segments = sorted({*segments, *(s for p in state.previous
                                        for s in unexecuted_segments(p, now_ns, cfg, measured))})
    return segments
