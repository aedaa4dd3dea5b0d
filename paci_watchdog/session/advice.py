"""Speed in the session: the speed scale the controller applies (speed_scaling in) and the safe speed scale
published on every check (~/safe_speed_scale out).

The applied factor. The timing model assumes the robot runs at least `min_speed_scale` of the plan's speed; a
switching logic that applies a lower factor breaks that. While `speed_scaling` is heard (a fresh Float64: the
factor the controller applies, trajectory seconds per second), the lower speed bound of every check is
min(min_speed_scale, every factor that may still be in effect): the newest, and an earlier one for
`speed_change_time` after it was replaced (the robot may keep its rate that long). The upper bound stays the
plan's speed: a factor above 1 is not bounded by the model, and fails safe. Never heard: as before.

The advice. `check.advice.advise` over `speed_scale_ladder`, judged from the check's own Timing (the measured
progress, the bound above) with `speed_change_time`; computed after the verdict has left (lazily, when the
output or the diagnostics are built), and -1 with its reason whenever the watchdog cannot judge.
"""

from __future__ import annotations

import copy
import math

from paci_watchdog.check.advice import NO_SAFE_SCALE, advise
from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.obstacles import ObstaclePrediction
from paci_watchdog.core.plan import APPROACH
from paci_watchdog.core.settings import SessionConfig
from paci_watchdog.core.timing import Timing
from paci_watchdog.session.judgement import OK, Judgement

MAX_FACTORS = 1000  # factors kept at most (those replaced longer than speed_change_time ago are dropped first)


class AppliedSpeed:
    """The factors received on speed_scaling, with their receipt times (session clock, ns)."""

    def __init__(self) -> None:
        self.history: list[tuple[int, float]] = []  # (received, factor), oldest first
        self.error: str | None = None  # why the newest factor cannot be used (fail safe while it is the newest)
        self.received = 0
        self.slowed_until_ns: int | None = None  # a factor below 1 may have been in effect until then (replaced)

    def take(self, factor: float, now_ns: int, config: SessionConfig) -> bool:
        """A speed_scaling message: the factor the controller applies from now on. Judge now? When it changed
        (a stream of the same factor at the controller's rate is not a reason to judge)."""
        self.received += 1
        factor = float(factor)
        before = (self.history[-1][1], self.error) if self.history else None
        if not math.isfinite(factor) or factor < 0:
            self.error = f"speed_scaling rejected: {factor} is not a speed scale (finite, >= 0)"
        elif factor > 1:
            self.error = (f"speed_scaling {factor:g} > 1: the robot runs faster than planned, which the timing "
                          "model does not bound")
        else:
            self.error = None
        change_ns = int(config.speed_change_time * 1e9)
        if self.history and self.history[-1][1] < 1:  # replaced now: it may stay in effect for the change time
            self.slowed_until_ns = max(self.slowed_until_ns or now_ns, now_ns + change_ns)
        self.history.append((now_ns, factor if self.error is None else 0.0))
        keep = [i for i in range(len(self.history) - 1) if self.history[i + 1][0] + change_ns >= now_ns]
        self.history = [self.history[i] for i in keep[-MAX_FACTORS:]] + self.history[-1:]
        return before != (self.history[-1][1], self.error)

    def lowest(self, now_ns: int, config: SessionConfig) -> float | None:
        """The slowest rate (a fraction of the plan's) the robot may run at from now on: the newest factor and
        those replaced within speed_change_time. None: never heard. InputError when it cannot be known."""
        if not self.history:
            return None
        if self.error:
            raise InputError(self.error)
        age = (now_ns - self.history[-1][0]) * 1e-9
        if age > config.joint_states_timeout:
            raise InputError(f"speed_scaling stopped: the last arrived {age:.2f} s ago (joint_states_timeout "
                             f"{config.joint_states_timeout} s); the robot's rate is not known")
        change_ns = int(config.speed_change_time * 1e9)
        in_effect = [f for (_, f), (replaced, _) in zip(self.history, self.history[1:], strict=False)
                     if replaced + change_ns >= now_ns]
        return min([self.history[-1][1], *in_effect])

    def slowed_since(self, start_ns: int) -> bool:
        """May a factor below 1 have been in effect at or after start_ns (the robot then is off the schedule)?"""
        return bool(self.history) and (self.history[-1][1] < 1 or (self.slowed_until_ns or -1) >= start_ns)


