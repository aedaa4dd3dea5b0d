"""The watchdog's cache: one robot sweep per plan, re-checked against every obstacle update.

This is the API the CLI, the bag replay and the ROS node share. Pure core: numpy only.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from . import conservative, paper
from .errors import InputError
from .model import RobotModel
from .obstacles import ObstaclePrediction
from .plan import Plan
from .settings import WatchdogSettings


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
        ranked = [o for o in self.obstacles if o.min_separation is not None]
        if ranked:
            return min(ranked, key=lambda o: o.min_separation).id
        hits = [o for o in self.obstacles if o.first_collision_time is not None]
        return min(hits, key=lambda o: o.first_collision_time).id if hits else None


class Watchdog:
    """Build the robot sweep once per plan; check it against any number of obstacle updates."""

    def __init__(self, robot: RobotModel, settings: WatchdogSettings | None = None) -> None:
        self.robot = robot
        self.settings = settings or WatchdogSettings()
        self.plan: Plan | None = None
        self.sweep: paper.PaperSweep | conservative.ConservativeSweep | None = None
        self.sweep_ms = 0.0

    def set_plan(self, plan: Plan) -> None:
        """Replace the plan and build its sweep (the expensive step, once per plan)."""
        start = time.perf_counter()
        if self.settings.method == "paper":
            sweep = paper.build_robot_sweep(self.robot, plan, self.settings)
        else:
            sweep = conservative.build_sweep(self.robot, plan, self.settings)
        self.plan, self.sweep = plan, sweep
        self.sweep_ms = (time.perf_counter() - start) * 1e3

    def clear_plan(self) -> None:
        self.plan, self.sweep = None, None

    @property
    def resolution(self) -> int:
        if self.sweep is None:
            return 0
        if isinstance(self.sweep, paper.PaperSweep):
            return len(self.sweep.pose_times)
        return self.sweep.resolution

    def check(self, obstacles: Iterable[ObstaclePrediction], t_from: float = -np.inf) -> Verdict:
        """Judge the cached plan from t_from (plan clock) to its end against the obstacles."""
        if self.plan is None or self.sweep is None:
            raise InputError("no plan to check")
        start = time.perf_counter()
        obstacles = list(obstacles)
        if isinstance(self.sweep, paper.PaperSweep):
            results = []
            for o in obstacles:
                v = paper.check_obstacle(self.sweep, o, t_from)
                results.append(ObstacleVerdict(o.id, v.collision, v.first_collision_time, v.at_risk_segments, None, v))
        else:
            found = conservative.check_obstacles(self.sweep, self.plan, obstacles, t_from)
            results = [ObstacleVerdict(o.id, v.collision, v.first_collision_time, v.at_risk_segments,
                                       v.min_separation, v) for o, v in zip(obstacles, found, strict=True)]
        return Verdict(results, self.settings.method, self.resolution, (time.perf_counter() - start) * 1e3)


def remaining_segments(plan: Plan, t_from: float) -> list[int]:
    """Segments not yet fully executed at t_from: what fail-safe flags when the plan cannot be judged."""
    first = int(np.clip(np.searchsorted(plan.times, t_from, side="right") - 1, 0, plan.segment_count - 1))
    return list(range(first, plan.segment_count))


def all_segments(count_points: int, t_index: int = 0) -> list[int]:
    """All segment indices from t_index of a plan with count_points points (for unparsable plans)."""
    return list(range(max(t_index, 0), max(count_points - 1, 0)))


def judge(robot: RobotModel, plan: Plan, obstacles: Sequence[ObstaclePrediction],
          settings: WatchdogSettings | None = None) -> tuple[Verdict, float]:
    """One-shot helper: build a sweep and check it; returns the verdict and the sweep time (ms)."""
    dog = Watchdog(robot, settings)
    dog.set_plan(plan)
    return dog.check(obstacles), dog.sweep_ms


def segments_text(segments: list[int]) -> str:
    """Compact ranges for people: [3, 4, 5, 9] -> '3-5,9'."""
    if not segments:
        return "-"
    parts, start, prev = [], segments[0], segments[0]
    for s in [*segments[1:], None]:
        if s is not None and s == prev + 1:
            prev = s
            continue
        parts.append(f"{start}-{prev}" if prev != start else f"{start}")
        if s is not None:
            start = prev = s
    return ",".join(parts)
