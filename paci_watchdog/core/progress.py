"""Where the robot is in its plan, from its measured joint state (pure core).

The measured state is compared with the plan's poses sampled densely along the controller's
polynomials. The search runs forward from the last progress and no further ahead than the
robot could have gone since (never faster than planned, plus a margin; at first from the window's
start to the schedule plus the margin), so a path that revisits a pose is not mistaken for its
later visit, and a robot elsewhere (or far ahead of its schedule) is not tracking the plan. The
result is an interval of plan times: a robot standing where the plan dwells matches the whole dwell.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from paci_watchdog.core.plan import Plan

SAMPLE_STEP = 0.01  # s between the plan poses the measured state is compared with
MAX_SAMPLES = 1_000_000  # at most (a plan over 10 000 s is sampled more coarsely: memory stays bounded)
RATE_WINDOW = 0.5  # s of history the progress rate is measured over


@dataclass(frozen=True)
class Progress:
    """One estimate: plan times [lo, hi] consistent with the state measured at plan time `at`."""

    at: float
    lo: float
    hi: float
    searched: tuple[float, float]  # the plan times the robot could have reached: where it was looked for
    error: float  # largest per-joint distance (rad or m) to the best-matching pose
    worst_joint: str
    tracking: bool  # error within tracking_tolerance
    rate: float | None  # plan seconds per second over the last RATE_WINDOW (None: too little history)


class ProgressTracker:
    """Follows one plan's execution from measured joint states (plan joint order)."""

    def __init__(self, plan: Plan, coordinates: np.ndarray, ahead_margin: float = 0.5) -> None:
        start, end = plan.window
        count = min(max(int(np.ceil((end - start) / SAMPLE_STEP)), 1), MAX_SAMPLES) + 1
        self.times = np.linspace(start, end, count)
        self.step = float(self.times[1] - self.times[0]) if count > 1 else 0.0
        self.coordinates = coordinates  # the plan's joints in the model's configuration
        self.poses = plan.positions_at(self.times)[:, coordinates]  # (P, J) plan-joint values
        self.joint_names = plan.joint_names
        self.window = (start, end)
        self.ahead_margin = ahead_margin
        self.last: Progress | None = None
        self.history: deque[tuple[float, float]] = deque()

    def update(self, at: float, measured: np.ndarray, tolerance: float) -> Progress:
        """The progress at plan time `at` of the measured positions (J,), plan joint order."""
        start, end = self.window
        if self.last is None:
            lo_t, hi_t = start, max(at, start) + self.ahead_margin
        else:
            lo_t = self.last.lo - self.step
            hi_t = self.last.hi + max(at - self.last.at, 0.0) + self.ahead_margin
        first = int(np.searchsorted(self.times, lo_t, side="left"))
        last = int(np.searchsorted(self.times, hi_t, side="right"))
        first, last = min(max(first, 0), len(self.times) - 1), max(last, first + 1)
        deviation = np.abs(self.poses[first:last] - measured[None, :])  # (W, J)
        error = deviation.max(axis=1)
        best = int(np.argmin(error))
        best_error = float(error[best])
        # the contiguous run of samples about as close as the best (a dwell matches all of it)
        slack = best_error + self._pose_step(first, last) + 1e-6
        close = error <= slack
        run_lo = best - int(np.argmin(close[best::-1])) + 1 if not close[: best + 1].all() else 0
        run_hi = best + int(np.argmin(close[best:])) - 1 if not close[best:].all() else len(close) - 1
        lo = max(float(self.times[first + run_lo]) - self.step, start)
        hi = min(float(self.times[first + run_hi]) + self.step, end)
        worst = self.joint_names[int(np.argmax(deviation[best]))] if deviation.shape[1] else ""
        tracking = best_error <= tolerance
        rate = self._rate(at, 0.5 * (lo + hi)) if tracking else None
        searched = (float(self.times[first]), float(self.times[last - 1]))
        progress = Progress(at, lo, hi, searched, best_error, worst, tracking, rate)
        if tracking:
            self.last = progress
        return progress

    def _pose_step(self, first: int, last: int) -> float:
        """Largest per-joint change between consecutive samples in the window: the matching slack."""
        if last - first < 2:
            return 0.0
        return float(np.abs(np.diff(self.poses[first:last], axis=0)).max())

    def _rate(self, at: float, middle: float) -> float | None:
        self.history.append((at, middle))
        while self.history and self.history[0][0] < at - RATE_WINDOW:
            self.history.popleft()
        t0, m0 = self.history[0]
        return (middle - m0) / (at - t0) if at - t0 > 0.05 else None
