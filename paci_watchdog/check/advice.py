"""Speed advice: the fastest scale of a ladder at which the plan stays clear of every obstacle.

Semantics (scenario format version 3, "Speed advice"): the plan run at speed scale s means trajectory
time tau = c + s (t - c) from the advice's start c (offline: the window's start w0), judged until the plan
ends at that scale; s = 0 means stop: the robot holds its pose over the rest of the window. The safe speed
scale is the largest ladder value whose run is clear, or -1 when none is (not even stopping).

Why it is cheap: nothing is rebuilt. Re-timing the robot by s is the same as re-timing the obstacles by 1/s
on a virtual clock u = c + s (t - c), on which the robot runs the plan as planned: an obstacle sample at
wall time t moves to u, its growth per second is divided by s. So every scale is judged against the plan's
one sweep by the ordinary conservative check (scales with the same virtual timing in one call); the stop
is judged against the slabs the robot can stand in, held over the horizon (a stationary sweep).

Why it stays conservative: the virtual timing carries the check's own timing model (measured progress,
`timing_tolerance`, `min_speed_scale` read as a fraction of the advised scale) plus `speed_change_time`, during
which the robot may still run at any rate up to the plan's before it runs at the new scale (see
`virtual_timing`). Offline (nominal timing, no change time) each run is exactly the semantics above.
"""

from __future__ import annotations

import dataclasses
import functools
import time
import weakref
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from paci_watchdog.check import conservative, kernels
from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.obstacles import ObstaclePrediction
from paci_watchdog.core.settings import ladder_problem
from paci_watchdog.core.timing import Timing

NO_SAFE_SCALE = -1.0  # the safe speed scale when no ladder value is clear, not even stopping
_ladder_problem = functools.lru_cache(maxsize=16)(ladder_problem)  # a ladder is read once, not per advice


@dataclass(frozen=True)
class ScaleVerdict:
    """The plan run at one speed scale against every obstacle; times on the plan's clock (wall time, s)."""

    scale: float
    clear: bool | None  # None: not judged (the advice stopped at a faster clear scale)
    first_collision_time: float | None
    min_separation: float | None  # a lower bound (m); inf: nothing within reach; -inf: in contact (judged until
    # its first contact only: the early check)
    at_risk_segments: list[int]
    judged_until: float | None  # the run's horizon: the plan's end at this scale (the window's end for a stop)
    # per obstacle, the check's verdicts on the clock u = clock[0] + clock[1] (t - clock[0]) (for drawing)
    detail: tuple[conservative.ConservativeVerdict, ...] = field(default=(), repr=False, compare=False)
    clock: tuple[float, float] = (0.0, 1.0)

    def timeline(self) -> np.ndarray:
        """(S, 3) wall-time start, end and separation lower bound of everything the run checked, by start."""
        parts = [v.timeline for v in self.detail if len(v.timeline)]
        if not parts:
            return np.empty((0, 3))
        rows = np.vstack(parts)
        c, s = self.clock
        rows[:, :2] = c + (rows[:, :2] - c) / s
        return rows[np.argsort(rows[:, 0], kind="stable")]

    def to_json(self) -> dict:
        sep = self.min_separation
        return {"scale": self.scale, "clear": self.clear, "first_collision_time": self.first_collision_time,
                "min_separation": None if sep is None or not np.isfinite(sep) else sep}


@dataclass(frozen=True)
class Advice:
    """The safe speed scale and what each ladder value's run found."""

    scales: list[ScaleVerdict]
    check_ms: float

    @property
    def safe_speed_scale(self) -> float:
        """The largest clear ladder value, -1 when none is (the ladder is strictly decreasing)."""
        return next((v.scale for v in self.scales if v.clear), NO_SAFE_SCALE)

    @property
    def reason(self) -> str:
        """Why the advice is what it is, in one line (for diagnostics; most useful when it is -1)."""
        safe = self.safe_speed_scale
        if safe != NO_SAFE_SCALE:
            return f"clear at speed scale {safe:g}" + ("" if safe == self.scales[0].scale else
                                                       "; faster scales collide")
        hits = ", ".join(f"{v.scale:g} at {v.first_collision_time:.2f} s" for v in self.scales
                         if v.first_collision_time is not None)
        return f"no speed scale of the ladder is clear, not even stopping (first contact: {hits})"

    def to_json(self) -> dict:
        return {"safe_speed_scale": self.safe_speed_scale, "speed_scales": [v.to_json() for v in self.scales]}


