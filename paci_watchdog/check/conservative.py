"""Conservative method: every approximation of the paper's pipeline replaced by a stated bound.

Robot: per time slab and collision geometry, a capsule that contains the geometry for every
instant of the slab, as the controller executes the plan (linear, cubic or quintic pieces):
  * the capsule is fitted at load to the geometry's vertices, so it contains its convex hull;
  * per slab, the Bernstein range [lo, hi] of every joint's polynomial contains every value it takes
    (overshoot included); the capsule sits at the middle of that box and any point of the link is
    within 0.5 * sum_j (hi_j - lo_j) * reach_j of it (reach_j bounds the distance from joint j's
    axis), which is added to the radius. Slabs are subdivided until this bound is about
    `interpolation_tolerance` (the resolution follows the plan's joint-space speed);
  * joint position uncertainty sigma adds sigma * sum_j reach_j, and `safety_margin` is added.
Timing: a slab of plan times [a, b] can be occupied at the wall times the timing model allows
(`timing.Timing`: nominal, or from measured progress with slower and late/early execution).
Obstacle: the solid ellipsoid of the scenario semantics (held before its first and after its last
sample, still growing) over each interval where it can coincide with a slab, split at its samples
so the frame is constant and centre and extents move linearly: the largest extents of the interval,
the growth at its middle, and the centre's motion and further growth as an added distance.
Comparison: a separating-plane lower bound on the segment-to-ellipsoid distance (any unit normal n
gives min_seg(n.x) - h_E(n) <= distance), refined by alternating support/closest points. A pair is
reported as colliding when that lower bound minus the radii is <= 0, so nothing slips between
cells or time bins: there are none.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from paci_watchdog.check import kernels, narrow_numpy
from paci_watchdog.check.sweep import CAPSULE_TABLE_ROWS, ConservativeSweep, capsule_table
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.obstacles import ObstaclePrediction
from paci_watchdog.core.plan import DEGREE, Plan, bernstein, subdivide
from paci_watchdog.core.settings import WatchdogSettings
from paci_watchdog.core.timing import Timing

# Pairs whose first separating-plane bound is within this of contact get the iterative refinement:
# it decides contact (no false alarms from a loose bound) and tightens the separation where it
# matters for slowing down; farther pairs keep the first bound, still a valid lower bound.
REFINE_BAND = 0.05


PATH_SAMPLES = 8  # sub-steps per piece used to estimate joint path length when choosing the subdivision
# q(u_(i+1)) - q(u_i) = sum_k (u_(i+1)^k - u_i^k) e_k at u_i = i / PATH_SAMPLES: the sub-steps from a piece's
# power coefficients in u (Plan.unit_coefficients)
_PATH_STEPS = np.diff(np.linspace(0.0, 1.0, PATH_SAMPLES + 1)[:, None] ** np.arange(DEGREE + 1)[None, :], axis=0)


def _slab_counts(robot: RobotModel, plan: Plan, reach: np.ndarray, settings: WatchdogSettings,
                 unit: np.ndarray | None = None) -> np.ndarray:
    """Slabs per piece (floats, whole numbers; inf or NaN for a motion too large to measure): the motion
    bound over each slab about <= interpolation_tolerance, each slab <= max_slab_duration. Only the
    subdivision depends on this estimate; the bound itself is exact.
    unit: the plan's `unit_coefficients()` when the caller has them."""
    unit = plan.unit_coefficients() if unit is None else unit
    durations = plan.piece_end - plan.piece_start
    # einsum, not a matrix product: one over all pieces would be large enough for a multi-threaded BLAS call
    moves = np.einsum("sk,knm->snm", _PATH_STEPS, unit)  # (S, ncoord, M) per sub-step
    path = np.abs(moves).sum(axis=0)[robot.joint_q_index]  # (J, M) joint path length per piece
    estimate = 0.5 * np.einsum("jc,jm->cm", reach, path).max(axis=0)
    tol = max(settings.interpolation_tolerance, 1e-6)
    with np.errstate(over="ignore", invalid="ignore"):  # a motion too large to measure: inf or NaN, refused
        return np.maximum.reduce([np.ones(len(durations)), np.ceil(estimate / tol),
                                  np.ceil(durations / max(settings.max_slab_duration, 1e-6))])


