"""An obstacle snapshot as the session keeps it: pure numpy, times still absolute until a plan anchors them.

The ROS edge builds it from a MarkerArray (ros/marker_decode.py); the session checks its age and lead
(session/freshness.py) and anchors it on the current plan's clock for every check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from paci_watchdog.core.limits import MAX_LENGTH
from paci_watchdog.core.obstacles import ObstaclePrediction, make_obstacle


class StampLimits(NamedTuple):
    """A snapshot's extreme stamps (ns), each as (stamp, obstacle id); None without obstacles. Each obstacle's
    prediction must be current, not just one of them: the stalest newest step, and the first steps' range."""

    stalest: tuple[int, str] | None  # the obstacle whose newest step is the oldest
    earliest_start: tuple[int, str] | None  # whose first step is the oldest (a clock behind the watchdog's)
    latest_start: tuple[int, str] | None  # whose first step lies furthest ahead (a clock ahead)
    newest: tuple[int, str] | None  # the newest step of all


class Anchoring(NamedTuple):
    """What anchoring a snapshot on a plan's clock needs, found once per snapshot (ObstacleSnapshot.anchored)."""

    stamps: np.ndarray  # (R,) int64 every step's stamp, obstacle after obstacle
    follows: np.ndarray | None  # (R-1,) bool: step i+1 is the same obstacle's as step i (None: one obstacle)
    largest: list  # per obstacle [depth, width, height], the scalar size containing every step
    accepted: bool  # make_obstacle accepts every obstacle whatever the plan's start (False: ask it)
    strict: bool  # each obstacle's stamps are known to increase (validated on decoding)


@dataclass(frozen=True, eq=False)
class MarkerObstacle:
    """One obstacle of a snapshot: its steps in stamp order, times still absolute (ns)."""

    id: str
    stamps_ns: np.ndarray  # (S,) int64, strictly increasing, > 0
    positions: np.ndarray  # (S, 3) centroids
    extents: np.ndarray  # (S, 3) full depth, width, height per step, containing shapes already applied
    roll: float  # rad about the direction of motion, one per obstacle (the core's model)
    growth_rate: float | None  # from the markers' text; None: the node's parameter

    @property
    def largest_extents(self) -> np.ndarray:
        return self.extents.max(axis=0)


@dataclass
class ObstacleSnapshot:
    """Obstacle predictions from one MarkerArray, times still absolute (ns) until a plan anchors them."""

    obstacles: list[MarkerObstacle] = field(default_factory=list)
    delete_all: bool = False
    ignored_types: set[int] = field(default_factory=set)

    def stamp_limits(self) -> StampLimits:
        """The snapshot's extreme stamps, each with its obstacle's id (None without obstacles), found in one
        pass and kept: every check of this snapshot asks (age, clocks, anchoring)."""
        if self._limits is None:
            obs = self.obstacles
            if not obs:
                self._limits = StampLimits(None, None, None, None)
            else:
                firsts = [(int(o.stamps_ns[0]), o.id) for o in obs]
                lasts = [(int(o.stamps_ns[-1]), o.id) for o in obs]
                self._limits = StampLimits(min(lasts), min(firsts), max(firsts), max(lasts))
        return self._limits

    _limits: StampLimits | None = field(default=None, init=False, repr=False, compare=False)
    # what every anchoring needs (set by obstacles_from_markers, else found from the obstacles on first use)
    anchoring: Anchoring | None = field(default=None, init=False, repr=False, compare=False)

    def _anchoring(self) -> Anchoring | None:
        if self.anchoring is None:
            self.anchoring = self._find_anchoring()
        return self.anchoring

    def _find_anchoring(self) -> Anchoring | None:
        """All stamps, where an obstacle's next stamp follows, the scalar sizes (depth, width, height), and
        whether make_obstacle accepts every obstacle whatever the plan's start (None: ask it); the stamps'
        order is not known here (it is checked on anchoring)."""
        obs = self.obstacles
        if not obs or not all(o.stamps_ns.ndim == 1 and len(o.stamps_ns) and o.positions.dtype == o.extents.dtype
                              == np.float64 and o.positions.shape == o.extents.shape == (len(o.stamps_ns), 3)
                              for o in obs):
            return None
        stamps = np.concatenate([o.stamps_ns for o in obs])
        ends = np.cumsum([len(o.stamps_ns) for o in obs])
        follows = np.ones(len(stamps) - 1, dtype=bool)
        follows[ends[:-1] - 1] = False
        largest = np.array([o.extents.max(axis=0) for o in obs])
        extents = np.concatenate([o.extents for o in obs])
        accepted = bool((largest > 0).all() and (largest <= MAX_LENGTH).all()  # NaN fails both
                        and (np.abs(np.concatenate([o.positions for o in obs])) <= MAX_LENGTH).all()
                        and (extents > 0).all() and (extents <= MAX_LENGTH).all()
                        and all(math.isfinite(o.roll) for o in obs))
        return Anchoring(stamps, follows, largest.tolist(), accepted, False)

    def _times_increase(self, anchoring: Anchoring, plan_start_ns: int) -> bool:
        """Do stamps known to increase (by >= 1 ns) still increase once on the plan's clock in seconds? Surely
        when every stamp is within 2**50 ns (13 days) of the plan's start: the integers convert exactly and
        rounding (x 1e-9) moves each by at most 1/8 ns of seconds. Else the times are compared (anchored)."""
        if not anchoring.strict:
            return False
        limits = self.stamp_limits()
        if limits.earliest_start is None or limits.newest is None:
            return True
        return max(limits.newest[0] - plan_start_ns, plan_start_ns - limits.earliest_start[0]) < 2 ** 50

    def anchored(self, plan_start_ns: int, growth_rate: float) -> list[ObstaclePrediction]:
        """Predictions on the plan's clock (seconds from the plan's start), extents per step.

        What make_obstacle gives (and raises): checked for all obstacles at once, and built directly when
        they pass (the markers were validated on receipt; only the times depend on the plan)."""
        anchoring = self._anchoring()
        rates = [growth_rate if o.growth_rate is None else max(o.growth_rate, 0.0) for o in self.obstacles]
        if anchoring is not None and anchoring.accepted and all(math.isfinite(r) and r >= 0 for r in rates):
            stamps, follows, largest = anchoring.stamps, anchoring.follows, anchoring.largest
            times = (stamps - plan_start_ns) * 1e-9  # finite: from integers
            if self._times_increase(anchoring, plan_start_ns) or _steps_positive(times, follows):
                out, at = [], 0
                for o, (depth, width, height), rate in zip(self.obstacles, largest, rates, strict=True):
                    count = len(o.stamps_ns)
                    out.append(ObstaclePrediction(o.id, width, height, depth, times[at:at + count], o.positions,
                                                  float(rate), float(o.roll), o.extents))
                    at += count
                return out
        out = []
        for o, rate in zip(self.obstacles, rates, strict=True):
            depth, width, height = o.largest_extents  # the scalar size: containing every step
            out.append(make_obstacle(o.id, width, height, depth, (o.stamps_ns - plan_start_ns) * 1e-9, o.positions,
                                     rate, o.roll, extents=o.extents))
        return out


def _steps_positive(times: np.ndarray, follows: np.ndarray | None) -> bool:
    """Does each obstacle's next time follow its last (times strictly increasing, unless the plan is so far
    away that they round to the same)?"""
    steps = np.diff(times)
    if follows is not None:
        steps = steps[follows]
    return not len(steps) or bool(steps.min() > 0)

