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
import math
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np

from paci_watchdog.check import conservative, kernels
from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.obstacles import ObstaclePrediction
from paci_watchdog.core.plan import Plan
from paci_watchdog.core.settings import ladder_problem
from paci_watchdog.core.timing import Timing

NO_SAFE_SCALE = -1.0  # the safe speed scale when no ladder value is clear, not even stopping
_T = TypeVar("_T")
_ladder_problem = functools.lru_cache(maxsize=16)(ladder_problem)  # a ladder is read once, not per advice


@dataclass(slots=True)  # not frozen: a frozen dataclass's construction cost 1 us more, six per advice
class ScaleVerdict:
    """The plan run at one speed scale against every obstacle; times on the plan's clock (wall time, s)."""

    scale: float
    clear: bool | None  # None: not judged (the advice stopped at a faster clear scale)
    first_collision_time: float | None
    min_separation: float | None  # a lower bound (m); inf: nothing within reach; -inf: in contact (judged until
    # its first contact only: the early check)
    at_risk_segments: list[int]
    judged_until: float | None  # the run's horizon: the plan's end at this scale (the window's end for a stop)
    # per obstacle, the check's verdicts on the clock u = clock[0] + clock[1] (t - clock[0]) (`detail`), made when
    # asked for (for drawing)
    verdicts: Callable[[], tuple[conservative.ConservativeVerdict, ...]] = field(default=tuple, repr=False,
                                                                              compare=False)
    clock: tuple[float, float] = (0.0, 1.0)

    @property
    def detail(self) -> tuple[conservative.ConservativeVerdict, ...]:
        return self.verdicts()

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


@dataclass(slots=True)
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
    key = tuple(ladder)
    problem = _ladder_problem(key)
    if problem:
        raise InputError(problem)
    if not math.isfinite(speed_change_time) or speed_change_time < 0:
        raise InputError(f"speed_change_time must be finite and >= 0, got {speed_change_time}")
    if dog.plan is None or dog.sweep is None:
        raise InputError("no plan to advise on")
    if not isinstance(dog.sweep, conservative.ConservativeSweep):
        raise InputError(f"speed advice needs the conservative method (the {dog.settings.method} method states "
                         "no bound under re-timing)")
    start = time.perf_counter()
    sweep, plan = dog.sweep, dog.plan
    # the default: the watchdog's own (made once per plan, as its check's)
    timing = timing or dog.whole_window
    made = _ladder(sweep, plan, timing, key, float(speed_change_time))
    verdicts = _judge(sweep, list(obstacles), made, complete)
    # complete=False: the scales slower than the first clear one are not judged
    verdicts += [ScaleVerdict(s, None, None, None, [], None) for s in made.scales[len(verdicts):]]
    return Advice(verdicts, (time.perf_counter() - start) * 1e3)


def _judge(sweep: conservative.ConservativeSweep, obstacles: list[ObstaclePrediction], ladder: _Ladder,
           complete: bool = True) -> list[ScaleVerdict]:
    """The runs at the ladder's scales against the plan's one sweep: the moving ones on their virtual clocks, the stop
    against its held slabs after the plan's (`_held`), all in one compiled pass; complete=False: judged in order until
    one is clear (the stop last: judged only when every moving scale collides, as it mostly does when a check is
    flagged live: one pass, not a second one for the stop), the slower ones left out (the verdicts are of the ladder's
    first scales). Without the kernel, numpy checks of re-timed copies. What does not depend on the obstacles (the
    runs, their ends, the stop's held slabs, the kernel header's runs) is the `_Ladder`, made once per timing."""
    moving, c, timing = ladder.moving, ladder.anchor, ladder.timing
    out: list[ScaleVerdict] = []
    found: list[conservative.Reduced] | None
    if not obstacles:  # nothing to meet: every run clear
        found = [(False, None, float("inf"), [], tuple)] * ((len(moving) + ladder.stops) if complete else 1)
    else:  # complete=False: judged in order until one is clear (the stop, last, only when every moving one collides)
        runs, stop, header, inputs = ladder.kernel_runs(sweep)
        found = _compiled(sweep, obstacles, runs, stop, not complete, header, inputs)
        if found is None:  # no kernel, or the pass refused: `_pass` judges them
            found = [(f.collision, f.first_collision_time, f.min_separation, f.at_risk_segments, f.verdicts)
                     for f in _pass(sweep, obstacles, runs, stop, not complete, timing, ladder.window[0],
                                    ladder.speed_change_time, header, inputs)]
        cleared = None if complete else next((i for i, f in enumerate(found) if not f[0]), None)
        if cleared is not None:
            del found[cleared + 1:]  # the slower scales are not judged (or their runs not kept)
    for s, last, (collision, first, separation, segments, verdicts) in zip(moving, ladder.ends, found, strict=False):
        out.append(ScaleVerdict(s, not collision, None if first is None else c + (first - c) / s, separation, segments,
                                last, verdicts, (c, s)))
    if len(found) > len(moving):
        collision, first, separation, segments, verdicts = found[-1]
        out.append(ScaleVerdict(0.0, not collision, first, separation, segments, ladder.stop_end, verdicts))
    return out