def _plan_reach(robot: RobotModel, plan: Plan, settings: WatchdogSettings,
                unit: np.ndarray | None = None) -> np.ndarray:
    """Reach (J, C) over the coordinate range the controller's pieces span (overshoot included: the
    Bernstein range of each whole piece), widened by the prismatic uncertainty: a prismatic joint's
    travel comes from the plan itself. unit: the plan's `unit_coefficients()` when the caller has them."""
    control = bernstein(plan.unit_coefficients() if unit is None else unit)  # (6, ncoord, M)
    widen = np.zeros(robot.ncoord)
    widen[robot.joint_q_index[robot.joint_is_prismatic]] = settings.prismatic_uncertainty
    lo, hi = control.min(axis=0).min(axis=1), control.max(axis=0).max(axis=1)
    return robot.capsule_reach_for(lo - widen, hi + widen)[1:]


def build_sweep(robot: RobotModel, plan: Plan, settings: WatchdogSettings) -> ConservativeSweep:
    """Build the slab capsules for a plan; the subdivision follows the joints' path per piece.

    Per slab, the Bernstein range [lo, hi] of every joint's polynomial over the slab contains every
    value the controller passes through (overshoot included): the capsule is placed at the middle
    of that box and inflated by 0.5 * sum_j (hi_j - lo_j) * reach_j, which bounds how far any point
    of the link can be from there anywhere in the box.
    """
    if not robot.capsules:
        raise InputError(f"robot '{robot.name}' has no collision geometry: the conservative method needs it")
    unit = plan.unit_coefficients()  # (6, ncoord, M): each piece as a polynomial on u in [0, 1]
    reach = _plan_reach(robot, plan, settings, unit)
    counts = _slab_counts(robot, plan, reach, settings, unit)  # floats: a huge motion must not wrap an integer
    needed = float(counts.sum())
    if not needed <= settings.max_slabs:  # NaN too: a motion too large to measure
        if np.isfinite(needed):
            text = f"{needed:.0f}" if needed < 1e15 else f"{needed:.3g}"
        else:
            text = "more than can be counted"
        values = [np.abs(plan.positions).max(initial=0.0)] + [
            np.nanmax(np.abs(rows), initial=0.0) for rows in (plan.velocities, plan.accelerations) if rows is not None]
        raise InputError(f"plan needs {text} slabs at interpolation_tolerance={settings.interpolation_tolerance} m"
                         f" and max_slab_duration={settings.max_slab_duration} s; the limit is max_slabs="
                         f"{settings.max_slabs}: refusing rather than building an unbounded sweep (its largest "
                         f"position, velocity or acceleration is {max(values):.3g}, its duration "
                         f"{plan.window[1] - plan.window[0]:.3g} s)")
    slab_capsules = needed * (len(robot.capsules) + 1)  # a slab's own fields take about one capsule's
    if slab_capsules > MAX_SLAB_CAPSULES:  # max_slabs may allow far more than memory holds
        raise InputError(f"plan needs {needed:.0f} slabs x {len(robot.capsules)} capsules at interpolation_tolerance="
                         f"{settings.interpolation_tolerance} m and max_slab_duration={settings.max_slab_duration} s: "
                         f"{slab_capsules:.0f} slab capsules (one more per slab for its own fields), about "
                         f"{slab_capsules * SLAB_CAPSULE_BYTES / 1e9:.0f} GB; the limit is "
                         f"{MAX_SLAB_CAPSULES} whatever max_slabs ({settings.max_slabs}) allows: refusing rather than "
                         "allocating it")
    pieces = counts.astype(np.int64)
    total = int(pieces.sum())
    piece = np.repeat(np.arange(len(pieces)), pieces)
    first = np.cumsum(pieces) - pieces
    local = np.arange(total) - np.repeat(first, pieces)
    count = pieces[piece]
    p_start, duration = plan.piece_start[piece], (plan.piece_end - plan.piece_start)[piece]
    start = p_start + duration * local / count
    end = p_start + duration * (local + 1) / count
    end[np.cumsum(pieces) - 1] = plan.piece_end  # exact piece ends
    boundaries = np.concatenate([start, end[-1:]])
    uncertainty = robot.uncertainty_radius(reach, settings.joint_uncertainty, settings.prismatic_uncertainty)
    caps = len(robot.capsules)
    out = _SlabCapsules(np.empty((total, caps, 3)), np.empty((total, caps, 3)), np.empty((total, caps)),
                        np.empty((total, caps, 3)), np.empty((total, caps)), np.empty(total),
                        np.empty((total, caps, 3)), np.empty((total, 3)), np.empty(total),
                        np.empty((total, CAPSULE_TABLE_ROWS, caps)))
    x0, width = local / count, 1.0 / count  # slab k is u in [x0, x0 + width] of its piece
    step = _chunk(robot)
    for first_slab in range(0, total, step):
        chunk = slice(first_slab, first_slab + step)
        _slab_capsules(robot, unit[:, :, piece[chunk]], x0[chunk], width[chunk], reach, uncertainty, settings,
                       out, chunk)
    sweep = ConservativeSweep(start, end, plan.piece_segment[piece], out.a, out.b, out.radius, out.sphere_centre,
                              out.sphere_radius, out.motion_bound, out.half_axis, out.robot_centre, out.robot_radius,
                              boundaries, settings, capsule_table=out.capsule_table)
    _add_blocks(sweep)
    return sweep


