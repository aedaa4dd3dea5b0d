"""Which outputs a judgement publishes: the verdict every time, /diagnostics and ~/markers throttled."""

from __future__ import annotations

import re

from paci_watchdog.session.judgement import Judgement

DIAGNOSTICS_PERIOD = 1.0  # s between /diagnostics messages while the verdict stays the same (diagnostic_updater's)
# every judgement, in this order; safe_speed_scale last: its advice is computed when built, after the verdict left
VERDICT_OUTPUTS = ("at_risk_segments", "time_to_collision", "min_separation", "safe_speed_scale")
_NUMBERS = re.compile(r"[-+\d.]+")  # a reason's numbers: the same reason with other numbers is no change


def _period_over(last_ns: int | None, now_ns: int, period: float) -> bool:
    """Is a periodic output due: never sent, period passed, or the clock went back (sim time restarted)?"""
    return last_ns is None or now_ns < last_ns or (now_ns - last_ns) * 1e-9 >= period


class OutputSchedule:
    """at_risk_segments, time_to_collision, min_separation and safe_speed_scale: every judgement. diagnostics:
    when the verdict changes (level, at-risk segments, the reason without its numbers, the plan), else once per
    DIAGNOSTICS_PERIOD, as /diagnostics is read (aggregators, rqt_robot_monitor). markers: at most once per
    markers_period. An output counts as sent once built (`sent`): one whose building failed is due again at
    the next judgement, not a period later."""

    def __init__(self) -> None:
        self._last_markers_ns: int | None = None
        self._last_diagnostics_ns: int | None = None
        self._diagnostics_key: tuple | None = None  # what the last /diagnostics said, numbers aside
        self._pending_key: tuple | None = None  # what the diagnostics due now say

    def due(self, judgement: Judgement, now_ns: int, plan_start_ns: int | None,
            markers_period: float | None, advice: bool = True) -> list[str]:
        """The outputs due for one judgement, at-risk segments first; markers_period None: no markers; advice
        False: no safe_speed_scale (speed_advice off)."""
        due = [name for name in VERDICT_OUTPUTS if advice or name != "safe_speed_scale"]
        key = (judgement.level, tuple(judgement.at_risk_segments), _NUMBERS.sub("#", judgement.message),
               plan_start_ns)
        if key != self._diagnostics_key or _period_over(self._last_diagnostics_ns, now_ns, DIAGNOSTICS_PERIOD):
            self._pending_key = key
            due.append("diagnostics")
        if markers_period is not None and _period_over(self._last_markers_ns, now_ns, markers_period):
            due.append("markers")
        return due

    def sent(self, name: str, now_ns: int) -> None:
        """An output of the last `due` was built (and goes out)."""
        if name == "diagnostics":
            self._diagnostics_key, self._last_diagnostics_ns = self._pending_key, now_ns
        elif name == "markers":
            self._last_markers_ns = now_ns