def _compiled(sweep: conservative.ConservativeSweep, obstacles: list[ObstaclePrediction], runs: list[kernels.Run],
              stop: _Stop | None, until_clear: bool, header: kernels.RunHeader,
              inputs: tuple | None) -> list[conservative.Reduced] | None:
    """`_pass`'s one compiled pass, its runs' reductions straight from the kernel's outputs; None without the kernel
    or when the pass was refused as too large (`_pass` then judges the runs one by one)."""
    checked = _kernel_pass(sweep, obstacles, runs, stop, until_clear, header, inputs)
    if checked is None or checked.status != 0:
        return None
    return conservative.run_reductions(checked, obstacles, len(runs))


def _kernel_pass(sweep: conservative.ConservativeSweep, obstacles: list[ObstaclePrediction], runs: list[kernels.Run],
                 stop: _Stop | None, until_clear: bool, header: kernels.RunHeader | None,
                 inputs: tuple | None) -> kernels.Checked | None:
    """The runs' one compiled pass (None without the kernel): the stop's held slabs appended by the kernel from
    their tail unless `inputs` already hold them packed."""
    return kernels.check_runs(sweep, obstacles, runs, conservative.REFINE_BAND, conservative.MAX_ROWS, inputs,
                              until_clear, None if stop is None or inputs is not None else stop.tail, header)


@dataclass(slots=True)
class _Ladder:
    """What every advice on one plan sweep with one timing, ladder and change time shares, whatever the obstacles:
    the moving runs (their virtual timings' occupancy terms), each run's horizon on the wall clock, and, made when
    first needed, the stop's held slabs and the kernel header's runs part. Offline (the whole window's timing) and
    between progress updates it is the same for every advice: made once, not per advice."""

    plan: Plan  # the plan the sweep was made from (its window)
    timing: Timing
    key: tuple  # the ladder as given
    scales: tuple[float, ...]
    speed_change_time: float
    window: tuple[float, float]
    moving: list[float]
    anchor: float
    runs: list[kernels.Run]  # the moving runs
    ends: list[float]  # per moving run the wall time it is judged until (the plan's end at its scale)
    stops: int  # 1 when the ladder holds the stop
    stop_end: float  # the stop's horizon's end
    _kernel: tuple | None = None
    _joined: bool = False

    def kernel_runs(self, sweep: conservative.ConservativeSweep) -> tuple[list[kernels.Run], _Stop | None,
                                                                          kernels.RunHeader, tuple | None]:
        """Every run (the stop's last) for the compiled pass, the stop's held slabs, the kernel's header of those
        runs (`kernels.RunHeader`) and the sweep's packed inputs: the first time the plan's own with the held slabs
        in the header's tail (the kernel appends them in place: made per measured progress live, packing them
        cost more than that), from the second on the plan's with the held slabs packed after it (`_Stop.inputs`,
        made once here: the kernel's appending them cost ~3 us an advice; the same numbers to the bit)."""
        if self._kernel is None:
            runs, stop = list(self.runs), None
            if self.stops:
                stop = _held(sweep, stop_range(self.timing, self.window, self.speed_change_time),
                             stop_horizon(self.timing, self.window))
                runs.append(stop.run)
            self._kernel = (runs, stop, kernels.RunHeader(runs, () if stop is None else stop.tail), None)
        elif not self._joined:
            self._joined = True
            runs, stop = self._kernel[:2]
            if stop is not None:
                self._kernel = (runs, stop, kernels.RunHeader(runs), stop.inputs)
        return self._kernel