# A sweep holds about SLAB_CAPSULE_BYTES per capsule and slab at its build's peak (176 bytes: 22 floats), and per
# slab its own fields (times, indices, its robot sphere: 190 bytes, whatever its capsules), counted as one more
# capsule (2e6 slabs of the UR5's 8 capsules: 3.2 GB; a one-capsule robot's slab takes 366 bytes, not 200); beyond
# MAX_SLAB_CAPSULES (about 4.5 GB) it is refused before allocating, whatever max_slabs says
MAX_SLAB_CAPSULES = 25_000_000
SLAB_CAPSULE_BYTES = 180

# Slabs per pass of the per-slab work (about 0.2 ms of fixed cost per pass): its temporaries stay in
# cache, and its matrix products stay small enough for OpenBLAS to run them on the calling thread
# (m * n * k <= 2^18; a multi-threaded product on a loaded 2-core machine waits for its second thread,
# whose spinning then slows the rest of the build down too: 2-3 times slower builds were measured).
CHUNK = 1024
SINGLE_THREAD_PRODUCT = 2**18


def _chunk(robot: RobotModel) -> int:
    """Slabs per pass: CHUNK, fewer for a robot whose products per slab are wide (many capsules)."""
    per_slab = max(robot.fk_product_size, len(robot.capsules) * len(robot.joint_q_index))
    return int(np.clip(SINGLE_THREAD_PRODUCT // max(per_slab, 1), 64, CHUNK))


@dataclass
class _SlabCapsules:
    """The per-slab fields of a ConservativeSweep, filled a chunk of slabs at a time."""

    a: np.ndarray
    b: np.ndarray
    radius: np.ndarray
    sphere_centre: np.ndarray
    sphere_radius: np.ndarray
    motion_bound: np.ndarray
    half_axis: np.ndarray
    robot_centre: np.ndarray
    robot_radius: np.ndarray
    capsule_table: np.ndarray


def _slab_capsules(robot: RobotModel, unit: np.ndarray, x0: np.ndarray, width: np.ndarray, reach: np.ndarray,
                   uncertainty: np.ndarray, settings: WatchdogSettings, out: _SlabCapsules, rows: slice) -> None:
    """Capsules of the slabs `rows`: unit (6, ncoord, R) their pieces' coefficients in u, each slab
    u in [x0, x0 + width]. Coordinate-major ((..., R) rows over the slabs), so that every step is one
    operation on whole rows; written to `out` in the sweep's (K, ...) layout."""
    control = bernstein(subdivide(unit, x0, width))  # (6, ncoord, R) Bernstein control values per slab
    lo, hi = control.min(axis=0), control.max(axis=0)  # (ncoord, R)
    a, b = robot.capsule_ends(0.5 * (lo + hi))  # (3, C, R)
    motion = 0.5 * (reach.T @ (hi - lo)[robot.joint_q_index])  # (C, R)
    radius = robot.capsule_radius[:, None] + motion + uncertainty[:, None] + settings.safety_margin
    centre = 0.5 * (a + b)
    half = 0.5 * (b - a)
    sphere_radius = _norm3(half) + radius  # (C, R)
    robot_centre = 0.5 * (centre.min(axis=1) + centre.max(axis=1))  # (3, R)
    out.robot_radius[rows] = (_norm3(centre - robot_centre[:, None, :]) + sphere_radius).max(axis=0)
    out.motion_bound[rows] = motion.max(axis=0)
    for name, value in (("a", a), ("b", b), ("radius", radius), ("sphere_centre", centre),
                        ("sphere_radius", sphere_radius), ("half_axis", half), ("robot_centre", robot_centre)):
        getattr(out, name)[rows] = value.T
    out.capsule_table[rows] = capsule_table(out.sphere_centre[rows], out.sphere_radius[rows], out.half_axis[rows],
                                            out.radius[rows])


def _norm3(v: np.ndarray) -> np.ndarray:
    """Euclidean norm over the first axis (of length 3), in np.linalg.norm's order of summation."""
    return np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


BLOCK = 16  # slabs per block of the first cut
MAX_ROWS = 250_000  # (slab, obstacle interval) pairs in one check beyond which it is refused (fail safe):
# about 100 times a busy cell's work; past it a verdict would come too late to act on


def _add_blocks(sweep: ConservativeSweep) -> None:
    """Spheres around blocks of consecutive slabs: a far obstacle is settled per block, not per slab."""
    (sweep.block_first, sweep.block_count, sweep.block_centre, sweep.block_radius, sweep.block_start,
     sweep.block_end) = block_spheres(sweep.robot_centre, sweep.robot_radius, sweep.slab_start, sweep.slab_end)


def block_spheres(robot_centre: np.ndarray, robot_radius: np.ndarray, slab_start: np.ndarray,
                  slab_end: np.ndarray) -> tuple[np.ndarray, ...]:
    """The blocks of BLOCK consecutive slabs (first, count, centre, radius, start, end) of slabs with these
    robot spheres and times: `_add_blocks`, on arrays (the speed advice's stop packs its slabs without a sweep)."""
    total = len(slab_start)
    first = np.arange(0, total, BLOCK)
    count = np.minimum(BLOCK, total - first)
    lo = np.minimum.reduceat(robot_centre - robot_radius[:, None], first, axis=0)
    hi = np.maximum.reduceat(robot_centre + robot_radius[:, None], first, axis=0)
    centre = 0.5 * (lo + hi)
    owner = np.repeat(np.arange(len(first)), count)
    reach = _norm3((robot_centre - centre[owner]).T) + robot_radius
    return first, count, centre, np.maximum.reduceat(reach, first), slab_start[first], slab_end[first + count - 1]


_EMPTY_DETAIL = {"hits": np.empty((0, 4)), "rows": np.empty((0, 3)), "row_slab": np.empty(0, dtype=np.int64),
                 "far": np.empty((0, 3)), "inside": np.empty((0, 4))}


class _DetailArray:
    """A verdict's detail array of the attribute's name, read through the verdict's `detail` when asked for."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, verdict: ConservativeVerdict, owner: type | None = None) -> np.ndarray:
        return verdict.detail(self.name)


@dataclass
class ConservativeVerdict:
    """One obstacle's verdict; the contacts and the separation timeline as the check left them.

    The detail arrays come from `detail` when read: hits (M, 4) start, end, capsule, slab; rows (R, 3)
    start, end, separation per row; row_slab (R,) each row's slab; far (F, 3) block pairs settled as far;
    inside (G, 4) start, end, block, separation. Read on demand because the node reads them only to draw:
    slicing them out per obstacle cost several percent of a re-check."""

    collision: bool
    first_collision_time: float | None
    at_risk_segments: list[int]
    min_separation: float
    detail: Callable[[str], np.ndarray] = field(default=_EMPTY_DETAIL.__getitem__, repr=False, compare=False)

    hits = _DetailArray()
    rows = _DetailArray()
    row_slab = _DetailArray()
    far = _DetailArray()
    inside = _DetailArray()

    @property
    def colliding_slabs(self) -> np.ndarray:
        """(M, 2) [start, end] wall-time intervals (plan clock) of possible contact."""
        return self.hits[:, :2]

    @property
    def colliding_capsules(self) -> np.ndarray:
        """(M,) capsule index per colliding interval (the closest; 0 for a block inside the obstacle)."""
        return self.hits[:, 2].astype(int)

    @property
    def colliding_slab_index(self) -> np.ndarray:
        """(M,) robot slab per colliding interval."""
        return self.hits[:, 3].astype(int)

    @property
    def timeline(self) -> np.ndarray:
        """(S, 3) start, end, separation lower bound of everything checked, by start time."""
        timeline = np.vstack([self.rows, self.far, self.inside[:, [0, 1, 3]]])
        return timeline[np.argsort(timeline[:, 0], kind="stable")]


@dataclass
class _Rows:
    """Pairs (robot slab, obstacle interval) that can coincide in time and space, for one obstacle,
    and the coarse bounds of the (slab block, interval) pairs that were too far to look closer."""

    k: np.ndarray  # (R,) robot slab
    t0: np.ndarray  # (R,) wall-time interval where both can be there
    t1: np.ndarray
    frame: np.ndarray  # (R, 3, 3)
    centre: np.ndarray  # (R, 3) obstacle centre at the interval's middle
    extra: np.ndarray  # (R,) obstacle motion + growth within the interval, as an added distance
    semi: np.ndarray  # (R, 3) semi-axes (largest of the interval's ends) at the middle
    far: np.ndarray  # (F, 3) start, end, separation lower bound of the pairs left at block level
    inside: np.ndarray  # (G, 3) start, end, block of pairs whose block lies inside the obstacle throughout
    inside_separation: np.ndarray  # (G,) a lower bound (negative) for those


def _pairs(lo: np.ndarray, hi: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                       np.ndarray]:
    """Each time interval [lo, hi] split by the obstacle's intervals j = [s[j-1], s[j]] (s[-1] = -inf,
    s[S] = +inf): (row -> interval index, j, t0, t1)."""
    first = np.searchsorted(times, lo, side="right")
    last = np.maximum(np.searchsorted(times, hi, side="left"), first)
    counts = last - first + 1
    owner = np.repeat(np.arange(len(lo)), counts)
    j = np.repeat(first, counts) + (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts))
    bounds = np.concatenate([[-np.inf], times, [np.inf]])
    return owner, j, np.maximum(lo[owner], bounds[j]), np.minimum(hi[owner], bounds[j + 1])


def _obstacle_bounds(obstacle: ObstaclePrediction, j: np.ndarray, t0: np.ndarray,
                     t1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Over [t0, t1] inside obstacle interval j: frame, centre, added distance and semi-axes that
    contain the obstacle at every instant (linear motion and extents, growth at the middle), and the
    radius of a ball about the centre that the obstacle contains at every instant."""
    tm = 0.5 * (t0 + t1)
    ends, sizes = obstacle.centre_and_extents(np.concatenate([t0, t1]))
    c0, c1 = ends[: len(t0)], ends[len(t0):]
    semi = 0.5 * np.maximum(sizes[: len(t0)], sizes[len(t0):]) + obstacle.growth(tm)[:, None]
    motion = 0.5 * np.linalg.norm(c1 - c0, axis=-1)
    extra = motion + obstacle.growth_rate * (t1 - tm)
    inner = (0.5 * np.minimum(sizes[: len(t0)], sizes[len(t0):]).min(axis=1) + obstacle.growth(t0)) - motion
    frame = obstacle.frames[np.clip(j - 1, 0, len(obstacle.frames) - 1)]
    return frame, 0.5 * (c0 + c1), extra, semi, inner


def _rows(sweep: ConservativeSweep, obstacle: ObstaclePrediction, timing: Timing,
          occupancy: tuple[np.ndarray, ...]) -> _Rows | None:
    """Every (slab, obstacle interval) pair that can overlap in time under the timing model, first at
    the level of blocks of slabs: a block whose sphere is beyond distance_horizon keeps that bound.

    The obstacle's intervals are split at its samples and extend to -inf and +inf (it never
    vanishes: held at its first and last sample), so within each the centre moves linearly, the
    extents change linearly and the frame is constant.
    """
    slab_lo, slab_hi, slab_live, block_lo, block_hi, block_live = occupancy
    blocks = np.flatnonzero(block_live)
    if len(blocks) == 0:
        return None
    owner, j, t0, t1 = _pairs(block_lo[blocks], block_hi[blocks], obstacle.times)
    block = blocks[owner]
    _, centre, extra, semi, inner = _obstacle_bounds(obstacle, j, t0, t1)
    gap = np.linalg.norm(sweep.block_centre[block] - centre, axis=1)
    coarse = gap - sweep.block_radius[block] - semi.max(axis=1) - extra
    near = coarse <= sweep.settings.distance_horizon
    # a block inside the obstacle for the whole interval (a grown prediction) is contact: no closer look
    inside = near & (gap + sweep.block_radius[block] <= inner)
    far = np.column_stack([t0[~near], t1[~near], coarse[~near]])
    contained = np.column_stack([t0[inside], t1[inside], block[inside]])
    contained_separation = coarse[inside]
    near &= ~inside
    block, j = block[near], j[near]
    if int(sweep.block_count[block].sum()) > MAX_ROWS:
        raise _too_many_pairs(obstacle, int(sweep.block_count[block].sum()))
    # expand the near pairs to their blocks' slabs, each on its own occupancy within interval j
    counts = sweep.block_count[block]
    k = np.repeat(sweep.block_first[block], counts) + (
        np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts))
    j = np.repeat(j, counts)
    bounds = np.concatenate([[-np.inf], obstacle.times, [np.inf]])
    t0 = np.maximum(slab_lo[k], bounds[j])
    t1 = np.minimum(slab_hi[k], bounds[j + 1])
    keep = slab_live[k] & (t0 <= t1)
    k, j, t0, t1 = k[keep], j[keep], t0[keep], t1[keep]
    if len(k) == 0 and len(far) == 0 and len(contained) == 0:
        return None
    frame, centre, extra, semi, _ = _obstacle_bounds(obstacle, j, t0, t1)
    return _Rows(k, t0, t1, frame, centre, extra, semi, far, contained, contained_separation)


