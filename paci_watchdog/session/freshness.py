"""Is an input still current? Age, lead and clock checks, each an InputError naming the input and the limit.

Predictions and joint states that stopped, are stamped long ago or far ahead, and a clock that jumped,
make the watchdog fail safe: judged on them, a collision could read as "clear".
"""

from __future__ import annotations

import numpy as np

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.settings import SessionConfig
from paci_watchdog.session.records import PlanMessage, stamp_text
from paci_watchdog.session.snapshot import ObstacleSnapshot
from paci_watchdog.session.state import JointStateSample, PathPrediction

CLOCK_JUMP_TOLERANCE_NS = 500_000_000  # backward steps smaller than this are jitter, not a jump
# A sim clock step longer than this and than prediction_timeout is a jump: a step the predictions could not
# outlive (a fast, coarse /clock, a bag played at 40x with 1 s steps, is not one as long as they can)
CLOCK_JUMP_FORWARD_NS = 1_000_000_000
OTHER_CLOCK_S = 86_400.0  # a plan that "ended" over a day before it arrived is stamped on another clock


def jumped_back(latest_ns: int | None, now_ns: int) -> bool:
    """Did the clock go back by more than jitter since the latest time seen (sim time restarted, a bag looping)?"""
    return latest_ns is not None and now_ns < latest_ns - CLOCK_JUMP_TOLERANCE_NS


def is_forward_jump(jump_ns: int, config: SessionConfig) -> bool:
    """Is a forward step of the clock a jump? Not when no longer than prediction_timeout (and
    CLOCK_JUMP_FORWARD_NS): a coarse clock's tick, which the predictions outlive."""
    return jump_ns > max(CLOCK_JUMP_FORWARD_NS, config.prediction_timeout * 1e9)


def ended_by(record: PlanMessage, now_ns: int) -> float:
    """How long before now_ns a plan with a non-zero stamp ended (s; <= 0: it has not, or stamp 0)."""
    if not record.stamp_ns or not record.point_count or not np.isfinite(record.times[-1]):
        return 0.0  # stamp 0: from receipt; a plan without points fails on its own
    return (now_ns - record.stamp_ns) * 1e-9 - float(record.times[-1])


def ended_on_arrival(record: PlanMessage, now_ns: int) -> str | None:
    """Why the Jazzy joint_trajectory_controller ignores this plan (it keeps what it runs): a non-zero
    stamp whose plan ends before now; None when it takes it."""
    ended = ended_by(record, now_ns)
    if ended <= 0.0:
        return None
    return (f"a plan stamped {stamp_text(record.stamp_ns)} ended {ended:.2f} s before it arrived: a "
            "joint_trajectory_controller on this clock ignores it and keeps its plan, and so does the watchdog "
            "(one on another clock would run it: check the clocks, use_sim_time)")


def on_other_clock(record: PlanMessage, now_ns: int) -> str | None:
    """Why a plan is stamped on another clock (it ended over a day before it arrived), else None: not a late
    (or latched) plan, and a controller may share that clock."""
    ended = ended_by(record, now_ns)
    if ended <= OTHER_CLOCK_S:
        return None
    return (f"a plan stamped {stamp_text(record.stamp_ns)} ended {ended:.0f} s before it arrived (more than a "
            "day): the planner is on another clock; check the clocks, use_sim_time")