def _make_ladder(sweep: conservative.ConservativeSweep, plan: Plan, timing: Timing, key: tuple,
                 speed_change_time: float) -> _Ladder:
    """`_Ladder` of a timing: one Timing per distinct virtual timing; with no change time and the check at the anchor
    (offline) the scale only multiplies zeros in `_virtual_fields`: every scale's is the first one's."""
    window = plan.window
    scales = tuple(float(s) for s in key)
    moving = [s for s in scales if s > 0]
    c = anchor(timing, window[0])
    w0, blocks, end = sweep.window_start, len(sweep.block_first), float(sweep.slab_end[-1])
    fields: tuple | None = None
    made: tuple[float, ...] = ()
    runs: list[kernels.Run] = []
    ends: list[float] = []
    last = 0.0
    alike = speed_change_time == 0.0 and timing.now == c
    for s in moving:
        mine = fields if alike and fields is not None else _virtual_fields(timing, s, c, speed_change_time)
        if mine is not fields and mine != fields:
            fields, made = mine, Timing(*mine).occupancy_terms(w0)
            last = _run_end(made, end)
        runs.append((made, s, c, 0, blocks))
        ends.append(c + (last - c) / s)
    return _Ladder(plan, timing, key, scales, speed_change_time, window, moving, c, runs, ends, int(0.0 in scales),
                   stop_horizon(timing, window)[1])


def _last_per_sweep(cache: dict[int, tuple[weakref.ref, _T]], sweep: conservative.ConservativeSweep,
                    fits: Callable[[_T], bool], make: Callable[[], _T]) -> _T:
    """The sweep's entry in `cache` while `fits` says it still does, else a new one from `make`: per sweep its last
    one (offline and between progress updates every advice asks for the same), so that watchdogs (threads) with plans
    of their own never evict each other's; the entry goes with its sweep."""
    entry = cache.get(id(sweep))
    if entry is not None and entry[0]() is sweep and fits(entry[1]):
        return entry[1]
    made = make()
    if entry is None or entry[0]() is not sweep:
        weakref.finalize(sweep, cache.pop, id(sweep), None)
    cache[id(sweep)] = (weakref.ref(sweep), made)
    return made


_LADDERS: dict[int, tuple[weakref.ref, _Ladder]] = {}  # id(plan sweep) -> (its weak ref, its last _Ladder)


def _ladder(sweep: conservative.ConservativeSweep, plan: Plan, timing: Timing, key: tuple,
            speed_change_time: float) -> _Ladder:
    """The sweep's `_Ladder` for these arguments (key: the ladder as given): its last one while they are the same,
    else a new one."""
    def fits(kept: _Ladder) -> bool:
        return (kept.plan is plan and (kept.timing is timing or kept.timing == timing)
                and kept.speed_change_time == speed_change_time and kept.key == key)

    return _last_per_sweep(_LADDERS, sweep, fits, lambda: _make_ladder(sweep, plan, timing, key, speed_change_time))