def _empty_verdict() -> ConservativeVerdict:
    return ConservativeVerdict(False, None, [], float("inf"))


def check_obstacle(sweep: ConservativeSweep, obstacle: ObstaclePrediction, timing: Timing) -> ConservativeVerdict:
    """Lower-bound the robot-obstacle distance wherever the two can coincide under the timing model."""
    return check_obstacles(sweep, [obstacle], timing)[0]


def _too_many_pairs(obstacle: ObstaclePrediction, pairs: int) -> InputError:
    return InputError(f"obstacle '{obstacle.id}' needs {pairs} robot-obstacle pairs checked (limit {MAX_ROWS}): the "
                      "plan is too long or the prediction too large to judge in time")


def _too_many_rows(rows: int) -> InputError:
    return InputError(f"the check needs {rows} robot-obstacle pairs looked at closely (limit {MAX_ROWS}): too many "
                      "or too large predictions near a long plan to judge in time")


def check_obstacles(sweep: ConservativeSweep, obstacles: Sequence[ObstaclePrediction],
                    timing: Timing, early: bool = False) -> list[ConservativeVerdict]:
    """Every obstacle against the sweep: one compiled pass (kernels.py), or the numpy original
    (`check_obstacles_numpy`) while the kernel is not loaded. Both give the same rows and bounds.
    early (the speed advice): the compiled pass judges an obstacle only until its first contact (its
    min_separation -inf: not judged); the numpy original judges it in full."""
    found = kernels.check(sweep, obstacles, timing.occupancy_terms(sweep.window_start), REFINE_BAND, MAX_ROWS, early)
    if found is None:
        return check_obstacles_numpy(sweep, obstacles, timing)
    return _kernel_verdicts(found, obstacles)


