"""The watchdog's cache: one robot sweep per plan, re-checked against every obstacle update.

This is the API the CLI, the bag replay and the ROS node share. Pure core: numpy only.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, cast

import numpy as np

from paci_watchdog.check import conservative, paper
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.obstacles import ObstaclePrediction
from paci_watchdog.core.plan import APPROACH, Plan
from paci_watchdog.core.settings import WatchdogSettings
from paci_watchdog.core.timing import Timing


@dataclass
class ObstacleVerdict:
    """What the switching logic needs about one obstacle; times on the plan's clock (s)."""

    id: str
    collision: bool
    first_collision_time: float | None
    at_risk_segments: list[int]
    min_separation: float | None  # None for the paper method, which has no distance
    detail: object = field(default=None, repr=False, compare=False)

    def to_json(self) -> dict:
        """The JSON fields (not `detail`: asdict would deep-copy its arrays on every verdict)."""
        separation = self.min_separation
        return {"id": self.id, "collision": self.collision, "first_collision_time": self.first_collision_time,
                "at_risk_segments": list(self.at_risk_segments),
                "min_separation": None if separation is None or not np.isfinite(separation) else separation}


@dataclass
class Verdict:
    """The judgement of a plan against a set of obstacles."""

    obstacles: list[ObstacleVerdict]
    method: str
    resolution: int
    check_ms: float

    @property
    def collision(self) -> bool:
        return any(o.collision for o in self.obstacles)

    @property
    def at_risk_segments(self) -> list[int]:
        return sorted({s for o in self.obstacles for s in o.at_risk_segments})

    @property
    def first_collision_time(self) -> float | None:
        times = [o.first_collision_time for o in self.obstacles if o.first_collision_time is not None]
        return min(times) if times else None

    @property
    def min_separation(self) -> float | None:
        values = [o.min_separation for o in self.obstacles if o.min_separation is not None]
        return min(values) if values else (None if self.method == "paper" else float("inf"))

    @property
    def closest_obstacle(self) -> str | None:
        ranked = [(o.min_separation, o.id) for o in self.obstacles if o.min_separation is not None]
        if ranked:
            return min(ranked)[1]
        hits = [(o.first_collision_time, o.id) for o in self.obstacles if o.first_collision_time is not None]
        return min(hits)[1] if hits else None


@dataclass
class SweepDrawing:
    """What RViz shows of a sweep, as arrays: the markers module turns it into messages."""

    robot_points: np.ndarray  # (P, 3)
    robot_times: np.ndarray  # (P,) plan clock
    robot_lines: bool  # True: consecutive pairs of robot_points are line segments (capsule axes)
    collision_points: np.ndarray  # (H, 3) where contact is possible


class Method(Protocol):
    """A collision method: build a sweep once per plan, check it against obstacles many times."""

    name: str

    def build(self, robot: RobotModel, plan: Plan, settings: WatchdogSettings) -> Any: ...

    def check(self, sweep: Any, obstacles: list[ObstaclePrediction], timing: Timing) -> list[ObstacleVerdict]: ...

    def resolution(self, sweep: Any) -> int: ...

    def drawing(self, sweep: Any, verdicts: list[ObstacleVerdict], max_points: int) -> SweepDrawing: ...


def thin(count: int, limit: int) -> slice:
    """Every k-th item so that at most `limit` remain: markers are for eyes, not for checking."""
    return slice(None, None, max(1, int(np.ceil(count / max(limit, 1)))))


class ConservativeMethod:
    """The default: capsules per slab, timing model, separating-plane lower bounds."""

    name = "conservative"

    def build(self, robot: RobotModel, plan: Plan, settings: WatchdogSettings) -> conservative.ConservativeSweep:
        return conservative.build_sweep(robot, plan, settings)

    def check(self, sweep: conservative.ConservativeSweep, obstacles: list[ObstaclePrediction],
              timing: Timing) -> list[ObstacleVerdict]:
        found = conservative.check_obstacles(sweep, obstacles, timing)
        return [ObstacleVerdict(o.id, v.collision, v.first_collision_time, v.at_risk_segments, v.min_separation, v)
                for o, v in zip(obstacles, found, strict=True)]

    def resolution(self, sweep: conservative.ConservativeSweep) -> int:
        return sweep.resolution

    def drawing(self, sweep: conservative.ConservativeSweep, verdicts: list[ObstacleVerdict],
                max_points: int) -> SweepDrawing:
        k = np.arange(sweep.a.shape[0])[thin(sweep.a.shape[0] * sweep.a.shape[1] * 2, max_points)]
        ends = np.stack([sweep.a[k], sweep.b[k]], axis=2).reshape(-1, 3)  # one line per capsule axis
        times = np.repeat(sweep.slab_start[k], 2 * sweep.a.shape[1])
        details = [cast(conservative.ConservativeVerdict, v.detail) for v in verdicts if v.collision]
        hits = [0.5 * (sweep.a[d.colliding_slab_index, d.colliding_capsules]
                       + sweep.b[d.colliding_slab_index, d.colliding_capsules]) for d in details]
        return SweepDrawing(ends, times, True, np.concatenate(hits) if hits else np.empty((0, 3)))