def _pass(sweep: conservative.ConservativeSweep, obstacles: list[ObstaclePrediction], runs: list[kernels.Run],
          stop: _Stop | None, until_clear: bool, timing: Timing, window_start: float,
          speed_change_time: float, header: kernels.RunHeader | None = None,
          inputs: tuple | None = None) -> list[conservative.RunFound]:
    """Runs in one compiled pass (until_clear: in order until one is clear, the later ones left out), the stop's
    (scale None) on its held slabs; each run on its own when the pass together is refused as too large; without
    the kernel, numpy checks of re-timed copies. InputError when a run alone is refused. header, inputs: the kernel's
    header of these runs and the stop's held slabs, and the sweep's packed inputs, made once (`_Ladder.kernel_runs`;
    inputs given: the held slabs packed in them)."""
    try:
        found = _kernel_pass(sweep, obstacles, runs, stop, until_clear, header, inputs)
        if found is not None:  # until_clear: the runs after the first clear one empty (no contact)
            return conservative.run_found(found, obstacles, len(runs))
    except InputError:
        if len(runs) == 1:
            raise
        alone: list[conservative.RunFound] = []
        for run in runs:
            alone += _pass(sweep, obstacles, [run], stop, False, timing, window_start, speed_change_time)
            if until_clear and not alone[-1].collision:
                break
        return alone
    if until_clear and len(runs) > 1:  # as the kernel: the fastest alone first (often clear), the rest only if not
        fastest = _numpy_runs(sweep, obstacles, runs[:1], None, timing, window_start, speed_change_time)
        if not fastest[0].collision:
            return fastest
        return fastest + _numpy_runs(sweep, obstacles, runs[1:], stop, timing, window_start, speed_change_time)
    return _numpy_runs(sweep, obstacles, runs, stop, timing, window_start, speed_change_time)


def _numpy_runs(sweep: conservative.ConservativeSweep, obstacles: list[ObstaclePrediction], runs: list[kernels.Run],
                stop: _Stop | None, timing: Timing, window_start: float,
                speed_change_time: float) -> list[conservative.RunFound]:
    """`_pass` without the compiled kernel: the moving runs sharing a virtual timing in one numpy check of re-timed
    copies (`retimed`), the stop against its stationary sweep alone (every run judged)."""
    c = anchor(timing, window_start)
    groups: dict[Timing, list[float]] = {}
    for _, s, _, _, _ in runs:
        if s is not None:
            groups.setdefault(virtual_timing(timing, s, window_start, speed_change_time), []).append(s)
    by_scale: dict[float | None, list[conservative.ConservativeVerdict]] = {}
    for v, group in groups.items():
        found = conservative.check_obstacles(sweep, [retimed(o, c, s) for s in group for o in obstacles], v)
        by_scale.update({s: found[i * len(obstacles):(i + 1) * len(obstacles)] for i, s in enumerate(group)})
    if stop is not None:
        by_scale[None] = conservative.check_obstacles(stop.sweep(), obstacles, Timing.nominal(stop.wall[0], stop.wall))
    return [conservative.RunFound.of(by_scale[s]) for _, s, _, _, _ in runs]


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
    return Timing(*_virtual_fields(timing, scale, anchor(timing, window_start), speed_change_time))


def _virtual_fields(timing: Timing, scale: float, c: float,
                    speed_change_time: float) -> tuple[float, float, float, float, float, float | None]:
    """`virtual_timing`'s Timing as its fields (now, progress_lo, progress_hi, min_speed_scale, tolerance,
    measured_at), c its `anchor`: plain numbers, so that the scales sharing one (offline: all) make it once."""
    measured = timing.measured_at
    carried = 0.0 if measured is None else c - measured  # a measurement before the window: carried to its start
    lo = timing.progress_lo - scale * timing.min_speed_scale * speed_change_time
    hi = timing.progress_hi + carried + (1.0 - scale) * speed_change_time
    now = c + scale * (timing.now - c)
    return now, lo, hi, timing.min_speed_scale, timing.tolerance, None if measured is None else c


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


def _run_end(terms: Sequence[float], end: float) -> float:
    """`Timing.occupancy`'s upper end of a slab ending at plan time `end`, from the timing's occupancy terms, in
    Python numbers (the arrays' fixed cost was a tenth of an advice)."""
    m, lead, tol, w0, progress_lo, progress_hi, speed, floor = terms
    cap = end - lead - tol
    lo = max(m, m + end - tol - progress_hi, cap if cap > w0 else -math.inf, floor)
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
    first, count, edges = held_range(sweep, tau, wall, step)
    return np.tile(np.arange(first, first + count), len(edges) - 1), edges, count