def check_runs(sweep: ConservativeSweep, obstacles: Sequence[ObstaclePrediction],
               runs: Sequence[tuple[Timing, float, float | None, float, int, int]], inputs: tuple | None = None,
               ) -> list[list[ConservativeVerdict]] | None:
    """The speed advice's runs in one compiled pass (`kernels.check_runs`): per run (its timing model, the window
    start its terms count from, a scale, an anchor, its first and end block of the sweep) every obstacle on the
    clock u = anchor + scale (t - anchor) (None: as it is), judged until its first contact with the shared spatial
    cut; per run its obstacles' verdicts, their min_separation the early pass's bound (a lower bound, not refined).
    None while the kernel is not loaded (the caller judges each run with `check_obstacles` then). inputs: the
    sweep's compiled inputs when the caller packed them (`kernels.joined_inputs`), else the sweep's own."""
    terms = [(timing.occupancy_terms(start), scale, anchor, lo, hi) for timing, start, scale, anchor, lo, hi in runs]
    found = kernels.check_runs(sweep, obstacles, terms, REFINE_BAND, MAX_ROWS, inputs)
    if found is None:
        return None
    count = len(obstacles)
    verdicts = _kernel_verdicts(found, [o for _ in runs for o in obstacles])
    return [verdicts[r * count:(r + 1) * count] for r in range(len(runs))]