class PaperMethod:
    """The published method, for comparison: grid overlay, nominal timing only."""

    name = "paper"

    def build(self, robot: RobotModel, plan: Plan, settings: WatchdogSettings) -> paper.PaperSweep:
        return paper.build_robot_sweep(robot, plan, settings)

    def check(self, sweep: paper.PaperSweep, obstacles: list[ObstaclePrediction],
              timing: Timing) -> list[ObstacleVerdict]:
        results = []
        for o in obstacles:
            v = paper.check_obstacle(sweep, o, timing.now)
            results.append(ObstacleVerdict(o.id, v.collision, v.first_collision_time, v.at_risk_segments, None, v))
        return results

    def resolution(self, sweep: paper.PaperSweep) -> int:
        return len(sweep.pose_times)

    def drawing(self, sweep: paper.PaperSweep, verdicts: list[ObstacleVerdict], max_points: int) -> SweepDrawing:
        pts = sweep.points[thin(len(sweep.points), max_points)]
        points = [cast(paper.PaperVerdict, v.detail).colliding_points for v in verdicts if v.collision]
        hits = [p[thin(len(p), 500), :3] for p in points]
        return SweepDrawing(pts[:, :3], pts[:, 3], False, np.concatenate(hits) if hits else np.empty((0, 3)))


METHODS: dict[str, Method] = {"conservative": ConservativeMethod(), "paper": PaperMethod()}


class Watchdog:
    """Build the robot sweep once per plan; check it against any number of obstacle updates."""

    def __init__(self, robot: RobotModel, settings: WatchdogSettings | None = None) -> None:
        self.robot = robot
        self.settings = settings or WatchdogSettings()
        self.method: Method = METHODS[self.settings.method]
        self.plan: Plan | None = None
        self.sweep: Any = None
        self.sweep_ms = 0.0
        self._whole_window: Timing | None = None  # the default timing of check, made once per plan

    def set_plan(self, plan: Plan) -> None:
        """Replace the plan and build its sweep (the expensive step, once per plan)."""
        start = time.perf_counter()
        sweep = self.method.build(self.robot, plan, self.settings)
        self.plan, self.sweep = plan, sweep
        self._whole_window = Timing.whole_window(plan.window)
        self.sweep_ms = (time.perf_counter() - start) * 1e3

    def clear_plan(self) -> None:
        self.plan, self.sweep, self._whole_window = None, None, None

    @property
    def whole_window(self) -> Timing:
        """The default timing of `check` (and of the advice): the whole window on the nominal schedule."""
        if self._whole_window is None:
            raise InputError("no plan to check")
        return self._whole_window

    @property
    def resolution(self) -> int:
        return 0 if self.sweep is None else self.method.resolution(self.sweep)

    def check(self, obstacles: Iterable[ObstaclePrediction], timing: Timing | None = None) -> Verdict:
        """Judge the cached plan against the obstacles; timing: where the robot can be when (default:
        the whole window on the nominal schedule)."""
        if self.plan is None or self.sweep is None or self._whole_window is None:
            raise InputError("no plan to check")
        start = time.perf_counter()
        results = self.method.check(self.sweep, list(obstacles), timing or self._whole_window)
        return Verdict(results, self.settings.method, self.method.resolution(self.sweep),
                       (time.perf_counter() - start) * 1e3)

    def drawing(self, verdict: Verdict | None, max_points: int = 4000) -> SweepDrawing | None:
        if self.sweep is None:
            return None
        return self.method.drawing(self.sweep, verdict.obstacles if verdict else [], max_points)


def all_segments(count_points: int, approach: bool = False) -> list[int]:
    """Every segment index of a plan with count_points points (for plans that could not be parsed)."""
    return ([APPROACH] if approach else []) + list(range(max(count_points - 1, 0)))


def judge(robot: RobotModel, plan: Plan, obstacles: Sequence[ObstaclePrediction],
          settings: WatchdogSettings | None = None) -> tuple[Verdict, float]:
    """One-shot helper: build a sweep and check it; returns the verdict and the sweep time (ms)."""
    dog = Watchdog(robot, settings)
    dog.set_plan(plan)
    return dog.check(obstacles), dog.sweep_ms


def segments_text(segments: list[int]) -> str:
    """Compact ranges for people: [3, 4, 5, 9] -> '3-5,9'; the approach (-1) stands alone: [-1, 0, 1] -> '-1,0-1'
    (a range '-1-1' would read as minus one to minus one)."""
    if not segments:
        return "-"
    if segments[0] < 0 and len(segments) > 1:
        return f"{segments[0]},{segments_text(segments[1:])}"
    parts, start, prev = [], segments[0], segments[0]
    for s in [*segments[1:], None]:
        if s is not None and s == prev + 1:
            prev = s
            continue
        parts.append(f"{start}-{prev}" if prev != start else f"{start}")
        if s is not None:
            start = prev = s
    return ",".join(parts)