def held_range(sweep: conservative.ConservativeSweep, tau: tuple[float, float], wall: tuple[float, float],
               step: float | None = None) -> tuple[int, int, np.ndarray]:
    """`held_slabs` as the first plan slab holding tau, how many do, and the pieces' edges."""
    final = len(sweep.slab_end) - 1  # np.clip of a scalar costs 8 us: Python's min and max
    first = min(max(int(np.searchsorted(sweep.slab_end, tau[0], side="left")), 0), final)
    last = min(max(int(np.searchsorted(sweep.slab_start, tau[1], side="right")) - 1, first), final)
    count = last + 1 - first
    return first, count, held_edges(count, wall, sweep.window_start,
                                    sweep.settings.max_slab_duration if step is None else step)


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
    """The stop's held slabs for one (tau, wall): the plan slabs first..first+count-1 over the pieces `edges`, appended
    to the plan's for the one compiled pass as a few numbers (`kernels.held_tail`: the kernel makes them and their
    blocks from the plan's own compiled inputs; a sweep of their own cost as much again as the advice while the
    progress moved, and gathering and packing them in numpy more than the kernel's pass over them); their
    stationary sweep only for the numpy fallback."""

    plan: conservative.ConservativeSweep
    tau: tuple[float, float]
    wall: tuple[float, float]
    first: int
    count: int
    edges: np.ndarray
    blocks: int = 0  # held blocks (made in __post_init__, as the tail and the run)
    tail: np.ndarray = field(default_factory=lambda: np.empty(0))
    run: kernels.Run = ((), None, 0.0, 0, 0)  # the stop's run: on the wall clock as it is, from the horizon's start
    _sweep: conservative.ConservativeSweep | None = None

    def __post_init__(self) -> None:
        self.blocks = -(-self.count * (len(self.edges) - 1) // conservative.BLOCK)
        self.tail = kernels.held_tail(self.first, self.count, self.edges, conservative.BLOCK)
        wall, blocks = self.wall, len(self.plan.block_first)
        self.run = (Timing.nominal(wall[0], wall).occupancy_terms(wall[0]), None, wall[0], blocks,
                    blocks + self.blocks)

    def sweep(self) -> conservative.ConservativeSweep:
        if self._sweep is None:
            self._sweep = stationary_sweep(self.plan, self.tau, self.wall)
        return self._sweep

    @property
    def inputs(self) -> tuple:
        """The plan's compiled inputs with the held slabs and their blocks packed after its own
        (`kernels.joined_inputs`, in numpy): what the kernel makes from the tail, for the tests."""
        keep = np.tile(np.arange(self.first, self.first + self.count), len(self.edges) - 1)
        start, end = np.repeat(self.edges[:-1], self.count), np.repeat(self.edges[1:], self.count)
        blocks = conservative.block_spheres(self.plan.robot_centre[keep], self.plan.robot_radius[keep], start, end)
        return kernels.joined_inputs(self.plan, keep, start, end, blocks)


_HELD: dict[int, tuple[weakref.ref, _Stop]] = {}  # id(plan sweep) -> (its weak ref, its last _Stop)


def _held(sweep: conservative.ConservativeSweep, tau: tuple[float, float], wall: tuple[float, float]) -> _Stop:
    """The stop's held slabs (`stationary_sweep`'s, piece by piece) after the plan's, kept per plan sweep from its
    last stop while the times are the same (offline and between obstacle updates at one progress they are:
    `_last_per_sweep`)."""
    def fits(kept: _Stop) -> bool:
        return (kept.tau, kept.wall) == (tau, wall)

    def make() -> _Stop:
        first, count, edges = held_range(sweep, tau, wall)
        return _Stop(sweep, tau, wall, first, count, edges)

    return _last_per_sweep(_HELD, sweep, fits, make)