def _kernel_verdicts(found: kernels.Checked, obstacles: Sequence[ObstaclePrediction], lo: int = 0,
                     hi: int | None = None) -> list[ConservativeVerdict]:
    """The verdicts of the compiled check's obstacles lo:hi (default all) from its outputs; InputError when it
    refused the check. obstacles: the kernel's (per run, every obstacle)."""
    _refused(found, obstacles)
    verdicts = []
    ends, summary = found.ends, found.summary
    hits_from, segments_from = (0, 0) if lo == 0 else (ends[5 * lo - 2], ends[5 * lo - 1])
    for o in range(lo, len(obstacles) if hi is None else hi):
        hits_to, segments_to, smallest = ends[5 * o + 3], ends[5 * o + 4], summary[2 * o]
        if hits_to > hits_from:  # a possible contact (decided by the contacts, never by the segment list)
            verdicts.append(ConservativeVerdict(True, summary[2 * o + 1], found.segments(segments_from, segments_to),
                                                smallest, found.part(o)))
        else:
            verdicts.append(ConservativeVerdict(False, None, [], smallest, found.part(o)))
        hits_from, segments_from = hits_to, segments_to
    return verdicts


def _refused(found: kernels.Checked, obstacles: Sequence[ObstaclePrediction]) -> None:
    """InputError when the compiled check refused the check (too many pairs): fail safe, never a verdict."""
    if found.status == 2:
        raise _too_many_pairs(obstacles[found.needed[0] % len(obstacles)], found.needed[1])
    if found.status == 3:
        raise _too_many_rows(found.needed[0])