def advise(dog: Watchdog, obstacles: Sequence[ObstaclePrediction], ladder: Sequence[float],
           timing: Timing | None = None, speed_change_time: float = 0.0, complete: bool = True) -> Advice:
    """Judge the cached plan run at every ladder scale (fastest first).

    timing: the check's timing model (default: the whole window on the nominal schedule, as offline); the
    advice is for the robot from then on. speed_change_time: how long (s) the robot may keep running at up
    to the plan's speed before it runs at the advised scale. complete=False stops at the first clear scale
    (what a switching logic needs; the slower scales are reported as not judged).
    Raises InputError for a ladder it cannot read, a method without a timing bound, or a check that cannot
    be done: the caller fails safe, never "clear"."""
    problem = _ladder_problem(tuple(ladder))
    if problem:
        raise InputError(problem)
    if not np.isfinite(speed_change_time) or speed_change_time < 0:
        raise InputError(f"speed_change_time must be finite and >= 0, got {speed_change_time}")
    if dog.plan is None or dog.sweep is None:
        raise InputError("no plan to advise on")
    if not isinstance(dog.sweep, conservative.ConservativeSweep):
        raise InputError(f"speed advice needs the conservative method (the {dog.settings.method} method states "
                         "no bound under re-timing)")
    start = time.perf_counter()
    sweep, window = dog.sweep, dog.plan.window
    timing = timing or Timing.whole_window(window)
    obstacles = list(obstacles)
    scales = [float(s) for s in ladder]
    # complete: every scale in one compiled pass; else the fastest alone (often clear), then the rest together
    batches = [scales] if complete else [scales[:1], scales[1:]]
    found: dict[float, ScaleVerdict] = {}
    for batch in batches:
        if batch and not (found and any(v.clear for v in found.values())):
            found.update(_judge(sweep, obstacles, timing, batch, window, speed_change_time))
    verdicts, cleared = [], False
    for s in scales:
        if s in found and not cleared:
            verdicts.append(found[s])
            cleared = not complete and bool(found[s].clear)
        else:  # complete=False: a scale slower than the first clear one is not judged (or its verdict not kept)
            verdicts.append(ScaleVerdict(s, None, None, None, [], None))
    return Advice(verdicts, (time.perf_counter() - start) * 1e3)


def _judge(sweep: conservative.ConservativeSweep, obstacles: list[ObstaclePrediction], timing: Timing,
           scales: list[float], window: tuple[float, float], speed_change_time: float) -> dict[float, ScaleVerdict]:
    """The runs at `scales` in one compiled pass: the moving ones against the plan's sweep on their virtual
    clocks, the stop against its stationary sweep (both in one sweep: `_held`); each run on its own when the
    pass together is refused as too large; without the kernel, numpy checks of re-timed copies."""
    moving = [s for s in scales if s > 0]
    c = anchor(timing, window[0])
    virtual = [virtual_timing(timing, s, window[0], speed_change_time) for s in moving]
    blocks = len(sweep.block_first)
    runs: list[tuple[Timing, float, float | None, float, int, int]] = [
        (v, sweep.window_start, s, c, 0, blocks) for v, s in zip(virtual, moving, strict=True)]
    wall, stop, inputs = (0.0, 0.0), None, None
    if 0.0 in scales:
        wall = stop_horizon(timing, window)
        stop = _held(sweep, stop_range(timing, window, speed_change_time), wall)
        runs.append((Timing.nominal(wall[0], wall), wall[0], None, wall[0], blocks, blocks + stop.blocks))
        inputs = stop.inputs
    if not obstacles:
        found: list[list[conservative.ConservativeVerdict]] | None = [[] for _ in runs]
    else:
        try:
            found = conservative.check_runs(sweep, obstacles, runs, inputs)
        except InputError:
            if len(runs) == 1:
                raise
            alone = [conservative.check_runs(sweep, obstacles, [run], inputs) for run in runs]
            found = None if any(f is None for f in alone) else [f[0] for f in alone if f is not None]
    if found is None:  # no kernel: each virtual timing's runs in one numpy check, the stop in another
        found = _numpy_runs(sweep, None if stop is None else stop.sweep(), obstacles, runs, c)
    out = {s: _scale_verdict(s, mine, c, _virtual_end(sweep, v))
           for s, v, mine in zip(moving, virtual, found, strict=False)}
    if 0.0 in scales:
        held = found[-1]
        first = min((v.first_collision_time for v in held if v.first_collision_time is not None), default=None)
        out[0.0] = ScaleVerdict(0.0, not any(v.collision for v in held), first,
                                min((v.min_separation for v in held), default=float("inf")),
                                sorted({g for v in held for g in v.at_risk_segments}), wall[1], tuple(held))
    return out


