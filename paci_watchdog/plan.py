"""Validated joint-space plans and their linear interpolation in time."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .model import RobotModel


@dataclass(frozen=True)
class Plan:
    """A plan mapped onto the model: times (N,) from the plan's start and configurations (N, nq)."""

    times: np.ndarray
    q: np.ndarray
    joint_names: tuple[str, ...] = field(default=())
    positions: np.ndarray | None = None  # (N, len(joint_names)) as given, for re-publishing the plan

    @property
    def segment_count(self) -> int:
        return len(self.times) - 1

    def interpolate(self, t: np.ndarray) -> np.ndarray:
        """q(t) (len(t), nq) by linear interpolation between plan points (clamped at the ends)."""
        t = np.clip(np.asarray(t, dtype=float), self.times[0], self.times[-1])
        seg = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, self.segment_count - 1)
        t0, t1 = self.times[seg], self.times[seg + 1]
        s = ((t - t0) / (t1 - t0))[:, None]
        return self.q[seg] * (1.0 - s) + self.q[seg + 1] * s

    def segment_mask(self, t_start: np.ndarray, t_end: np.ndarray) -> np.ndarray:
        """Boolean (segments,): which plan segments [t_i, t_i+1] overlap any closed [t_start, t_end]."""
        last_seg = self.segment_count - 1
        first = np.clip(np.searchsorted(self.times, t_start, side="right") - 1, 0, last_seg)
        last = np.clip(np.searchsorted(self.times, t_end, side="left") - 1, 0, last_seg)
        last = np.maximum(first, last)
        size = self.segment_count + 1
        marks = np.bincount(first, minlength=size) - np.bincount(last + 1, minlength=size)
        return np.cumsum(marks[:-1]) > 0


def make_plan(robot: RobotModel, joint_names: Sequence[str], times: Sequence[float],
              positions: Sequence[Sequence[float]], fixed_joints: Mapping[str, float] | None = None) -> Plan:
    """Check a plan and map it onto the model by joint name. Raises InputError naming the problem."""
    joint_names = list(joint_names)
    if not joint_names:
        raise InputError("plan has no joint names")
    times_arr = np.asarray(times, dtype=float).reshape(-1)
    if len(times_arr) < 2:
        raise InputError(f"plan has {len(times_arr)} point(s); at least 2 are needed")
    rows = [list(row) for row in positions]
    if len(rows) != len(times_arr):
        raise InputError(f"plan has {len(times_arr)} times but {len(rows)} position rows")
    for i, row in enumerate(rows):
        if len(row) != len(joint_names):
            raise InputError(f"plan point {i} has {len(row)} positions for {len(joint_names)} joint names")
    try:
        pos = np.asarray(rows, dtype=float).reshape(len(rows), len(joint_names))
    except (TypeError, ValueError) as exc:
        raise InputError(f"plan positions are not numeric: {exc}") from exc
    if not np.all(np.isfinite(times_arr)):
        raise InputError(f"plan time of point {int(np.argmin(np.isfinite(times_arr)))} is not finite")
    bad_rows = np.where(~np.all(np.isfinite(pos), axis=1))[0]
    if len(bad_rows):
        raise InputError(f"plan point {int(bad_rows[0])} has a NaN or infinite position")
    steps = np.diff(times_arr)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise InputError(f"plan times must increase strictly: point {i + 1} (t={times_arr[i + 1]:g}) "
                         f"is not after point {i} (t={times_arr[i]:g})")
    q = robot.configurations(joint_names, pos, fixed_joints)
    return Plan(times=times_arr, q=q, joint_names=tuple(joint_names), positions=pos)