@dataclass(slots=True)  # not frozen: a frozen dataclass's construction cost 1 us more, one per run
class RunFound:
    """What one run of the speed advice found over every obstacle: `ConservativeVerdict`s reduced (contact or
    not, the first contact, the smallest separation bound, the at-risk segments in increasing order), and its
    obstacles' verdicts when asked for (the compiled pass's are made from its outputs then: only drawing reads
    them, and making them per obstacle and run cost a sixth of an advice)."""

    collision: bool
    first_collision_time: float | None
    min_separation: float
    at_risk_segments: list[int]
    verdicts: Callable[[], tuple[ConservativeVerdict, ...]] = field(repr=False, compare=False)

    @staticmethod
    def of(verdicts: Sequence[ConservativeVerdict]) -> RunFound:
        """A run from its obstacles' verdicts (the numpy path)."""
        first = min((v.first_collision_time for v in verdicts if v.first_collision_time is not None), default=None)
        kept = tuple(verdicts)
        return RunFound(any(v.collision for v in verdicts), first, min((v.min_separation for v in verdicts),
                                                                       default=float("inf")),
                        sorted({g for v in verdicts for g in v.at_risk_segments}), lambda: kept)


Reduced = tuple[bool, float | None, float, list[int], Callable[[], tuple["ConservativeVerdict", ...]]]  # RunFound's


def run_found(found: kernels.Checked, obstacles: Sequence[ObstaclePrediction], runs: int) -> list[RunFound]:
    """Per run, what the compiled pass over `runs` runs of `obstacles` found (`kernels.check_runs`), straight from
    its flat outputs (`run_reductions`). InputError when the pass was refused."""
    return [RunFound(*r) for r in run_reductions(found, obstacles, runs)]


def run_reductions(found: kernels.Checked, obstacles: Sequence[ObstaclePrediction], runs: int) -> list[Reduced]:
    """`run_found`'s fields per run as a plain tuple (the advice makes its verdicts from them: an object less per
    run): the reductions `RunFound.of` makes of the verdicts, which are made only when asked for. InputError when
    the pass was refused."""
    count = len(obstacles)
    _refused(found, obstacles)
    ends, summary = found.ends, found.summary
    out: list[Reduced] = []
    hits_from, segments_from = 0, 0
    written: list[int] | None = None  # every run's at-risk segments, read once when one collides
    for r in range(runs):
        lo, hi = r * count, (r + 1) * count
        hits_to, segments_to = ends[5 * hi - 2], ends[5 * hi - 1]
        # summary: (smallest separation, first contact) per obstacle; min over the run's, in obstacle order (of two:
        # min's own comparison, without its call and slice: the reductions were a tenth of a two-obstacle advice)
        if count == 1:
            separation, first = summary[2 * lo], summary[2 * lo + 1]
        elif count == 2:
            a, b, fa, fb = summary[2 * lo], summary[2 * lo + 2], summary[2 * lo + 1], summary[2 * lo + 3]
            separation, first = b if b < a else a, fb if fb < fa else fa
        else:
            separation, first = min(summary[2 * lo:2 * hi:2]), min(summary[2 * lo + 1:2 * hi:2])
        verdicts = functools.partial(_run_verdicts, found, obstacles, lo, hi)
        if hits_to > hits_from:
            if written is None:
                written = found.segments(0, ends[5 * runs * count - 1])
            segments = written[segments_from:segments_to]
            # one obstacle's segments come in increasing order already (the kernel's flags); of two, merged only when
            # both have some
            if count > 2 or (count == 2 and segments_from < ends[5 * lo + 4] < segments_to):
                segments = sorted(set(segments))
            out.append((True, first, separation, segments, verdicts))
        else:
            out.append((False, None, separation, [], verdicts))
        hits_from, segments_from = hits_to, segments_to
    return out


