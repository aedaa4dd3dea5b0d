"""Validated joint trajectories, executed as the ROS 2 Jazzy joint_trajectory_controller samples them.

Per segment [t_i, t_i+1] the controller follows a polynomial chosen by what both ends carry:
linear when either end has no velocities (and not both accelerations), cubic Hermite (positions,
velocities) when both have velocities and either lacks accelerations, quintic when both have both. It follows the
polynomial exactly, overshoot included. A segment whose ends both carry accelerations but one lacks
velocities is refused: no branch of the controller's interpolation runs there and it commands
position 0 for every joint. When the start state is known and points[0] has time_from_start > 0,
an approach segment (index -1) runs from that state at t = 0 to point 0: from its velocities and
accelerations where the state has them (a moving start), zeros where points[0] carries a field the
state lacks, and, for a URDF continuous joint, from the start moved by whole turns to lie within pi
of points[0] (the controller's wraparound_joint). At a point's time the segment that starts there
holds, as the controller reports it. Outside the window the robot holds its first or last pose.

Everything here is in the model's coordinates (one per joint, `RobotModel.idx_q`), mapped by name.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from math import comb
from typing import NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel

MAX_PLAN_VALUE = 1e6  # a plan position, velocity or acceleration beyond this is malformed (rad or m, per s, per s²)
APPROACH = -1  # segment index of the approach from the measured start state to point 0
KNOT_TOLERANCE = 1e-12  # s: a time this close to a plan point's is at that point (the segment starting there)
DEGREE = 5  # every piece is stored as a quintic (lower degrees have zero high coefficients)

# Bernstein conversion of a degree-5 polynomial on [0, 1]: b_i = sum_k BERNSTEIN[i, k] * e_k
BERNSTEIN = np.array([[comb(i, k) / comb(DEGREE, k) if k <= i else 0.0 for k in range(DEGREE + 1)]
                      for i in range(DEGREE + 1)])


def name_order(names: Sequence[str], wanted: Sequence[str]) -> tuple[list[int], list[str]]:
    """Where each wanted name stands in `names` (joint states, a commanded state), and the wanted names missing
    from it: values are mapped by joint name, never by position."""
    index = {n: i for i, n in enumerate(names)}
    return [index[n] for n in wanted if n in index], [n for n in wanted if n not in index]


class CommandedState(NamedTuple):
    """What the controller commands at one plan time (its sample()): per plan joint, in plan joint order."""

    joint_names: tuple[str, ...]
    positions: np.ndarray  # (J,)
    velocities: np.ndarray  # (J,)
    accelerations: np.ndarray  # (J,)

    def for_joints(self, joint_names: Sequence[str]) -> CommandedState:
        """The same state for another plan's joint order (a replacing plan); InputError for a joint it lacks."""
        idx, missing = name_order(self.joint_names, joint_names)
        if missing:
            raise InputError(f"the commanded state has no value for joints {missing} (it has {list(self.joint_names)})")
        return CommandedState(tuple(joint_names), self.positions[idx], self.velocities[idx], self.accelerations[idx])