def follow(timing: Timing, values: dict[str, str], applied: AppliedSpeed, plan_start_ns: int, now_ns: int,
           config: SessionConfig) -> Timing:
    """The check's timing with the robot's rate bounded by the applied factor (said in `values`); unchanged
    while speed_scaling is not heard. InputError (fail safe) when the factor is stale or unusable, or below 1
    during a plan judged by the nominal schedule: the robot is then behind that schedule by an unmeasured lag."""
    lowest = applied.lowest(now_ns, config)
    if lowest is None:
        return timing
    values["speed scaling (applied)"] = f"{applied.history[-1][1]:g} (slowest in effect {lowest:g})"
    if not timing.measured:
        if applied.slowed_since(plan_start_ns):
            raise InputError(f"speed_scaling is below 1 ({lowest:g}) and the progress is not measured (no "
                             "joint_states): the robot is off the nominal schedule")
        return timing
    return timing.at_least(lowest)


def advised(judgement: Judgement, dog: Watchdog, obstacles: list[ObstaclePrediction], timing: Timing,
            config: SessionConfig) -> Judgement:
    """The judgement of a check, its safe speed scale to come (advise, when first read): the watchdog is copied
    (its plan and sweep as judged), so a plan replacing this one before the output is built does not leak in."""
    if not config.speed_advice:
        return judgement  # off: nothing reads the advice, nothing is copied or judged for it
    if APPROACH in judgement.at_risk_segments and dog.plan is not None and not dog.plan.has_approach:
        judgement.speed_advice = lambda: (NO_SAFE_SCALE, "the approach (segment -1) is not checked")
        return judgement
    fastest = float(config.speed_scale_ladder[0])
    if clear_as_planned(judgement, fastest):
        judgement.speed_advice = lambda: (fastest, "clear as planned: the check itself covers the run at scale 1")
        return judgement
    judged = copy.copy(dog)
    ladder, change_time = config.speed_scale_ladder, config.speed_change_time

    def run() -> tuple[float, str]:
        try:
            advice = advise(judged, obstacles, ladder, timing, change_time, complete=False)
        except InputError as exc:
            return NO_SAFE_SCALE, f"cannot advise: {exc}"
        except Exception as exc:  # a bug: fail safe, never a speed
            return NO_SAFE_SCALE, f"internal error advising: {exc!r}"
        return advice.safe_speed_scale, advice.reason

    judgement.speed_advice = run
    return judgement


def clear_as_planned(judgement: Judgement, fastest: float) -> bool:
    """Is the plan run at scale 1 known clear without advising? When the check itself found it clear: the check
    covers every rate between its lower speed bound (min_speed_scale, or lower while a slower factor may still be
    in effect) and the plan's, from the measured progress on, and the run at scale 1 (the robot keeping the plan's
    speed, or regaining it from a slower factor that follow() already counts) stays within that: no speed change is
    asked of a robot at scale 1, so speed_change_time (in which advise() lets the robot hold any slower rate) does
    not apply. Saves the ladder's cost on every clear check (test_advice: ..._clear_means_the_run_at_scale_one_is_
    clear); any other ladder top, or anything flagged, is advised in full."""
    return (fastest == 1.0 and judgement.level == OK and not judgement.at_risk_segments
            and judgement.verdict is not None)


def idle(judgement: Judgement, config: SessionConfig) -> Judgement:
    """No plan runs (waiting for one, or it finished): nothing to slow for, the fastest ladder value."""
    if judgement.level == OK and judgement.verdict is None:
        fastest = float(config.speed_scale_ladder[0])
        judgement.speed_advice = lambda: (fastest, f"no plan running ({judgement.message})")
    return judgement