def _run_verdicts(found: kernels.Checked, obstacles: Sequence[ObstaclePrediction], lo: int,
                  hi: int) -> tuple[ConservativeVerdict, ...]:
    """The verdicts of kernel obstacles lo:hi (one run's) of a compiled pass over runs of `obstacles`."""
    return tuple(_kernel_verdicts(found, [obstacles[o % len(obstacles)] for o in range(hi)], lo, hi))


def check_obstacles_numpy(sweep: ConservativeSweep, obstacles: Sequence[ObstaclePrediction],
                          timing: Timing) -> list[ConservativeVerdict]:
    """All obstacles in one vectorised numpy pass: rows are (obstacle, slab, obstacle interval), columns
    capsules. The fallback while the kernel loads, and the reference it is tested against."""
    slab = timing.occupancy(sweep.slab_start, sweep.slab_end, sweep.window_start)
    block = timing.occupancy(sweep.block_start, sweep.block_end, sweep.window_start)
    pieces = [(index, rows) for index, obstacle in enumerate(obstacles)
              if (rows := _rows(sweep, obstacle, timing, (*slab, *block))) is not None]
    verdicts = [_empty_verdict() for _ in obstacles]
    if not pieces:
        return verdicts
    counts = np.array([len(r.k) for _, r in pieces], dtype=int)
    if counts.sum() > MAX_ROWS:
        raise _too_many_rows(int(counts.sum()))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    owner_row = np.repeat(np.arange(len(pieces)), counts)
    k, frames, centre, extra, semi = (np.concatenate([getattr(r, name) for _, r in pieces])
                                      for name in ("k", "frame", "centre", "extra", "semi"))
    horizon = sweep.settings.distance_horizon
    # First cut per row: one sphere around the whole robot (a valid lower bound for every capsule).
    per_row = (np.linalg.norm(sweep.robot_centre[k] - centre, axis=1) - sweep.robot_radius[k]
               - semi.max(axis=1) - extra)
    near = np.flatnonzero(per_row <= horizon)
    hit_capsule = np.zeros(len(k), dtype=int)
    if len(near):
        per_row[near], hit_capsule[near] = narrow_numpy.narrow_rows_numpy(sweep, k[near], frames[near],
                                                                          centre[near], extra[near], semi[near],
                                                                          owner_row[near], REFINE_BAND)
    for (index, found), start, count in zip(pieces, starts, counts, strict=True):
        verdicts[index] = _verdict(sweep, found, per_row[start:start + count], hit_capsule[start:start + count])
    return verdicts


def _verdict(sweep: ConservativeSweep, found: _Rows, sep: np.ndarray, capsule: np.ndarray) -> ConservativeVerdict:
    """One obstacle's verdict from its slab rows (separation bounds), far and contained block pairs."""
    hit = sep <= 0.0
    block = found.inside[:, 2].astype(int)
    inside = np.column_stack([found.inside, found.inside_separation])
    rows = np.column_stack([found.t0, found.t1, sep])
    smallest = float(min(sep.min(initial=np.inf), found.far[:, 2].min(initial=np.inf),
                         found.inside_separation.min(initial=np.inf)))
    if not hit.any() and len(block) == 0:
        return ConservativeVerdict(False, None, [], smallest, {**_EMPTY_DETAIL, "rows": rows, "row_slab": found.k,
                                                               "far": found.far, "inside": inside}.__getitem__)
    # a contained block flags every segment from the smallest to the largest of its (consecutive) slabs'
    # (build_sweep numbers them in time order: its first slab's to its last's)
    first = sweep.block_first[block]
    spans = [np.arange(own.min(), own.max() + 1) for own in (sweep.slab_segment[f:f + n] for f, n in
                                                            zip(first, sweep.block_count[block], strict=True))]
    segments = np.unique(np.concatenate([sweep.slab_segment[found.k[hit]], *spans]).astype(int)).tolist()
    hits = np.vstack([np.column_stack([found.t0[hit], found.t1[hit], capsule[hit], found.k[hit]]),
                      np.column_stack([inside[:, :2], np.zeros(len(block)), first])])
    return ConservativeVerdict(True, float(hits[:, 0].min()), segments, smallest,
                               {"hits": hits, "rows": rows, "row_slab": found.k, "far": found.far,
                                "inside": inside}.__getitem__)