def _numpy_runs(sweep: conservative.ConservativeSweep, held: conservative.ConservativeSweep | None,
                obstacles: list[ObstaclePrediction], runs: list,
                c: float) -> list[list[conservative.ConservativeVerdict]]:
    """`_judge`'s runs without the compiled kernel: the moving runs sharing a virtual timing in one numpy check
    of re-timed copies (`retimed`), the stop against the stationary sweep alone."""
    groups: dict[Timing, list[float]] = {}
    for v, _, s, _, _, _ in runs:
        if s is not None:
            groups.setdefault(v, []).append(s)
    by_scale = {}
    for v, group in groups.items():
        found = conservative.check_obstacles(sweep, [retimed(o, c, s) for s in group for o in obstacles], v)
        by_scale.update({s: found[i * len(obstacles):(i + 1) * len(obstacles)] for i, s in enumerate(group)})
    return [by_scale[s] if s is not None else conservative.check_obstacles(held or sweep, obstacles, v)
            for v, _, s, _, _, _ in runs]


def anchor(timing: Timing, window_start: float) -> float:
    """The wall time the advised scale is counted from: the measurement (or, nominal, the check's time),
    not before the window's start (offline: the window's start w0)."""
    return max(timing.measured_at if timing.measured_at is not None else timing.now, float(window_start))


def virtual_timing(timing: Timing, scale: float, window_start: float, speed_change_time: float = 0.0) -> Timing:
    """The timing model of the plan run at `scale` > 0, on the virtual clock u = c + scale (t - c) (c: `anchor`).

    On that clock a rate of 1 is the advised scale. The robot is measured at progress [lo, hi] at m; it may
    keep running at up to the plan's rate for speed_change_time T, then runs between scale * min_speed_scale
    and scale, within timing_tolerance: tau <= hi + (c - m) + (1 - scale) T + (u - c) + tolerance and
    tau >= lo - scale * min_speed_scale * T + min_speed_scale (u - c) - tolerance, which is `Timing`'s model
    measured at c. Nominal (no measurement, no change time): exactly tau = u."""
    c = anchor(timing, window_start)
    measured = timing.measured_at
    carried = 0.0 if measured is None else c - measured  # a measurement before the window: carried to its start
    lo = timing.progress_lo - scale * timing.min_speed_scale * speed_change_time
    hi = timing.progress_hi + carried + (1.0 - scale) * speed_change_time
    now = c + scale * (timing.now - c)
    return Timing(now, lo, hi, timing.min_speed_scale, timing.tolerance, None if measured is None else c)


def retimed(obstacle: ObstaclePrediction, c: float, scale: float) -> ObstaclePrediction:
    """The obstacle on the virtual clock u = c + scale (t - c): samples moved, growth per second divided by the
    scale (its growth counts from its first sample, which moves with it). Position and size are affine in time
    between samples and held outside them, so the virtual obstacle at u is the real one at t."""
    # a copy of the instance's fields (and its cached frames and sample table: same positions and sizes) with the
    # times and growth rate replaced: the dataclass's own construction cost more than the check of the copy
    moved = object.__new__(ObstaclePrediction)
    moved.__dict__.update(obstacle.__dict__)
    moved.__dict__["times"] = c + scale * (obstacle.times - c)
    moved.__dict__["growth_rate"] = obstacle.growth_rate / scale
    return moved