@dataclass(frozen=True)
class Plan:
    """A plan mapped onto the model, with the controller's polynomial pieces.

    Times are seconds on the plan's clock (0 = header.stamp). `coeffs[m, k]` is the k-th power
    coefficient of piece m in s = t - piece_start[m], per model coordinate.
    """

    times: np.ndarray  # (N,) time_from_start of each point
    q: np.ndarray  # (N, ncoord) model coordinates at the points
    joint_names: tuple[str, ...]
    positions: np.ndarray  # (N, J) as given (plan joint order), for re-publishing the plan
    piece_start: np.ndarray  # (M,)
    piece_end: np.ndarray  # (M,)
    piece_segment: np.ndarray  # (M,) plan segment index per piece; APPROACH for the approach
    coeffs: np.ndarray  # (M, DEGREE + 1, ncoord)
    velocities: np.ndarray | None = None  # (N, J) as given, NaN rows where a point carries none
    accelerations: np.ndarray | None = None  # (N, J) likewise
    initial_positions: np.ndarray | None = field(default=None)  # (J,) the start state, plan joint order
    initial_velocities: np.ndarray | None = None  # (J,) the start state's velocities, None: not known (at rest)
    initial_accelerations: np.ndarray | None = None  # (J,) likewise
    joint_coeffs: np.ndarray | None = None  # (M, DEGREE + 1, J): the pieces in plan joint order (commanded_state)

    @property
    def segment_count(self) -> int:
        """Number of plan intervals [t_i, t_i+1] (the approach not counted)."""
        return len(self.times) - 1

    @property
    def has_approach(self) -> bool:
        return bool(len(self.piece_segment)) and int(self.piece_segment[0]) == APPROACH

    @property
    def window(self) -> tuple[float, float]:
        """(start, end) of what the robot executes, on the plan clock."""
        return float(self.piece_start[0]), float(self.piece_end[-1])

    @property
    def segments(self) -> list[int]:
        """Every segment index of the plan, the approach first when there is one."""
        return [int(s) for s in self.piece_segment]

    def piece_at(self, t: np.ndarray) -> np.ndarray:
        """Index of the piece holding each time (clamped to the window). At a point's time (to KNOT_TOLERANCE: a
        message's times are whole nanoseconds, a float sum may miss one by a rounding) the piece starting there."""
        return np.clip(np.searchsorted(self.piece_start, np.asarray(t, dtype=float) + KNOT_TOLERANCE, side="right") - 1,
                       0, len(self.piece_start) - 1)

    def positions_at(self, t: np.ndarray) -> np.ndarray:
        """q(t) (len(t), ncoord) as the controller samples it; the first/last pose outside the window."""
        t = np.clip(np.asarray(t, dtype=float).reshape(-1), self.piece_start[0], self.piece_end[-1])
        piece = self.piece_at(t)
        s = (t - self.piece_start[piece])[:, None]
        c = self.coeffs[piece]  # (T, 6, ncoord)
        out = c[:, DEGREE].copy()
        for k in range(DEGREE - 1, -1, -1):  # Horner over the 6 coefficients, vectorised over times
            out = out * s + c[:, k]
        return out

    interpolate = positions_at  # the paper method's name for it

    def segment_at(self, t: np.ndarray) -> np.ndarray:
        """Plan segment index (APPROACH included) at each time."""
        return self.piece_segment[self.piece_at(np.asarray(t, dtype=float))]

    def unit_coefficients(self) -> np.ndarray:
        """(DEGREE + 1, ncoord, M) power coefficients of every piece in u = (t - piece_start) / duration,
        u in [0, 1], coefficient-major (row k holds the u^k coefficients): e_k = c_k * duration^k."""
        h = self.piece_end - self.piece_start
        scale = h[None, :] ** np.arange(DEGREE + 1)[:, None]  # (6, M)
        return np.multiply(self.coeffs.transpose(1, 2, 0), scale[:, None, :], out=np.empty(
            (DEGREE + 1, self.coeffs.shape[2], len(h))))

    def commanded_state(self, t: float) -> CommandedState:
        """Positions, velocities and accelerations the controller commands at plan time t (plan joint order),
        as its sample() gives them: the piece's polynomial and its derivatives, the piece starting at t at a
        point's time; from the plan's end on, the last point with zeros for the fields it lacks (the
        controller holds it); before the window, the window's start. The start state of a plan that replaces
        this one in an open-loop controller (its last command), or of a measured robot's moving start."""
        if self.joint_coeffs is None:
            raise InputError("this plan was built without its joint coefficients: no commanded state")
        t = float(t)
        if not np.isfinite(t):
            raise InputError(f"plan time {t} is not finite")
        names = self.joint_names
        if t >= self.piece_end[-1]:
            def last(rows: np.ndarray | None) -> np.ndarray:
                row = None if rows is None else rows[-1]
                return np.zeros(len(names)) if row is None or np.isnan(row).any() else row.copy()

            return CommandedState(names, self.positions[-1].copy(), last(self.velocities), last(self.accelerations))
        t = max(t, float(self.piece_start[0]))
        piece = int(self.piece_at(np.array([t]))[0])
        s = t - float(self.piece_start[piece])
        c = self.joint_coeffs[piece]  # (6, J)
        k = np.arange(DEGREE + 1, dtype=float)
        powers = np.array([s**j for j in range(DEGREE + 1)])
        shifted = np.concatenate([[0.0], powers[:-1]])  # s^(k-1)
        twice = np.concatenate([[0.0, 0.0], powers[:-2]])  # s^(k-2)
        return CommandedState(names, powers @ c, (k * shifted) @ c, (k * (k - 1) * twice) @ c)

    def remaining_segments(self, t: float) -> list[int]:
        """Segments not yet fully executed at plan time t (at least the last one)."""
        first = int(self.piece_at(np.array([t]))[0])
        return [int(s) for s in self.piece_segment[first:]]