def check_snapshot(snapshot: ObstacleSnapshot, received_ns: int | None, now_ns: int, cfg: SessionConfig) -> None:
    """A snapshot must have arrived within prediction_timeout, and each obstacle's prediction must be current,
    not just one of them: its newest step and its first within prediction_timeout, its first at most
    max_prediction_lead ahead."""
    age = (now_ns - (received_ns or now_ns)) * 1e-9
    if age > cfg.prediction_timeout:
        raise InputError(f"obstacle predictions are stale: the last arrived {age:.2f} s ago "
                         f"(prediction_timeout {cfg.prediction_timeout} s)")
    stalest, earliest, latest, _ = snapshot.stamp_limits()
    if stalest is not None and (now_ns - stalest[0]) * 1e-9 > cfg.prediction_timeout:
        raise InputError(f"obstacle predictions are stale: the newest step of '{stalest[1]}' is "
                         f"{(now_ns - stalest[0]) * 1e-9:.2f} s in the past "
                         f"(prediction_timeout {cfg.prediction_timeout} s)")
    if earliest is not None and (now_ns - earliest[0]) * 1e-9 > cfg.prediction_timeout:
        raise InputError(f"obstacle predictions are stale: '{earliest[1]}' starts "
                         f"{(now_ns - earliest[0]) * 1e-9:.2f} s in the past (prediction_timeout "
                         f"{cfg.prediction_timeout} s): a prediction starts at the present; check the clocks")
    if latest is not None and (latest[0] - now_ns) * 1e-9 > cfg.max_prediction_lead:
        raise InputError(f"obstacle predictions are future-dated: '{latest[1]}' starts "
                         f"{(latest[0] - now_ns) * 1e-9:.1f} s ahead (max_prediction_lead "
                         f"{cfg.max_prediction_lead} s); check the clocks")


def check_path(path: PathPrediction, now_ns: int, cfg: SessionConfig) -> None:
    """A path's newest message must be usable now, with the same age and lead limits as snapshots."""
    if path.error:
        raise InputError(path.error)
    age = (now_ns - path.received_ns) * 1e-9
    if age > cfg.prediction_timeout:
        raise InputError(f"path '{path.topic}' is stale: it last arrived {age:.2f} s ago "
                         f"(prediction_timeout {cfg.prediction_timeout} s)")
    if not len(path.stamps_ns):
        return
    behind = (now_ns - int(path.stamps_ns[-1])) * 1e-9
    if behind > cfg.prediction_timeout:
        raise InputError(f"path '{path.topic}' is stale: its newest pose is {behind:.2f} s in the past "
                         f"(prediction_timeout {cfg.prediction_timeout} s)")
    behind = (now_ns - int(path.stamps_ns[0])) * 1e-9
    if behind > cfg.prediction_timeout:
        raise InputError(f"path '{path.topic}' is stale: it starts {behind:.2f} s in the past (prediction_timeout "
                         f"{cfg.prediction_timeout} s): a prediction starts at the present; check the clocks")
    ahead = (int(path.stamps_ns[0]) - now_ns) * 1e-9
    if ahead > cfg.max_prediction_lead:
        raise InputError(f"path '{path.topic}' is future-dated: it starts {ahead:.1f} s ahead "
                         f"(max_prediction_lead {cfg.max_prediction_lead} s); check the clocks")


def check_joint_states(sample: JointStateSample, plan_start_ns: int, now_ns: int, cfg: SessionConfig) -> float:
    """When (plan clock, s) the newest joint state was measured; InputError when it stopped arriving or is
    stamped too far from now (the timing model would count the robot as moving since that stamp)."""
    age = (now_ns - sample.received_ns) * 1e-9
    if age > cfg.joint_states_timeout:
        raise InputError(f"joint_states stopped: the last arrived {age:.2f} s ago "
                         f"(joint_states_timeout {cfg.joint_states_timeout} s)")
    t_now = (now_ns - plan_start_ns) * 1e-9
    measured_at = (sample.stamp_ns - plan_start_ns) * 1e-9
    if measured_at > t_now + cfg.joint_states_timeout:
        raise InputError(f"joint_states are future-dated by {measured_at - t_now:.2f} s; check the clocks")
    if t_now - measured_at > cfg.joint_states_timeout:
        # the timing model would count the robot as moving since that old stamp: slabs it is in now
        # would look passed
        raise InputError(f"joint_states are stale: the newest was measured {t_now - measured_at:.2f} s ago "
                         f"(joint_states_timeout {cfg.joint_states_timeout} s); check the clocks")
    return measured_at