def _scale_verdict(s: float, mine: list[conservative.ConservativeVerdict], c: float, end: float) -> ScaleVerdict:
    """The run at scale s > 0 from its obstacles' verdicts on the virtual clock (times mapped back to wall time)."""
    first = min((v.first_collision_time for v in mine if v.first_collision_time is not None), default=None)
    return ScaleVerdict(s, not any(v.collision for v in mine), None if first is None else c + (first - c) / s,
                        min((v.min_separation for v in mine), default=float("inf")),
                        sorted({g for v in mine for g in v.at_risk_segments}), c + (end - c) / s, tuple(mine), (c, s))


def _virtual_end(sweep: conservative.ConservativeSweep, virtual: Timing) -> float:
    """The latest virtual time at which the robot can still be in the plan: `Timing.occupancy`'s upper end of
    its last slab, for one slab in Python numbers (the arrays' fixed cost was a tenth of an advice)."""
    m, lead, tol, w0, progress_lo, progress_hi, speed, floor = virtual.occupancy_terms(sweep.window_start)
    end = float(sweep.slab_end[-1])
    cap = end - lead - tol
    lo = max(m, m + end - tol - progress_hi, cap if cap > w0 else -np.inf, floor)
    return max(max(m, w0) + (end - progress_lo + tol) / speed, lo)


def stop_range(timing: Timing, window: tuple[float, float], speed_change_time: float = 0.0) -> tuple[float, float]:
    """Plan times the robot can stand at when told to stop: its measured progress within the tolerance, and
    as far as it can run at the plan's rate during speed_change_time (offline: its start pose, w0)."""
    lo = timing.progress_lo - timing.tolerance
    hi = timing.progress_hi + timing.tolerance + speed_change_time
    if timing.measured_at is not None:
        hi += max(0.0, timing.now - timing.measured_at)  # it may have moved since it was measured
    return max(lo, window[0]), min(max(hi, window[0]), window[1])


def stop_horizon(timing: Timing, window: tuple[float, float]) -> tuple[float, float]:
    """Wall times a stopped robot is judged over: from the check (not before the window) until the plan
    would have ended at full speed from the slowest progress (offline: [w0, w1])."""
    floor = timing.now if timing.measured_at is not None else max(timing.now, window[0])
    c = anchor(timing, window[0])
    return floor, max(window[1], c + (window[1] - timing.progress_lo + timing.tolerance), floor)


MAX_HELD_SLABS = 1024  # about the most slabs of a stop's stationary sweep (held slabs x pieces); past it: longer pieces


def stationary_sweep(sweep: conservative.ConservativeSweep, tau: tuple[float, float],
                     wall: tuple[float, float], step: float | None = None) -> conservative.ConservativeSweep:
    """The slabs holding plan times tau = [lo, hi], each occupied over the whole of `wall`: a robot that
    stands somewhere in tau. A slab's capsules contain the robot at every plan time of the slab.

    Each held slab is repeated over consecutive pieces of `wall` of about `step` (default: the sweep's
    max_slab_duration; longer when more than MAX_HELD_SLABS slabs would be needed): the check bounds an
    obstacle's motion within a row's time span as an added distance, which a row spanning the whole window
    would pay in full. The union of the pieces is `wall`, so nothing is judged over less time. Piece by
    piece (every held slab over the first piece, then over the second...): the slabs, and so the blocks, start
    in time order, as the early check (`kernel_check`) needs."""
    keep, edges, count = held_slabs(sweep, tau, wall, step)
    held = dataclasses.replace(
        sweep, slab_start=np.repeat(edges[:-1], count), slab_end=np.repeat(edges[1:], count),
        slab_segment=sweep.slab_segment[keep], a=sweep.a[keep], b=sweep.b[keep], radius=sweep.radius[keep],
        sphere_centre=sweep.sphere_centre[keep], sphere_radius=sweep.sphere_radius[keep],
        motion_bound=sweep.motion_bound[keep], half_axis=sweep.half_axis[keep],
        robot_centre=sweep.robot_centre[keep], robot_radius=sweep.robot_radius[keep],
        boundaries=np.concatenate([edges[:1], np.repeat(edges[1:], count)]),
        capsule_table=None if sweep.capsule_table is None else sweep.capsule_table[keep], kernel_inputs=None)
    conservative._add_blocks(held)  # the block spheres of the first cut, as build_sweep makes them
    return held