def bernstein(unit: np.ndarray) -> np.ndarray:
    """Bernstein control values (DEGREE + 1, ...) of polynomials on u in [0, 1] given by their power
    coefficients (DEGREE + 1, ...) (coefficient-major): b_i = sum_k C(i, k) / C(DEGREE, k) e_k, i.e.
    BERNSTEIN @ e, as scalings and running sums (Pascal's triangle) of whole rows: no matrix product."""
    b = unit / np.array([comb(DEGREE, k) for k in range(DEGREE + 1)]).reshape((-1,) + (1,) * (unit.ndim - 1))
    for j in range(DEGREE):  # applies the lower Pascal matrix C(i, k): DEGREE rounds of b_i += b_(i-1)
        for i in range(DEGREE, j, -1):
            b[i] += b[i - 1]
    return b


def subdivide(unit: np.ndarray, start: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Power coefficients (DEGREE + 1, ..., K) of polynomials on [start, start + width] (per column)
    re-parametrised to [0, 1]: a Taylor shift to `start` (Horner's scheme on whole rows), then scaled
    by width^k. unit: (DEGREE + 1, ..., K) power coefficients, one polynomial per last-axis column."""
    d = unit.copy()
    for j in range(DEGREE):  # Taylor shift: d(u) <- d(u + start)
        for k in range(DEGREE - 1, j - 1, -1):
            d[k] += start * d[k + 1]
    power = width.copy()
    for k in range(1, DEGREE + 1):
        d[k] *= power
        if k < DEGREE:
            power = power * width
    return d


def _table(rows: object, count: int) -> np.ndarray | None:
    """rows (a list, tuple or array of `count` rows) as a new (count, width) float array when every row
    has the same number of values, else None (ragged, not numeric): the whole table in one conversion,
    the row by row checks only for what is not one."""
    if not isinstance(rows, (list, tuple, np.ndarray)) or len(rows) != count:
        return None
    try:
        table = np.array(rows, dtype=float)
    except (TypeError, ValueError):
        return None
    return table if table.ndim == 2 and table.shape[0] == count else None


def _optional_rows(rows: Sequence[Sequence[float] | None] | np.ndarray | None, count: int, width: int,
                   what: str) -> np.ndarray:
    """(count, width) with NaN rows where a point carries none (None or empty); InputError on a wrong length."""
    out = np.full((count, width), np.nan)
    if rows is None:
        return out
    if len(rows) != count:
        raise InputError(f"plan has {count} points but {len(rows)} {what} entries")
    table = _table(rows, count)
    if table is not None and table.shape[1] == 0:  # no point carries any
        return out
    if table is not None and table.shape[1] == width and np.isfinite(table).all():
        return table
    for i, row in enumerate(rows):  # mixed rows, or an error to name: row by row
        if row is None or len(row) == 0:
            continue
        if len(row) != width:
            raise InputError(f"plan point {i} has {len(row)} {what} for {width} joint names")
        try:
            values = np.asarray(row, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InputError(f"plan point {i} {what} are not numeric: {exc}") from exc
        if not np.all(np.isfinite(values)):
            raise InputError(f"plan point {i} has a NaN or infinite value in its {what}")
        out[i] = values
    return out


def _check_magnitude(table: np.ndarray, what: str, joint_names: Sequence[str]) -> None:
    """InputError for a value beyond MAX_PLAN_VALUE (NaN rows: not carried): no robot moves so, and its
    polynomial would overflow or lose every digit (cos(1e300) is noise: a pose judged that is no pose)."""
    with np.errstate(invalid="ignore"):
        beyond = np.abs(table) > MAX_PLAN_VALUE
    if beyond.any():
        i, j = (int(k) for k in np.argwhere(beyond)[0])
        raise InputError(f"plan point {i} has a {what} of {table[i, j]:.3g} for joint '{joint_names[j]}': beyond "
                         f"{MAX_PLAN_VALUE:.0e} (rad or m, per s, per s²), not a motion a robot makes")


def segment_coefficients(p0: np.ndarray, v0: np.ndarray, a0: np.ndarray, p1: np.ndarray, v1: np.ndarray,
                         a1: np.ndarray, duration: np.ndarray) -> np.ndarray:
    """Power coefficients (S, 6, J) of the controller's segments; NaN v/a rows mean 'not carried'.

    Linear when either end lacks velocities, cubic Hermite when both have velocities and either
    lacks accelerations, quintic when both have accelerations (joint_trajectory_controller).
    """
    T = duration[:, None]
    has_v = ~np.isnan(v0).any(axis=1) & ~np.isnan(v1).any(axis=1)
    has_a = has_v & ~np.isnan(a0).any(axis=1) & ~np.isnan(a1).any(axis=1)
    v0, v1 = np.nan_to_num(v0), np.nan_to_num(v1)
    a0, a1 = np.where(has_a[:, None], np.nan_to_num(a0), 0.0), np.where(has_a[:, None], np.nan_to_num(a1), 0.0)
    dp = p1 - p0
    c = np.zeros((len(duration), DEGREE + 1, p0.shape[1]))
    c[:, 0] = p0
    linear = ~has_v
    c[linear, 1] = (dp / T)[linear]
    cubic = has_v & ~has_a
    c[cubic, 1] = v0[cubic]
    c[cubic, 2] = ((3 * dp - (2 * v0 + v1) * T) / T**2)[cubic]
    c[cubic, 3] = ((-2 * dp + (v0 + v1) * T) / T**3)[cubic]
    q = has_a
    c[q, 1] = v0[q]
    c[q, 2] = 0.5 * a0[q]
    c[q, 3] = ((20 * dp - (12 * v0 + 8 * v1) * T - (3 * a0 - a1) * T**2) / (2 * T**3))[q]
    c[q, 4] = ((-30 * dp + (16 * v0 + 14 * v1) * T + (3 * a0 - 2 * a1) * T**2) / (2 * T**4))[q]
    c[q, 5] = ((12 * dp - 6 * (v0 + v1) * T - (a0 - a1) * T**2) / (2 * T**5))[q]
    return c


def wrapped_start(start: np.ndarray, target: np.ndarray, continuous: np.ndarray) -> np.ndarray:
    """The controller's wraparound_joint: each continuous joint's start moved by whole turns to lie within pi
    of the first point; at exactly pi (to 1e-9) on the side the first point lies. Others as given."""
    start, target = np.asarray(start, dtype=float), np.asarray(target, dtype=float)
    distance = np.mod(target - start + np.pi, 2 * np.pi) - np.pi  # shortest angular distance start -> target
    at_pi = np.abs(np.abs(distance) - np.pi) < 1e-9
    distance = np.where(at_pi, np.where(target > start, np.abs(distance), -np.abs(distance)), distance)
    return np.where(continuous, target - distance, start)


def _start_vector(values: ArrayLike | None, width: int, what: str, unit: str, joint_names: Sequence[str]
                  ) -> np.ndarray | None:
    """One field of the start state (plan joint order) checked like a plan point's: length, finite, bounded."""
    if values is None:
        return None
    try:
        out = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"initial {what} values are not numeric: {exc}") from exc
    plural = {"position": "positions", "velocity": "velocities", "acceleration": "accelerations"}[what]
    if len(out) != width:
        raise InputError(f"initial {plural} have {len(out)} values for {width} joint names")
    if not np.all(np.isfinite(out)):
        raise InputError(f"initial {plural} have a NaN or infinite value")
    if np.abs(out).max(initial=0.0) > MAX_PLAN_VALUE:
        j = int(np.argmax(np.abs(out)))
        raise InputError(f"initial {what} of joint '{joint_names[j]}' is {out[j]:.3g}: beyond "
                         f"{MAX_PLAN_VALUE:.0e} ({unit})")
    return out


def _refuse_uninterpolated(vel: np.ndarray, acc: np.ndarray, approach: bool = False) -> None:
    """InputError for the first segment whose ends both carry accelerations while one lacks velocities (NaN rows:
    not carried): the controller's interpolate_between_points has no branch for it and commands position 0 for
    every joint, which its validate_trajectory_msg does not prevent. Judging it as any motion would be a guess."""
    has_v, has_a = ~np.isnan(vel).any(axis=1), ~np.isnan(acc).any(axis=1)
    bad = has_a[:-1] & has_a[1:] & ~(has_v[:-1] & has_v[1:])
    if not bad.any():
        return
    i = int(np.argmax(bad))
    if approach:
        where, ends = "the approach (segment -1, the start state to point 0)", ("the start state", "point 0")
    else:
        where, ends = f"plan segment {i} (points {i} to {i + 1})", (f"point {i}", f"point {i + 1}")
    lacking = [e for e, v in zip(ends, has_v[i:i + 2], strict=True) if not v]
    verb = "have" if len(lacking) > 1 else "has"
    raise InputError(f"{where} cannot be executed: both ends carry accelerations but {' and '.join(lacking)} {verb} "
                     "no velocities, so the joint_trajectory_controller interpolates nothing there and commands "
                     "position 0 for every joint; give velocities at both ends or no accelerations")


def make_plan(robot: RobotModel, joint_names: Sequence[str], times: ArrayLike, positions: ArrayLike,
              fixed_joints: Mapping[str, float] | None = None,
              velocities: Sequence[Sequence[float] | None] | np.ndarray | None = None,
              accelerations: Sequence[Sequence[float] | None] | np.ndarray | None = None,
              initial_positions: ArrayLike | None = None, *,
              initial_velocities: ArrayLike | None = None, initial_accelerations: ArrayLike | None = None,
              wrap_continuous: bool = False) -> Plan:
    """Check a plan and map it onto the model by joint name. Raises InputError naming the problem.

    velocities / accelerations: per point a row for every joint, or None / empty where the point
    carries none. initial_positions: the start state the controller takes (plan joint order), which
    adds the approach segment when points[0] has time_from_start > 0; initial_velocities /
    initial_accelerations: that state's velocities and accelerations where it has them (None: not
    known, zeros wherever points[0] carries the field: at rest). wrap_continuous: move the start of
    the robot's URDF continuous joints by whole turns to within pi of points[0], as the controller
    does (False keeps the start as given). A segment the controller does not interpolate (accelerations
    at both ends, velocities missing at one) is refused, naming it.
    """
    joint_names = list(joint_names)
    if not joint_names:
        raise InputError("plan has no joint names")
    times_arr = np.asarray(times, dtype=float).reshape(-1)
    pos = _table(positions, len(times_arr)) if len(times_arr) else None
    if pos is None or pos.shape[1] != len(joint_names):  # not a (points, joints) table: find the problem
        rows = [list(row) for row in cast(Sequence[Sequence[float]], positions)]
        if len(rows) != len(times_arr):
            raise InputError(f"plan has {len(times_arr)} times but {len(rows)} position rows")
        if len(rows) == 0:
            raise InputError("plan has no points")
        for i, row in enumerate(rows):
            if len(row) != len(joint_names):
                raise InputError(f"plan point {i} has {len(row)} positions for {len(joint_names)} joint names")
        try:
            pos = np.asarray(rows, dtype=float).reshape(len(rows), len(joint_names))
        except (TypeError, ValueError) as exc:
            raise InputError(f"plan positions are not numeric: {exc}") from exc
    if not np.all(np.isfinite(times_arr)):
        raise InputError(f"plan time of point {int(np.argmin(np.isfinite(times_arr)))} is not finite")
    if times_arr[0] < 0:
        raise InputError(f"plan point 0 has a negative time_from_start ({times_arr[0]:g} s)")
    bad_rows = np.where(~np.all(np.isfinite(pos), axis=1))[0]
    if len(bad_rows):
        raise InputError(f"plan point {int(bad_rows[0])} has a NaN or infinite position")
    steps = np.diff(times_arr)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise InputError(f"plan times must increase strictly: point {i + 1} (t={times_arr[i + 1]:g}) "
                         f"is not after point {i} (t={times_arr[i]:g})")
    count, width = pos.shape
    vel = _optional_rows(velocities, count, width, "velocities")
    acc = _optional_rows(accelerations, count, width, "accelerations")
    for what, table in (("position", pos), ("velocity", vel), ("acceleration", acc)):
        _check_magnitude(table, what, joint_names)
    init = _start_vector(initial_positions, width, "position", "rad or m", joint_names)
    init_v = _start_vector(initial_velocities, width, "velocity", "per s", joint_names)
    init_a = _start_vector(initial_accelerations, width, "acceleration", "per s²", joint_names)
    if init is None and (init_v is not None or init_a is not None):
        raise InputError("initial velocities or accelerations are given without initial positions: a start state "
                         "needs its positions")
    _refuse_uninterpolated(vel, acc)
    approach = init is not None and bool(times_arr[0] > 0)
    if count < 2 and not approach:
        raise InputError(f"plan has {count} point(s); at least 2 are needed (or 1 with time_from_start > 0 "
                         "and a known start state)")
    # segment ends in plan joint order: the approach (from the start state: zeros where point 0 carries v / a
    # and the state does not) first
    p0, p1 = pos[:-1], pos[1:]
    v0, v1, a0, a1 = vel[:-1], vel[1:], acc[:-1], acc[1:]
    start, end, segment = times_arr[:-1], times_arr[1:], np.arange(count - 1)
    if init is not None and approach:
        start_v = init_v[None, :] if init_v is not None else np.where(np.isnan(vel[:1]), np.nan, 0.0)
        start_a = init_a[None, :] if init_a is not None else np.where(np.isnan(acc[:1]), np.nan, 0.0)
        _refuse_uninterpolated(np.vstack([start_v, vel[:1]]), np.vstack([start_a, acc[:1]]), approach=True)
        start_p = wrapped_start(init, pos[0], robot.continuous(joint_names)) if wrap_continuous else init
        p0, p1 = np.vstack([start_p[None, :], p0]), np.vstack([pos[:1], p1])
        v0, v1 = np.vstack([start_v, v0]), np.vstack([vel[:1], v1])
        a0, a1 = np.vstack([start_a, a0]), np.vstack([acc[:1], a1])
        start, end = np.concatenate([[0.0], start]), np.concatenate([times_arr[:1], end])
        segment = np.concatenate([[APPROACH], segment])
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # checked below
        plan_coeffs = segment_coefficients(p0, v0, a0, p1, v1, a1, end - start)  # (M, 6, J)
    overflowing = ~np.isfinite(plan_coeffs).all(axis=(1, 2))
    if overflowing.any():  # points too close in time for their values: the polynomial has no finite form
        k = int(np.argmax(overflowing))
        raise InputError(f"plan segment {int(segment[k])} cannot be evaluated: its polynomial overflows over its "
                         f"{end[k] - start[k]:.3g} s")
    pieces = len(start)
    # onto the model: the constant term carries fixed joints (and offsets), the others are rates
    flat = plan_coeffs.transpose(1, 0, 2)  # (6, M, J)
    constant = robot.configurations(joint_names, flat[0], fixed_joints)
    rates = robot.configurations(joint_names, flat[1:].reshape(-1, width), fixed_joints, derivative=True)
    coeffs = np.concatenate([constant[:, None, :], rates.reshape(DEGREE, pieces, -1).transpose(1, 0, 2)], axis=1)
    q = robot.configurations(joint_names, pos, fixed_joints)
    return Plan(times=times_arr, q=q, joint_names=tuple(joint_names), positions=pos, piece_start=start,
                piece_end=end, piece_segment=segment.astype(int), coeffs=coeffs,
                velocities=None if np.isnan(vel).all() else vel,
                accelerations=None if np.isnan(acc).all() else acc, initial_positions=init,
                initial_velocities=init_v if approach else None, initial_accelerations=init_a if approach else None,
                joint_coeffs=plan_coeffs)
