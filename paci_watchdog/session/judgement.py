"""One check's outcome, the record every output is built from, and the diagnostics it describes."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

from paci_watchdog.check.advice import NO_SAFE_SCALE
from paci_watchdog.check.watchdog import SweepDrawing, Verdict, segments_text
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.obstacles import ObstaclePrediction
from paci_watchdog.core.plan import APPROACH
from paci_watchdog.core.settings import SessionConfig
from paci_watchdog.session.records import stamp_text
from paci_watchdog.session.state import PlanState, unnamed_joints

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels

Values = dict[str, str]


class Judgement:
    """What is published for one check, computed once so every output agrees.

    Its diagnostics key-values are described when first read (`values`), not before the verdict leaves: the
    node publishes the at-risk segments first and /diagnostics is due at most once a second while nothing
    changes. What they show is taken when judged (Facts); `extra` holds what the node adds."""

    def __init__(self, level: int, message: str, at_risk_segments: list[int], time_to_collision: float,
                 min_separation: float, values: Values | Callable[[], Values], verdict: Verdict | None = None,
                 obstacles: list[ObstaclePrediction] | None = None) -> None:
        self.level, self.message, self.at_risk_segments = level, message, at_risk_segments
        self.time_to_collision, self.min_separation = time_to_collision, min_separation
        self.verdict, self.obstacles = verdict, [] if obstacles is None else obstacles
        self.extra: Values = {}
        # the safe speed scale and why, computed when first read (session/advice.py sets it after the check, so
        # the verdict leaves first); until set: -1, fail safe, with this judgement's message
        self.speed_advice: Callable[[], tuple[float, str]] = lambda: (NO_SAFE_SCALE, message)
        self._speed: tuple[float, str] | None = None
        self.advice_on = True  # speed_advice: the session sets it; off, the diagnostics carry no advice
        self._describe: Callable[[], Values] | None = None if isinstance(values, dict) else values
        self._values: Values | None = values if isinstance(values, dict) else None

    @property
    def values(self) -> Values:
        """The diagnostics key-values, with the node's `extra` (described once, on first read)."""
        if self._values is None:
            assert self._describe is not None
            self._values = self._describe()
        if self.advice_on and "safe speed scale" not in self._values:
            scale, reason = self.speed
            self._values["safe speed scale"] = f"{scale:g}" if scale != NO_SAFE_SCALE else f"{scale:g} ({reason})"
        if self.extra:
            self._values.update(self.extra)
            self.extra = {}
        return self._values

    @property
    def speed(self) -> tuple[float, str]:
        """The safe speed scale (-1: none is clear, or the watchdog cannot judge) and why, in one line."""
        if self._speed is None:
            self._speed = self.speed_advice()
        return self._speed

    @property
    def safe_speed_scale(self) -> float:
        return self.speed[0]

    def __repr__(self) -> str:
        return (f"Judgement(level={self.level}, message={self.message!r}, at_risk_segments={self.at_risk_segments}, "
                f"time_to_collision={self.time_to_collision}, min_separation={self.min_separation})")


class Drawn(NamedTuple):
    """What the markers of one judgement show: the sweep drawing, the obstacles, in which frame, over which
    window of the plan (ros/markers.py draws them)."""

    drawing: SweepDrawing | None
    obstacles: list[ObstaclePrediction]
    frame: str
    window: tuple[float, float]


class Facts(NamedTuple):
    """What a judgement's diagnostics show that may change before they are described (describe)."""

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


def describe(state: PlanState | None, segments: list[int], facts: Facts) -> Values:
    """The diagnostics key-values every judgement shows: the plan, what is flagged, the method, the model,
    the counts, and every input ignored (said, never silently dropped)."""
    config, robot, held_joints = facts.config, facts.robot, facts.held_joints
    values = {"plan stamp": stamp_text(state.start_ns) if state else "none",
              "at-risk segments": ",".join(map(str, segments)) or "none",
              "method": config.settings.method,
              "resolution": str(facts.resolution),
              "planning frame": facts.frame,
              "robot": robot.name,
              "plans received": str(facts.plans),
              "predictions received": str(facts.predictions),
              "joint_states received": str(facts.joint_states)}
    if state is not None and state.raw is not None and (unnamed := unnamed_joints(state.raw, robot)):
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


def of_verdict(verdict: Verdict, obstacles: list[ObstaclePrediction], t_now: float, approach_start: float | None,
               values: Callable[[list[int], Callable[[], Values]], Callable[[], Values]]) -> Judgement:
    """The judgement of a check: WARN on a predicted collision, or while the approach is not checked
    (approach_start: when the plan's first point is due, None when its approach is checked); else clear.
    values(segments, more): the diagnostics of these segments, with `more` after the common ones."""
    segments = verdict.at_risk_segments
    first = verdict.first_collision_time
    ttc = max(first - t_now, 0.0) if first is not None else math.inf
    separation = verdict.min_separation
    separation = math.inf if separation is None else float(separation)
    if approach_start is not None:
        segments = sorted({APPROACH, *segments})
        ttc = min(ttc, max(approach_start - t_now, 0.0))
    described = values(segments, lambda: {
        "time to first collision (s)": f"{ttc:.3f}", "min separation (m)": f"{separation:.3f}",
        "closest obstacle": verdict.closest_obstacle or "none", "obstacles": str(len(obstacles))})
    if approach_start is not None:
        return Judgement(WARN, "approach (segment -1) not checked: the robot's start state is unknown "
                         "(no joint_states when the plan arrived)", segments, ttc, separation, described, verdict,
                         obstacles)
    if verdict.collision:
        hit = min((o for o in verdict.obstacles if o.collision),
                  key=lambda o: math.inf if o.first_collision_time is None else o.first_collision_time)
        message = f"collision predicted with '{hit.id}' in {ttc:.2f} s on segments {segments_text(segments)}"
        return Judgement(WARN, message, segments, ttc, separation, described, verdict, obstacles)
    message = "clear" if obstacles else "clear (no obstacle predictions)"
    return Judgement(OK, message, [], math.inf, separation, described, verdict, obstacles)