def held_slabs(sweep: conservative.ConservativeSweep, tau: tuple[float, float], wall: tuple[float, float],
               step: float | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """The stop's held slabs: per held slab the plan slab it holds (piece-major: every slab holding tau over the
    first piece, then the second...), the pieces' edges (`held_edges`), and how many plan slabs hold tau."""
    first = int(np.clip(np.searchsorted(sweep.slab_end, tau[0], side="left"), 0, len(sweep.slab_end) - 1))
    last = int(np.clip(np.searchsorted(sweep.slab_start, tau[1], side="right") - 1, first, len(sweep.slab_end) - 1))
    count = last + 1 - first
    edges = held_edges(count, wall, sweep.window_start, sweep.settings.max_slab_duration if step is None else step)
    return np.tile(np.arange(first, last + 1), len(edges) - 1), edges, count


def held_edges(count: int, wall: tuple[float, float], origin: float, step: float) -> np.ndarray:
    """Edges of the time pieces of `wall` each of `count` held slabs is repeated over: the cells of a grid of
    `step` x 2^k from `origin` that meet `wall`, clipped to it, k the smallest that keeps the stationary sweep
    within MAX_HELD_SLABS. On one grid, a longer wall's pieces contain a shorter one's (a wider timing model
    never judges a piece over less time); an unbounded or empty wall is one piece."""
    span = wall[1] - wall[0]
    if not (np.isfinite(span) and span > 0 and step > 0):
        return np.array([wall[0], wall[1]], dtype=float)
    room = max(MAX_HELD_SLABS // max(count, 1), 1)
    cells = span / step + 2
    if cells > room:
        step *= 2.0 ** np.ceil(np.log2(cells / room))
    lo, hi = np.floor((wall[0] - origin) / step), np.ceil((wall[1] - origin) / step)
    edges = origin + step * np.arange(lo, max(hi, lo + 1) + 1)
    inner = edges[(edges > wall[0]) & (edges < wall[1])]
    return np.concatenate([[wall[0]], inner, [wall[1]]])


@dataclass
class _Stop:
    """The stop's held slabs for one (tau, wall): packed after the plan's slabs for the one compiled pass
    (`kernels.joined_inputs`: their capsules gathered from the plan's inputs, no sweep of their own, which cost as
    much again as the advice while the progress moved), their stationary sweep only for the numpy fallback."""

    plan: conservative.ConservativeSweep
    tau: tuple[float, float]
    wall: tuple[float, float]
    blocks: int
    inputs: tuple
    _sweep: conservative.ConservativeSweep | None = None

    def sweep(self) -> conservative.ConservativeSweep:
        if self._sweep is None:
            self._sweep = stationary_sweep(self.plan, self.tau, self.wall)
        return self._sweep


_HELD: dict[int, tuple] = {}  # id(plan sweep) -> (its weak ref, _Stop): per sweep, its last stop


def _held(sweep: conservative.ConservativeSweep, tau: tuple[float, float], wall: tuple[float, float]) -> _Stop:
    """The stop's held slabs (`stationary_sweep`'s, piece by piece) packed after the plan's, kept per plan sweep
    from its last stop while the times are the same (offline and between obstacle updates at one progress they
    are). Per sweep, so that watchdogs (threads) with plans of their own never evict each other's; the entry goes
    with its sweep."""
    entry = _HELD.get(id(sweep))
    if entry is not None and entry[0]() is sweep and (entry[1].tau, entry[1].wall) == (tau, wall):
        return entry[1]
    keep, edges, count = held_slabs(sweep, tau, wall)
    start, end = np.repeat(edges[:-1], count), np.repeat(edges[1:], count)
    blocks = conservative.block_spheres(sweep.robot_centre[keep], sweep.robot_radius[keep], start, end)
    stop = _Stop(sweep, tau, wall, len(blocks[0]), kernels.joined_inputs(sweep, keep, start, end, blocks))
    if entry is None or entry[0]() is not sweep:
        weakref.finalize(sweep, _HELD.pop, id(sweep), None)
    _HELD[id(sweep)] = (weakref.ref(sweep), stop)
    return stop
