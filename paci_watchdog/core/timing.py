"""Where in its plan the robot can be at each future instant: the timing model of a check.

A controller does not run a plan exactly on time: it starts late, runs slower under speed scaling,
lags under load. From the measured progress [progress_lo, progress_hi] (plan time the measured
state corresponds to, at `now`), the model bounds the plan time tau(t) at every later instant t
(all on the plan clock, seconds; 0 = the plan's header.stamp):

* never faster than planned, and never more than `tolerance` ahead of the schedule, where the
  schedule is tau = max(window start, t) (a robot measured ahead keeps that lead, no more; measured
  at m, lead = progress_hi - max(w0, m), but progress_hi - m when measured before the window's
  start already past w0: the robot runs the plan early while the schedule stands at w0; one measured at
  w0's pose, `at_start`, is not past it, whatever the progress interval's last sample step says):
      tau(t) <= min(progress_hi + (t - m), max(w0, t) + lead) + tolerance
* never slower than `min_speed_scale` (lowered to the speed scale a controller is known to apply,
  `at_least`) once it may move (from now, or the window's start if later),
  and at most `tolerance` behind the measured progress:
      tau(t) >= progress_lo - tolerance + min_speed_scale * max(0, t - max(now, w0))

Without a measurement the nominal model is the plan itself: progress = now, speed 1, tolerance 0.
A robot slab of plan times [a, b] can then be occupied only at wall times [lo, hi] (never before
the check nor before the window starts), which is what the conservative check sweeps the
obstacles over.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Timing:
    """The bounds on plan time of one check (plan clock, s)."""

    now: float  # the check's time: nothing earlier is reported
    progress_lo: float
    progress_hi: float
    min_speed_scale: float = 1.0
    tolerance: float = 0.0
    measured_at: float | None = None  # when the progress was measured (joint_states); None: nominal, at now
    # measured at the pose of the window's start (a robot waiting for the stamp): not running the plan early, though
    # progress_hi lies past w0 (the progress interval reaches a sample step beyond the pose it matched)
    at_start: bool = False

    @property
    def measured(self) -> bool:
        return self.measured_at is not None

    @staticmethod
    def nominal(now: float, window: tuple[float, float]) -> Timing:
        """The robot exactly on schedule: at plan time now (its first pose before the window)."""
        progress = min(max(float(now), float(window[0])), float(window[1]))  # scalar: np.clip costs 8 us
        return Timing(float(now), progress, progress)

    @staticmethod
    def whole_window(window: tuple[float, float]) -> Timing:
        """Offline: judge the whole window on the nominal schedule."""
        return Timing.nominal(window[0], window)

    def at_least(self, speed: float) -> Timing:
        """This model with its lower speed bound at most `speed` (the speed scale a controller applies: a robot
        run at 0.25 breaks a min_speed_scale of 0.5); never raised, and the upper bound stays the plan's speed."""
        if not speed < self.min_speed_scale:
            return self
        return dataclasses.replace(self, min_speed_scale=max(float(speed), 0.0))

    def occupancy_terms(self, window_start: float) -> tuple[float, ...]:
        """The constants of `occupancy` for this check: (m, lead, tolerance, w0, progress_lo, progress_hi,
        speed, floor), m the measurement time, floor the earliest wall time judged. The compiled check
        (kernels.py) evaluates the same formula from them. Python numbers: the kernel's wrapper packs them
        with the obstacles' into one array."""
        w0 = float(window_start)
        measured_at = self.measured_at
        m = self.now if measured_at is None else measured_at
        # the lead over the schedule max(w0, t). Measured before the window's start already past w0, the robot is
        # running the plan early (a controller that started it on receipt) and keeps gaining on a schedule that
        # stands at w0 until the stamp: its lead is progress - m, not progress - w0
        progress = self.progress_hi
        lead = progress - m if m < w0 < progress and not self.at_start else max(0.0, progress - max(w0, m))
        # nominal: the plan's window only (before it the robot is not executing it); measured: from now, since a
        # controller may start moving before the stamp (the Jazzy JTC interpolates from receipt)
        floor = self.now if measured_at is not None else max(self.now, w0)
        return (float(m), float(lead), float(self.tolerance), w0, float(self.progress_lo), float(self.progress_hi),
                float(max(self.min_speed_scale, 1e-9)), float(floor))

    def occupancy(self, slab_start: np.ndarray, slab_end: np.ndarray,
                  window_start: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Wall-time interval [lo, hi] in which each plan-time slab [a, b] can be occupied, and a mask
        of the slabs that can still be occupied (lo <= hi, not already passed)."""
        a, b = np.asarray(slab_start, dtype=float), np.asarray(slab_end, dtype=float)
        m, lead, tol, w0, progress_lo, progress_hi, speed, floor = self.occupancy_terms(window_start)
        cap = a - lead - tol  # the schedule's constraint: reached no earlier than this
        lo = np.maximum(np.maximum(m, m + a - tol - progress_hi), np.where(cap > w0, cap, -np.inf))
        hi = max(m, w0) + (b - progress_lo + tol) / speed
        lo = np.maximum(lo, floor)
        live = (b >= progress_lo - tol) & (lo <= hi)
        return lo, np.maximum(hi, lo), live

    def lag(self, window_start: float) -> float:
        """How far the measured progress is behind the nominal schedule (s; negative: ahead)."""
        return max(self.now, window_start) - self.progress_lo


@dataclass(frozen=True)
class Execution:
    """How a controller actually ran the plan (live scenarios): late by start_delay, at speed_scale."""

    start_delay: float = 0.0
    speed_scale: float = 1.0

    def plan_time(self, t: np.ndarray, window: tuple[float, float]) -> np.ndarray:
        """Trajectory time tau at wall times t (plan clock): w0 + max(0, t - w0 - start_delay) * speed_scale.

        The robot stands at its start until the window's start plus the delay, then runs slower."""
        w0 = float(window[0])
        return w0 + np.maximum(np.asarray(t, dtype=float) - w0 - self.start_delay, 0.0) * self.speed_scale

    def end(self, window: tuple[float, float]) -> float:
        """Wall time (plan clock) at which tau reaches the window's end: the executed window ends."""
        w0, w1 = (float(w) for w in window)
        return w0 + self.start_delay + (w1 - w0) / self.speed_scale
