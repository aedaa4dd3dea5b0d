"""The conservative check as one compiled kernel (numba), with its numpy original as fallback.

Why: the numpy check spends its time in ~100 calls of fixed cost (a few microseconds each: occupancy
under the timing model, obstacle intervals x slab blocks, the block cut, the rows, the robot's
sphere, the narrow phase, the verdict), not in the work (a few thousand capsule-ellipsoid pairs).
`_check_rows` does all of it in one pass over the rows, so the cost follows the work; `_check_kernel`,
the one compiled entry, takes its arrays packed into few (each array argument costs a dispatch) and
carves them into views for it.

Both paths produce the same rows in the same order with the same valid lower bound on the separation
of every (slab, obstacle interval) row from the robot (to rounding: the same arithmetic in the same
order), with the same "refine only where it can matter" rounds; the numpy path is kept as the
fallback (numba missing, or still compiling in the background) and as the reference the tests
(test_kernels.py: both against each other on random plans, obstacles and timing, and the bound
against coal and a dense truth) and benchmarks compare against.

Start-up: the kernel is cached on disk (numba `cache=True`: the package's __pycache__, else the
user's cache directory, else a temporary one when neither is writable). The node calls
`start_warm_up()` so that loading or compiling it never delays a verdict: until it is ready the numpy
path answers.
"""

from __future__ import annotations

import functools
import itertools
import math
import os
import stat
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from paci_watchdog.core.limits import MOVING_STEP

if TYPE_CHECKING:
    from paci_watchdog.check.conservative import ConservativeSweep
    from paci_watchdog.core.obstacles import ObstaclePrediction


# PACI_WATCHDOG_NUMBA=0 keeps the numpy path (to compare, or to rule the kernel out when debugging)
ENABLED = os.environ.get("PACI_WATCHDOG_NUMBA", "1").strip().lower() not in ("0", "false", "no", "off")
_JITTED: list[str] = []  # functions that numba compiles, callees first
_INLINED: set[str] = set()  # of those, the ones numba inlines into their callers


def _jit(fn: Callable) -> Callable:
    """Mark fn for numba; it is compiled by `_compile`, which also imports numba (0.3 s, off the import path)."""
    _JITTED.append(fn.__name__)
    return fn


def _jit_inlined(fn: Callable) -> Callable:
    """`_jit`, and numba inlines fn into its callers: for the per-pair helpers that take the sweep's arrays.
    Called, each array is passed as its seven fields, some fifty arguments per call."""
    _INLINED.add(fn.__name__)
    return _jit(fn)


def _private_cache_dir() -> str:
    """A cache directory only this user can write: a loaded cache is code, so never one someone else
    could have prepared. The same path across runs (so the cache is reused) when it is ours and
    private, else a fresh one."""
    path = os.path.join(tempfile.gettempdir(), f"paci_watchdog-numba-{os.getuid()}")
    try:
        os.makedirs(path, mode=0o700, exist_ok=True)
        info = os.lstat(path)
        if stat.S_ISDIR(info.st_mode) and info.st_uid == os.getuid() and not info.st_mode & 0o022:
            return path
    except OSError:
        pass
    return tempfile.mkdtemp(prefix="paci_watchdog-numba-")


def _njit(numba: ModuleType, fn: Callable, inline: bool = False) -> Callable:
    """numba.njit with an on-disk cache; IEEE semantics (no fastmath: bounds must stay bounds).

    When neither the package's __pycache__ nor the user's cache directory is writable (a read-only
    install run by a user without a home), numba refuses `cache=True`: use a private temporary
    directory instead, and compile without a cache as a last resort.
    """
    options = {"nogil": True, "error_model": "numpy", "inline": "always" if inline else "never"}
    try:
        return numba.njit(cache=True, **options)(fn)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        pass
    try:
        numba.config.CACHE_DIR = _private_cache_dir()
        return numba.njit(cache=True, **options)(fn)
    except (OSError, RuntimeError):
        return numba.njit(cache=False, **options)(fn)


# --------------------------------------------------------------------------------------------------
# compiled kernel: scalar helpers (in the ellipsoid's frame, where it is axis-aligned)


@_jit
def _plane_bound_s(nx: float, ny: float, nz: float, p0x: float, p0y: float, p0z: float, p1x: float, p1y: float,
                   p1z: float, s2x: float, s2y: float, s2z: float) -> float:
    """min over the segment of n.x minus the ellipsoid's support h(n), for n normalised (any n is valid)."""
    inv = 1.0 / max(np.sqrt(nx * nx + ny * ny + nz * nz), 1e-18)
    nx, ny, nz = nx * inv, ny * inv, nz * inv
    return (min(nx * p0x + ny * p0y + nz * p0z, nx * p1x + ny * p1y + nz * p1z)
            - np.sqrt(s2x * (nx * nx) + s2y * (ny * ny) + s2z * (nz * nz)))


@_jit
def _support_s(nx: float, ny: float, nz: float, s2x: float, s2y: float, s2z: float) -> tuple[float, float, float]:
    """Support point of the ellipsoid in the direction of n (normalised here): semi^2 n / |semi n|."""
    inv = 1.0 / max(np.sqrt(nx * nx + ny * ny + nz * nz), 1e-18)
    nx, ny, nz = nx * inv, ny * inv, nz * inv
    h = 1.0 / max(np.sqrt(s2x * (nx * nx) + s2y * (ny * ny) + s2z * (nz * nz)), 1e-18)
    return s2x * nx * h, s2y * ny * h, s2z * nz * h


@_jit
def _scaled_closest_s(p0x: float, p0y: float, p0z: float, dx: float, dy: float, dz: float, ax: float, ay: float,
                      az: float) -> tuple[float, float, float, float]:
    """The point p0 + u d of a segment closest to the centre in the ellipsoid's scaled space (where it is
    the unit ball): u and that point, scaled."""
    s0x, s0y, s0z = p0x / ax, p0y / ay, p0z / az
    dsx, dsy, dsz = dx / ax, dy / ay, dz / az
    u = -(s0x * dsx + s0y * dsy + s0z * dsz) / max(dsx * dsx + dsy * dsy + dsz * dsz, 1e-18)
    u = min(max(u, 0.0), 1.0)
    return u, s0x + u * dsx, s0y + u * dsy, s0z + u * dsz


@_jit
def _segment_bound_s(p0x: float, p0y: float, p0z: float, p1x: float, p1y: float, p1z: float, ax: float, ay: float,
                     az: float, iterations: int, need: float) -> float:
    """Lower bound on the distance from segment p0-p1 to the axis-aligned ellipsoid with semi-axes a.

    Separating planes: the normal at the scaled-space closest point, the direction to the centre's
    closest point, then alternating support / closest segment points while the bound is below `need`.
    Zero or negative when they meet. The same candidates, in the same order, as the numpy original.
    """
    dx, dy, dz = p1x - p0x, p1y - p0y, p1z - p0z
    _, cx, cy, cz = _scaled_closest_s(p0x, p0y, p0z, dx, dy, dz, ax, ay, az)
    inside = cx * cx + cy * cy + cz * cz <= 1.0
    s2x, s2y, s2z = ax * ax, ay * ay, az * az
    best = _plane_bound_s(cx / ax, cy / ay, cz / az, p0x, p0y, p0z, p1x, p1y, p1z, s2x, s2y, s2z)
    w = max(dx * dx + dy * dy + dz * dz, 1e-18)
    t = min(max(-(p0x * dx + p0y * dy + p0z * dz) / w, 0.0), 1.0)
    ptx, pty, ptz = p0x + t * dx, p0y + t * dy, p0z + t * dz
    best = max(best, _plane_bound_s(ptx, pty, ptz, p0x, p0y, p0z, p1x, p1y, p1z, s2x, s2y, s2z))
    if not inside and best < need and iterations > 0:
        q1x, q1y, q1z = p0x + dx, p0y + dy, p0z + dz
        for _ in range(iterations):
            hx, hy, hz = _support_s(ptx, pty, ptz, s2x, s2y, s2z)
            sx, sy, sz = _support_s(ptx - hx, pty - hy, ptz - hz, s2x, s2y, s2z)
            t = min(max(((sx - p0x) * dx + (sy - p0y) * dy + (sz - p0z) * dz) / w, 0.0), 1.0)
            ptx, pty, ptz = p0x + t * dx, p0y + t * dy, p0z + t * dz
            best = max(best, _plane_bound_s(ptx - sx, pty - sy, ptz - sz, p0x, p0y, p0z, q1x, q1y, q1z,
                                            s2x, s2y, s2z))
    if inside:
        best = min(best, 0.0)
    return best


@_jit
def _segment_bounds_kernel(p0: np.ndarray, p1: np.ndarray, semi: np.ndarray, iterations: int, need: np.ndarray,
                           out: np.ndarray) -> None:
    """_segment_bound_s over P segment-ellipsoid pairs into out (for tests and the reference comparison)."""
    for i in range(p0.shape[0]):
        out[i] = _segment_bound_s(p0[i, 0], p0[i, 1], p0[i, 2], p1[i, 0], p1[i, 1], p1[i, 2], semi[i, 0],
                                  semi[i, 1], semi[i, 2], iterations, need[i])


@_jit
def _surely_within_s(p0x: float, p0y: float, p0z: float, p1x: float, p1y: float, p1z: float, ax: float, ay: float,
                     az: float, reach: float) -> bool:
    """Is segment p0-p1 surely within `reach` of the axis-aligned ellipsoid with semi-axes a? An upper bound on
    their distance: the segment's point p closest to the centre in the scaled space (where the ellipsoid
    is the unit ball) is at |p| (1 - 1/s) from the boundary point p / s, s = |p / a|. When that is within
    reach, no lower bound can exceed reach: refining such a possible contact cannot clear it."""
    dx, dy, dz = p1x - p0x, p1y - p0y, p1z - p0z
    u, cx, cy, cz = _scaled_closest_s(p0x, p0y, p0z, dx, dy, dz, ax, ay, az)
    scaled = np.sqrt(cx * cx + cy * cy + cz * cz)
    if scaled <= 1.0:
        return True
    px, py, pz = p0x + u * dx, p0y + u * dy, p0z + u * dz
    return np.sqrt(px * px + py * py + pz * pz) * (1.0 - 1.0 / scaled) <= reach


@_jit
def _pair_local(r: int, c: int, slab: np.ndarray, geometry: np.ndarray, frame_of: np.ndarray, frames: np.ndarray,
                a: np.ndarray, b: np.ndarray, radius: np.ndarray) -> tuple[float, float, float, float, float, float,
                                                                         float]:
    """Capsule c of row r's slab in the frame of row r's ellipsoid: its axis ends and its inflation (capsule
    radius plus the row's added distance)."""
    kk, f = slab[r], frame_of[r]
    f00, f01, f02 = frames[f, 0, 0], frames[f, 0, 1], frames[f, 0, 2]
    f10, f11, f12 = frames[f, 1, 0], frames[f, 1, 1], frames[f, 1, 2]
    f20, f21, f22 = frames[f, 2, 0], frames[f, 2, 1], frames[f, 2, 2]
    ox, oy, oz = geometry[r, 0], geometry[r, 1], geometry[r, 2]
    ux, uy, uz = a[kk, c, 0] - ox, a[kk, c, 1] - oy, a[kk, c, 2] - oz
    vx, vy, vz = b[kk, c, 0] - ox, b[kk, c, 1] - oy, b[kk, c, 2] - oz
    # into the ellipsoid frame: x @ R (the columns of R are its axes)
    return (ux * f00 + uy * f10 + uz * f20, ux * f01 + uy * f11 + uz * f21, ux * f02 + uy * f12 + uz * f22,
            vx * f00 + vy * f10 + vz * f20, vx * f01 + vy * f11 + vz * f21, vx * f02 + vy * f12 + vz * f22,
            radius[kk, c] + geometry[r, 6])


@_jit_inlined
def _surely_touching(r: int, c: int, slab: np.ndarray, geometry: np.ndarray, frame_of: np.ndarray,
                     frames: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray) -> bool:
    """Is capsule c surely within reach of row r's ellipsoid? Then no separating plane exists: a possible
    contact that refining could not clear."""
    p0x, p0y, p0z, p1x, p1y, p1z, inflate = _pair_local(r, c, slab, geometry, frame_of, frames, a, b, radius)
    return _surely_within_s(p0x, p0y, p0z, p1x, p1y, p1z, geometry[r, 3], geometry[r, 4], geometry[r, 5], inflate)


@_jit_inlined
def _refined_bound(r: int, c: int, slab: np.ndarray, geometry: np.ndarray, frame_of: np.ndarray,
                   frames: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray, iterations: int,
                   band: float) -> float:
    """The narrow-phase separation bound of capsule c (row r's slab) against row r's ellipsoid."""
    p0x, p0y, p0z, p1x, p1y, p1z, inflate = _pair_local(r, c, slab, geometry, frame_of, frames, a, b, radius)
    return _segment_bound_s(p0x, p0y, p0z, p1x, p1y, p1z, geometry[r, 3], geometry[r, 4], geometry[r, 5],
                            iterations, inflate + band) - inflate


@_jit
def _sift_down(heap: np.ndarray, size: int, at: int, key: np.ndarray) -> None:
    """Restore the min-heap of row numbers heap[:size] (keyed by key[row]) below position at."""
    q = heap[at]
    value = key[q]
    while True:
        child = 2 * at + 1
        if child >= size:
            break
        if child + 1 < size and key[heap[child + 1]] < key[heap[child]]:
            child += 1
        if not key[heap[child]] < value:
            break
        heap[at] = heap[child]
        at = child
    heap[at] = q


@_jit
def _smallest_unrefined(sep: np.ndarray, refined: np.ndarray, i: int, caps: int) -> int:
    """The capsule of the smallest bound not refined yet in row i (first of equals), -1 when none is left."""
    pick = -1
    for c in range(caps):
        if refined[i, c] == 0 and (pick < 0 or sep[i, c] < sep[i, pick]):
            pick = c
    return pick


@_jit
def _touch(i: int, refined: np.ndarray, touched: np.ndarray) -> None:
    """Row i is about to have a bound refined: its refined flags start at 0 (set lazily, rows no refinement
    touches never pay for them)."""
    if not touched[i]:
        refined[i, :] = 0
        touched[i] = 1


@_jit
def _narrow_group(near: np.ndarray, count: int, slab: np.ndarray, geometry: np.ndarray, frame_of: np.ndarray,
                  frames: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray, capsule_table: np.ndarray,
                  horizon: float, iterations: int, band: float, sep: np.ndarray, refined: np.ndarray,
                  touched: np.ndarray, heap: np.ndarray, key: np.ndarray, rows: np.ndarray,
                  closest: np.ndarray) -> None:
    """One obstacle's rows near[:count] (robot slab, obstacle bounds): the smallest separation lower bound
    over capsules into rows[row, 2], and that capsule into closest[row].

    Broad phase for every pair: the larger of two lower bounds, bounding spheres and the ellipsoid's box
    as separating axes (capsule_table: `ConservativeSweep.capsule_table`); per row its smallest bound. Then,
    with a possible contact, each row with possible contacts (broad bound <= 0) is settled: it stands if
    one of them is surely within reach of the ellipsoid; else they are refined from the smallest bound up
    (ties: capsule order) until one stays <= 0. Without a contact that stands, best first: the unrefined
    pairs within the horizon are refined in increasing order of their bound while it is at most the
    smallest bound found (a heap of rows keyed by their smallest unrefined bound), so that exactly the
    pairs whose bound is at most the obstacle's final minimum are refined (whatever the order of equal
    bounds): the minimum is the one refining every pair would give, at the fewest refinements.
    Scratch: sep and refined (count, C), touched, heap and key (count,); a row's refined flags are set to 0
    when it is first touched (refined), so that untouched rows cost nothing after the broad pass.
    geometry[row]: centre (3), semi-axes (3), added distance; frame_of[row]: its frame in frames.
    No array views (a row of sep, say) and no array returned: each would cost an atomic reference count
    increment and decrement per row.
    """
    caps = a.shape[1]
    smallest = np.inf
    for i in range(count):
        r = near[i]
        kk, f = slab[r], frame_of[r]
        ox, oy, oz = geometry[r, 0], geometry[r, 1], geometry[r, 2]
        ex, ey, ez, extra = geometry[r, 3], geometry[r, 4], geometry[r, 5], geometry[r, 6]
        emax = max(ex, max(ey, ez))
        f00, f01, f02 = frames[f, 0, 0], frames[f, 0, 1], frames[f, 0, 2]
        f10, f11, f12 = frames[f, 1, 0], frames[f, 1, 1], frames[f, 1, 2]
        f20, f21, f22 = frames[f, 2, 0], frames[f, 2, 1], frames[f, 2, 2]
        for c in range(caps):  # no branch, contiguous rows: LLVM runs this loop in SIMD
            dx, dy = capsule_table[kk, 0, c] - ox, capsule_table[kk, 1, c] - oy
            dz = capsule_table[kk, 2, c] - oz
            by_sphere = np.sqrt(dx * dx + dy * dy + dz * dz) - emax - capsule_table[kk, 3, c]
            lx = dx * f00 + dy * f10 + dz * f20
            ly = dx * f01 + dy * f11 + dz * f21
            lz = dx * f02 + dy * f12 + dz * f22
            hx, hy, hz = capsule_table[kk, 4, c], capsule_table[kk, 5, c], capsule_table[kk, 6, c]
            px = abs(hx * f00 + hy * f10 + hz * f20)
            py = abs(hx * f01 + hy * f11 + hz * f21)
            pz = abs(hx * f02 + hy * f12 + hz * f22)
            by_box = max(max(abs(lx) - px - ex, abs(ly) - py - ey), abs(lz) - pz - ez) - capsule_table[kk, 7, c]
            sep[i, c] = max(by_sphere, by_box) - extra
        best, index = sep[i, 0], 0
        for c in range(1, caps):
            if sep[i, c] < best:
                best, index = sep[i, c], c
        key[i], touched[i] = best, 0
        rows[r, 2], closest[r] = best, index
        smallest = min(smallest, best)
    found = np.inf  # the smallest refined bound
    stands = False
    if smallest <= 0.0:
        for i in range(count):
            if not key[i] <= 0.0:
                continue
            row_stands = False
            for c in range(caps):
                if sep[i, c] <= 0.0 and _surely_touching(near[i], c, slab, geometry, frame_of, frames, a, b, radius):
                    row_stands = True
                    break
            if not row_stands:
                _touch(i, refined, touched)
            while not row_stands:
                pick = _smallest_unrefined(sep, refined, i, caps)  # no unrefined one <= 0 when the smallest is not
                if pick < 0 or sep[i, pick] > 0.0:
                    break
                refined[i, pick] = 1
                sep[i, pick] = max(sep[i, pick], _refined_bound(near[i], pick, slab, geometry, frame_of, frames, a, b,
                                                                radius, iterations, band))
                found = min(found, sep[i, pick])
                row_stands = sep[i, pick] <= 0.0
            stands = stands or row_stands
    if not stands:
        size = 0
        for i in range(count):
            if touched[i]:  # its possible contacts were refined: its smallest left
                c = _smallest_unrefined(sep, refined, i, caps)
                key[i] = sep[i, c] if c >= 0 else np.inf
            if key[i] <= horizon:  # untouched: the broad pass's smallest
                heap[size] = i
                size += 1
        for at in range(size // 2 - 1, -1, -1):
            _sift_down(heap, size, at, key)
        while size > 0:
            i = heap[0]
            if key[i] > found:
                break  # every bound left is above the smallest found: refining them cannot lower it
            _touch(i, refined, touched)
            c = _smallest_unrefined(sep, refined, i, caps)
            refined[i, c] = 1
            sep[i, c] = max(sep[i, c], _refined_bound(near[i], c, slab, geometry, frame_of, frames, a, b, radius,
                                                      iterations, band))
            found = min(found, sep[i, c])
            c = _smallest_unrefined(sep, refined, i, caps)
            if c >= 0 and sep[i, c] <= horizon:
                key[i] = sep[i, c]
            else:
                size -= 1
                heap[0] = heap[size]
            _sift_down(heap, size, 0, key)
    for i in range(count):  # the rows whose bounds were refined: their smallest again
        if touched[i]:
            best, index = sep[i, 0], 0
            for c in range(1, caps):
                if sep[i, c] < best:
                    best, index = sep[i, c], c
            rows[near[i], 2], closest[near[i]] = best, index


@_jit
def _occupancy_s(start: float, end: float, timing: np.ndarray) -> tuple[float, float, bool]:
    """`Timing.occupancy` of one plan-time slab [start, end]: wall interval [lo, hi] and whether it is live.

    timing: `Timing.occupancy_terms` (m, lead, tolerance, w0, progress_lo, progress_hi, speed, floor)."""
    m, lead, tol, w0 = timing[0], timing[1], timing[2], timing[3]
    progress_lo, progress_hi, speed, floor = timing[4], timing[5], timing[6], timing[7]
    cap = start - lead - tol
    lo = max(m, m + start - tol - progress_hi)
    if cap > w0:
        lo = max(lo, cap)
    hi = max(m, w0) + (end - progress_lo + tol) / speed
    lo = max(lo, floor)
    return lo, max(hi, lo), (end >= progress_lo - tol) and (lo <= hi)


@_jit
def _after(times: np.ndarray, first: int, count: int, t: float, guess: int) -> int:
    """np.searchsorted(times[first:first+count], t, side="right"), walking from guess (usually right already)."""
    g = min(max(guess, 0), count)
    while g > 0 and times[first + g - 1] > t:
        g -= 1
    while g < count and times[first + g] <= t:
        g += 1
    return g


@_jit
def _interval_bounds(times: np.ndarray, table: np.ndarray, first: int, count: int, rate: float, t0: float,
                     t1: float, j: int, geometry: np.ndarray, at: int) -> float:
    """`conservative._obstacle_bounds` over [t0, t1] within obstacle interval j: centre (3), semi-axes (3)
    and added distance into geometry[at] (7 columns; a row index, not a view of the row: a view per row cost
    2.5 % of a whole check); returns the radius of a ball about the centre it contains.

    Centre and extents at t0 and t1 as `ObstaclePrediction.centre_and_extents` has them (the same
    clamping, sample index and arithmetic, so the same values to the bit)."""
    tm = 0.5 * (t0 + t1)
    start = times[first]
    grown = rate * max(tm - start, 0.0)
    i0, i1, a0, a1 = first, first, 0.0, 0.0
    if count > 1:
        last = times[first + count - 1]
        tc0, tc1 = min(max(t0, start), last), min(max(t1, start), last)
        i0 = min(max(_after(times, first, count, tc0, j) - 1, 0), count - 2) + first
        i1 = min(max(_after(times, first, count, tc1, j) - 1, 0), count - 2) + first
        a0 = (tc0 - times[i0]) / (times[i0 + 1] - times[i0])
        a1 = (tc1 - times[i1]) / (times[i1 + 1] - times[i1])
    motion2, smallest = 0.0, np.inf
    for k in range(3):
        c0, c1, e0, e1 = table[i0, k], table[i1, k], table[i0, k + 3], table[i1, k + 3]
        if count > 1:
            c0 += a0 * (table[i0 + 1, k] - table[i0, k])
            c1 += a1 * (table[i1 + 1, k] - table[i1, k])
            e0 += a0 * (table[i0 + 1, k + 3] - table[i0, k + 3])
            e1 += a1 * (table[i1 + 1, k + 3] - table[i1, k + 3])
        geometry[at, k] = 0.5 * (c0 + c1)
        geometry[at, k + 3] = 0.5 * max(e0, e1) + grown
        motion2 += (c1 - c0) * (c1 - c0)
        smallest = min(smallest, min(e0, e1))
    motion = 0.5 * np.sqrt(motion2)
    geometry[at, 6] = motion + rate * (t1 - tm)
    # times read last, after every branch (times[first] is `start`): numba then releases the argument in one
    # place, and LLVM drops its reference counting; with the last read inside `if count > 1` it stayed, an
    # atomic increment and decrement per array per call, 13 % of a check's time (perf)
    return (0.5 * smallest + rate * max(t0 - times[first], 0.0)) - motion


@_jit
def _step_s(table: np.ndarray, row: int) -> tuple[float, float, float, float]:
    """The step from position row to row + 1 of a sample table, and its length."""
    dx, dy, dz = table[row + 1, 0] - table[row, 0], table[row + 1, 1] - table[row, 1], table[row + 1, 2] - table[row, 2]
    return dx, dy, dz, np.sqrt(dx * dx + dy * dy + dz * dz)


@_jit
def _segment_frames_into(table: np.ndarray, first: int, count: int, c: float, s: float, frames: np.ndarray,
                         frame0: int) -> None:
    """`obstacles.segment_frames` of the positions table[first:first+count, :3] into frames[frame0:...]
    (max(count-1, 1) frames), rolled by the angle whose cosine and sine are c and s (math.cos and math.sin,
    as there): the same fills and arithmetic in the same order, so the same frames. In the kernel because
    the numpy original costs about 0.1 ms per obstacle, and every snapshot brings new obstacles."""
    segments = max(count - 1, 1)
    first_moving = -1  # for the segments before it: the nearest later moving segment
    for i in range(segments if count >= 2 else 0):
        if _step_s(table, first + i)[3] > MOVING_STEP:
            first_moving = i
            break
    source = first_moving
    for i in range(segments):
        if count >= 2 and i > first_moving and _step_s(table, first + i)[3] > MOVING_STEP:
            source = i  # else the nearest earlier moving segment's
        tx, ty, tz = 1.0, 0.0, 0.0
        if source >= 0:
            dx, dy, dz, length = _step_s(table, first + source)
            tx, ty, tz = dx / length, dy / length, dz / length
        # N = normalize(z x T), +x when T is vertical (np.cross's products, z = (0, 0, 1)); B = T x N
        nx, ny, nz = 0.0 * tz - 1.0 * ty, 1.0 * tx - 0.0 * tz, 0.0 * ty - 0.0 * tx
        n_len = np.sqrt(nx * nx + ny * ny + nz * nz)
        if n_len < 1e-9:
            nx, ny, nz = 1.0, 0.0, 0.0
        else:
            nx, ny, nz = nx / n_len, ny / n_len, nz / n_len
        bx, by, bz = ty * nz - tz * ny, tz * nx - tx * nz, tx * ny - ty * nx
        f = frame0 + i
        frames[f, 0, 0], frames[f, 1, 0], frames[f, 2, 0] = tx, ty, tz
        frames[f, 0, 1], frames[f, 1, 1], frames[f, 2, 1] = c * nx + s * bx, c * ny + s * by, c * nz + s * bz
        frames[f, 0, 2], frames[f, 1, 2], frames[f, 2, 2] = -s * nx + c * bx, -s * ny + c * by, -s * nz + c * bz


@_jit
def _segment_frames_kernel(positions: np.ndarray, c: float, s: float, frames: np.ndarray) -> None:
    """_segment_frames_into for one polyline (for the tests: the compiled frames against the numpy ones)."""
    _segment_frames_into(positions, 0, positions.shape[0], c, s, frames, 0)


@_jit
def _check_rows(slab_start: np.ndarray, slab_end: np.ndarray, slab_segment: np.ndarray, robot_centre: np.ndarray,
                robot_radius: np.ndarray, block_first: np.ndarray, block_count: np.ndarray,
                block_centre: np.ndarray, block_radius: np.ndarray, block_start: np.ndarray, block_end: np.ndarray,
                a: np.ndarray, b: np.ndarray, radius: np.ndarray, capsule_table: np.ndarray, timing: np.ndarray,
                firsts: np.ndarray, times: np.ndarray, table: np.ndarray, params: np.ndarray, frames: np.ndarray,
                horizon: float, iterations: int, band: float, max_rows: int, segment_offset: int, rows: np.ndarray,
                row_slab: np.ndarray, row_capsule: np.ndarray, geometry: np.ndarray, frame_of: np.ndarray,
                near: np.ndarray, sep: np.ndarray, refined: np.ndarray, touched: np.ndarray, heap: np.ndarray,
                key: np.ndarray, box: np.ndarray, far: np.ndarray, inside: np.ndarray, hits: np.ndarray,
                flags: np.ndarray, segments: np.ndarray, ends: np.ndarray, summary: np.ndarray,
                needed: np.ndarray) -> int:
    """The whole conservative check of every obstacle in one compiled pass (`conservative.check_obstacles_numpy`
    step by step, in the same order, so the same rows and the same bounds come out).

    Per obstacle o (samples firsts[0, o]:firsts[0, o+1] of times/table; its intrinsic frames, rolled by the
    angle of cosine and sine params[o, :2], written into frames from firsts[1, o]; growth rate params[o, 2]):
    (slab block, obstacle interval) pairs under the timing model, settled at block level when far (-> far)
    or inside the obstacle throughout (-> inside), else expanded to (slab, interval) rows (-> rows: start,
    end, separation; row_slab, row_capsule); then the robot's sphere per row, the narrow phase of the near
    rows, the contacts (-> hits: start, end, capsule, slab), the segments at risk (-> segments, in increasing
    order, marked in the scratch flags: column = segment + segment_offset), and summary[o] = (smallest
    separation, first contact time). ends[o] = end offsets in rows, far, inside, hits, segments.

    Returns 0, or 1 when a buffer is too small (needed = the sizes of rows, far, inside; nothing judged),
    2 when obstacle needed[0] alone needs needed[1] > max_rows close pairs, 3 when all obstacles together
    need needed[0] > max_rows rows. Scratch: geometry, frame_of, near, sep, refined, touched, heap, key, box,
    flags.
    """
    obstacles = params.shape[0]
    blocks = block_first.shape[0]
    n_rows, n_far, n_inside = 0, 0, 0
    # phase A: rows, far and inside pairs of every obstacle
    for o in range(obstacles):
        first, count = firsts[0, o], firsts[0, o + 1] - firsts[0, o]
        frame0, frame_count = firsts[1, o], firsts[1, o + 1] - firsts[1, o]
        rate = params[o, 2]
        _segment_frames_into(table, first, count, params[o, 0], params[o, 1], frames, frame0)
        close = 0  # slabs of the close block pairs: past max_rows the obstacle is refused (counted, not expanded)
        j_first = 0
        for blk in range(blocks):
            block_lo, block_hi, live = _occupancy_s(block_start[blk], block_end[blk], timing)
            if not live:
                continue
            j_first = _after(times, first, count, block_lo, j_first)  # blocks come in time order: a good guess
            j_last = max(_after(times, first, count, block_hi, j_first), j_first)
            if j_last > j_first and times[first + j_last - 1] == block_hi:
                j_last -= 1  # side="left" for the interval holding block_hi
            j_last = max(j_last, j_first)
            for j in range(j_first, j_last + 1):
                edge_lo = -np.inf if j == 0 else times[first + j - 1]
                edge_hi = np.inf if j == count else times[first + j]
                t0, t1 = max(block_lo, edge_lo), min(block_hi, edge_hi)
                inner = _interval_bounds(times, table, first, count, rate, t0, t1, j, box, 0)
                gx, gy = block_centre[blk, 0] - box[0, 0], block_centre[blk, 1] - box[0, 1]
                gz = block_centre[blk, 2] - box[0, 2]
                gap = np.sqrt(gx * gx + gy * gy + gz * gz)
                coarse = gap - block_radius[blk] - max(box[0, 3], max(box[0, 4], box[0, 5])) - box[0, 6]
                if not coarse <= horizon:
                    if n_far < far.shape[0]:
                        far[n_far, 0], far[n_far, 1], far[n_far, 2] = t0, t1, coarse
                    n_far += 1
                    continue
                if gap + block_radius[blk] <= inner:  # a block inside the obstacle throughout: contact
                    if n_inside < inside.shape[0]:
                        inside[n_inside, 0], inside[n_inside, 1] = t0, t1
                        inside[n_inside, 2], inside[n_inside, 3] = blk, coarse
                    n_inside += 1
                    continue
                close += block_count[blk]
                if close > max_rows:
                    continue
                for kk in range(block_first[blk], block_first[blk] + block_count[blk]):
                    slab_lo, slab_hi, slab_live = _occupancy_s(slab_start[kk], slab_end[kk], timing)
                    r0, r1 = max(slab_lo, edge_lo), min(slab_hi, edge_hi)
                    if not (slab_live and r0 <= r1):
                        continue
                    if n_rows < rows.shape[0]:
                        rows[n_rows, 0], rows[n_rows, 1] = r0, r1
                        row_slab[n_rows] = kk
                        frame_of[n_rows] = frame0 + min(max(j - 1, 0), frame_count - 1)
                        _interval_bounds(times, table, first, count, rate, r0, r1, j, geometry, n_rows)
                    n_rows += 1
        if close > max_rows:
            needed[0], needed[1] = o, close
            return 2
        ends[o, 0], ends[o, 1], ends[o, 2] = n_rows, n_far, n_inside
    if n_rows > max_rows:
        needed[0] = n_rows
        return 3
    if n_rows > rows.shape[0] or n_far > far.shape[0] or n_inside > inside.shape[0]:
        needed[0], needed[1], needed[2] = n_rows, n_far, n_inside
        return 1
    # phase B: per obstacle, the robot's sphere per row, the narrow phase where it can matter, the verdict
    n_hits, n_segments = 0, 0
    for o in range(obstacles):
        flags[:] = 0
        row_lo = 0 if o == 0 else ends[o - 1, 0]
        far_lo = 0 if o == 0 else ends[o - 1, 1]
        inside_lo = 0 if o == 0 else ends[o - 1, 2]
        count = 0
        for r in range(row_lo, ends[o, 0]):
            kk = row_slab[r]
            dx, dy = robot_centre[kk, 0] - geometry[r, 0], robot_centre[kk, 1] - geometry[r, 1]
            dz = robot_centre[kk, 2] - geometry[r, 2]
            cut = (np.sqrt(dx * dx + dy * dy + dz * dz) - robot_radius[kk]
                   - max(geometry[r, 3], max(geometry[r, 4], geometry[r, 5])) - geometry[r, 6])
            rows[r, 2], row_capsule[r] = cut, 0
            if cut <= horizon:
                near[count] = r
                count += 1
        if count:
            _narrow_group(near, count, row_slab, geometry, frame_of, frames, a, b, radius, capsule_table,
                          horizon, iterations, band, sep, refined, touched, heap, key, rows, row_capsule)
        smallest, first_hit = np.inf, np.inf
        for r in range(row_lo, ends[o, 0]):
            smallest = min(smallest, rows[r, 2])
            if rows[r, 2] <= 0.0:
                hits[n_hits, 0], hits[n_hits, 1], hits[n_hits, 2], hits[n_hits, 3] = (
                    rows[r, 0], rows[r, 1], row_capsule[r], row_slab[r])
                n_hits += 1
                first_hit = min(first_hit, rows[r, 0])
                flags[slab_segment[row_slab[r]] + segment_offset] = 1
        for g in range(far_lo, ends[o, 1]):
            smallest = min(smallest, far[g, 2])
        for g in range(inside_lo, ends[o, 2]):
            smallest = min(smallest, inside[g, 3])
            blk = int(inside[g, 2])
            slab0 = block_first[blk]
            hits[n_hits, 0], hits[n_hits, 1], hits[n_hits, 2], hits[n_hits, 3] = inside[g, 0], inside[g, 1], 0, slab0
            n_hits += 1
            first_hit = min(first_hit, inside[g, 0])
            # a contained block flags every segment from the smallest to the largest of its (consecutive)
            # slabs' (build_sweep numbers them in time order: its first slab's to its last's)
            lowest, highest = slab_segment[slab0], slab_segment[slab0]
            for kk in range(slab0 + 1, slab0 + block_count[blk]):
                lowest, highest = min(lowest, slab_segment[kk]), max(highest, slab_segment[kk])
            for s in range(lowest, highest + 1):
                flags[s + segment_offset] = 1
        if n_hits > (0 if o == 0 else ends[o - 1, 3]):
            for s in range(flags.shape[0]):
                if flags[s]:
                    segments[n_segments] = s - segment_offset
                    n_segments += 1
        summary[o, 0], summary[o, 1] = smallest, first_hit
        ends[o, 3], ends[o, 4] = n_hits, n_segments
    return 0


@_jit
def _check_kernel(sweep_f8: np.ndarray, sweep_i8: np.ndarray, header: np.ndarray, times: np.ndarray,
                  table: np.ndarray, frames: np.ndarray, horizon: float, iterations: int, band: float,
                  max_rows: int, segment_offset: int, capacity: np.ndarray,
                  scratch_f8: np.ndarray, scratch_i8: np.ndarray, scratch_u8: np.ndarray, out_f8: np.ndarray,
                  out_i8: np.ndarray) -> int:
    """`_check_rows` with its 47 arrays packed into 12: dispatching a call costs about 0.2 microseconds per
    array argument (on a slow machine), and making a small array from Python a microsecond or more.

    sweep_f8, sweep_i8: the sweep packed once per plan (`_sweep_inputs`; sweep_i8 starts with the slab,
    capsule, block and segment counts); header: the timing terms (8, `Timing.occupancy_terms`), then per obstacle
    (O of them) where its samples start (O + 1: the last one where they end), where its frames start (O + 1),
    and its roll's cosine and sine and its growth rate (O x 3), all as floats (the offsets are small
    integers, exact in a float); capacity: rows, far, inside that the scratch and outputs hold; the scratch
    (scratch_f8: geometry, sep, key, box; scratch_i8: frame_of, near, heap; scratch_u8: refined, touched,
    flags) and the outputs (out_f8: rows, far, inside, hits, summary; out_i8: row_slab, row_capsule, ends,
    needed, segments) are carved here, in the order `_Workspace` and `Checked` use."""
    slabs, caps, blocks, n_segments = sweep_i8[0], sweep_i8[1], sweep_i8[2], sweep_i8[3]
    obstacles = (header.shape[0] - 10) // 5
    timing = header[:8]
    firsts = np.empty((2, obstacles + 1), dtype=np.int64)
    for o in range(obstacles + 1):
        firsts[0, o], firsts[1, o] = int(header[8 + o]), int(header[9 + obstacles + o])
    params = header[10 + 2 * obstacles:].reshape((obstacles, 3))
    n_rows, n_far, n_inside = capacity[0], capacity[1], capacity[2]
    at = 0
    slab_start = sweep_f8[at:at + slabs]
    at += slabs
    slab_end = sweep_f8[at:at + slabs]
    at += slabs
    robot_centre = sweep_f8[at:at + 3 * slabs].reshape((slabs, 3))
    at += 3 * slabs
    robot_radius = sweep_f8[at:at + slabs]
    at += slabs
    block_centre = sweep_f8[at:at + 3 * blocks].reshape((blocks, 3))
    at += 3 * blocks
    block_radius = sweep_f8[at:at + blocks]
    at += blocks
    block_start = sweep_f8[at:at + blocks]
    at += blocks
    block_end = sweep_f8[at:at + blocks]
    at += blocks
    a = sweep_f8[at:at + 3 * slabs * caps].reshape((slabs, caps, 3))
    at += 3 * slabs * caps
    b = sweep_f8[at:at + 3 * slabs * caps].reshape((slabs, caps, 3))
    at += 3 * slabs * caps
    radius = sweep_f8[at:at + slabs * caps].reshape((slabs, caps))
    at += slabs * caps
    capsule_table = sweep_f8[at:at + 8 * slabs * caps].reshape((slabs, 8, caps))
    slab_segment = sweep_i8[4:4 + slabs]
    block_first = sweep_i8[4 + slabs:4 + slabs + blocks]
    block_count = sweep_i8[4 + slabs + blocks:4 + slabs + 2 * blocks]
    geometry = scratch_f8[:7 * n_rows].reshape((n_rows, 7))
    sep = scratch_f8[7 * n_rows:(7 + caps) * n_rows].reshape((n_rows, caps))
    key = scratch_f8[(7 + caps) * n_rows:(8 + caps) * n_rows]
    box = scratch_f8[(8 + caps) * n_rows:(8 + caps) * n_rows + 7].reshape((1, 7))
    frame_of, near, heap = scratch_i8[:n_rows], scratch_i8[n_rows:2 * n_rows], scratch_i8[2 * n_rows:3 * n_rows]
    refined = scratch_u8[:caps * n_rows].reshape((n_rows, caps))
    touched = scratch_u8[caps * n_rows:(caps + 1) * n_rows]
    flags = scratch_u8[(caps + 1) * n_rows:(caps + 1) * n_rows + n_segments]
    rows = out_f8[:3 * n_rows].reshape((n_rows, 3))
    at = 3 * n_rows
    far = out_f8[at:at + 3 * n_far].reshape((n_far, 3))
    at += 3 * n_far
    inside = out_f8[at:at + 4 * n_inside].reshape((n_inside, 4))
    at += 4 * n_inside
    hits = out_f8[at:at + 4 * (n_rows + n_inside)].reshape((n_rows + n_inside, 4))
    at += 4 * (n_rows + n_inside)
    summary = out_f8[at:at + 2 * obstacles].reshape((obstacles, 2))
    row_slab, row_capsule = out_i8[:n_rows], out_i8[n_rows:2 * n_rows]
    at = 2 * n_rows
    ends = out_i8[at:at + 5 * obstacles].reshape((obstacles, 5))
    at += 5 * obstacles
    needed = out_i8[at:at + 3]
    segments = out_i8[at + 3:at + 3 + obstacles * n_segments]
    return _check_rows(slab_start, slab_end, slab_segment, robot_centre, robot_radius, block_first, block_count,
                       block_centre, block_radius, block_start, block_end, a, b, radius, capsule_table, timing, firsts,
                       times, table, params, frames, horizon, iterations, band, max_rows, segment_offset, rows,
                       row_slab, row_capsule, geometry, frame_of, near, sep, refined, touched, heap, key, box, far,
                       inside, hits, flags, segments, ends, summary, needed)


# --------------------------------------------------------------------------------------------------
# an obstacle message laid out as the last one: its numbers read and checked in one call


@_jit
def _reread_kernel(words: np.ndarray, raw: np.ndarray, doubles: np.ndarray, index: np.ndarray, expected: np.ndarray,
                   limits: np.ndarray, factor: np.ndarray, out_i8: np.ndarray, out_f8: np.ndarray) -> int:
    """`conversions._Layout.reread`'s numpy checks and gathers in one pass (every snapshot of a predictor
    sending the same people and steps again comes through here): 0 when the message is laid out as the
    layout's and all its numbers are valid, else 1 (read it again in full: that says what is wrong).

    words, raw, doubles: the message as uint32 words, bytes and float64 from byte 4 (little-endian CDR);
    index: the counts (words, bytes, checked markers, rows, obstacles), then the words and bytes compared,
    each checked marker's first number (in doubles: position, quaternion, scale), each row's checked marker,
    each row's stamp word, whether the next row is the same obstacle's (rows - 1), each obstacle's first
    row (obstacles + 1: the last, where they end); expected: the words' then the bytes' values; limits:
    each checked marker's ten lower bounds, then the upper bounds; factor: each row's containing-ellipsoid
    factor. Out: out_i8 the rows' stamps (ns); out_f8 the rows' positions (rows x 3), quaternions (rows x 4)
    and extents (rows x 3), then per obstacle its largest extents (obstacles x 3), then the largest extent of
    all (0 if none)."""
    n_words, n_bytes, n_checked, n_rows, n_obstacles = index[0], index[1], index[2], index[3], index[4]
    at = 5
    for i in range(n_words):
        if words[index[at + i]] != expected[i]:
            return 1
    at += n_words
    for i in range(n_bytes):
        if raw[index[at + i]] != expected[n_words + i]:
            return 1
    at += n_bytes
    high = 10 * n_checked
    for m in range(n_checked):  # NaN is within no bounds
        first = index[at + m]
        for c in range(10):
            value = doubles[first + c]
            if not (value >= limits[10 * m + c] and value <= limits[high + 10 * m + c]):
                return 1
    float_at, row_checked, stamp_word = at, at + n_checked, at + n_checked + n_rows
    follows, starts = stamp_word + n_rows, stamp_word + n_rows + max(n_rows - 1, 0)
    for r in range(n_rows):
        w = index[stamp_word + r]
        sec = np.int64(words[w])
        if sec >= 2147483648:  # int32 seconds
            sec -= 4294967296
        stamp = sec * 1000000000 + np.int64(words[w + 1])
        if stamp <= 0 or (r > 0 and index[follows + r - 1] != 0 and stamp <= out_i8[r - 1]):
            return 1  # unstamped, or steps out of order or repeated: grouped again in full
        out_i8[r] = stamp
    largest = out_f8[10 * n_rows:10 * n_rows + 3 * n_obstacles]
    overall = 0.0
    for o in range(n_obstacles):
        big0, big1, big2 = -np.inf, -np.inf, -np.inf
        for r in range(index[starts + o], index[starts + o + 1]):
            first = index[float_at + index[row_checked + r]]
            for c in range(3):
                out_f8[3 * r + c] = doubles[first + c]
            for c in range(4):
                out_f8[3 * n_rows + 4 * r + c] = doubles[first + 3 + c]
            f = factor[r]
            e0, e1, e2 = doubles[first + 7] * f, doubles[first + 8] * f, doubles[first + 9] * f
            out_f8[7 * n_rows + 3 * r], out_f8[7 * n_rows + 3 * r + 1], out_f8[7 * n_rows + 3 * r + 2] = e0, e1, e2
            big0, big1, big2 = max(big0, e0), max(big1, e1), max(big2, e2)
        largest[3 * o], largest[3 * o + 1], largest[3 * o + 2] = big0, big1, big2
        overall = max(overall, big0, big1, big2)
    out_f8[10 * n_rows + 3 * n_obstacles] = overall
    return 0


# --------------------------------------------------------------------------------------------------
# dispatch: the kernel once it is loaded, the numpy original until then



def _check_signature(numba):
    """The one signature compiled: C-contiguous arrays (the sweep packed once per plan, the carved views
    contiguous too), which lets LLVM vectorise the broad phase over the capsule table; inputs read-only (a
    writable array converts to read-only, not the other way round); scratch and outputs writable."""
    t = numba.types

    def array(dtype, ndim: int, readonly: bool = True):
        return t.Array(dtype, ndim, "C", readonly=readonly)

    def out(dtype, ndim: int):
        return array(dtype, ndim, False)

    f8, i8, u8 = t.float64, t.int64, t.uint8
    return i8(array(f8, 1), array(i8, 1),  # the sweep
              array(f8, 1), array(f8, 1), array(f8, 2), out(f8, 3),  # the timing and the obstacles
              f8, i8, f8, i8, i8, array(i8, 1),
              out(f8, 1), out(i8, 1), out(u8, 1), out(f8, 1), out(i8, 1))  # scratch, outputs


def _reread_signature(numba):
    """`_reread_kernel`'s one signature: the message's three views read-only, the layout's arrays too."""
    t = numba.types
    ro = functools.partial(t.Array, ndim=1, layout="C", readonly=True)
    return t.int64(ro(t.uint32), ro(t.uint8), ro(t.float64), ro(t.int64), ro(t.int64), ro(t.float64),
                   ro(t.float64), t.Array(t.int64, 1, "C"), t.Array(t.float64, 1, "C"))


_SEGMENT_SIGNATURE = "void(float64[:, :], float64[:, :], float64[:, :], int64, float64[:], float64[:])"
_FRAMES_SIGNATURE = "void(float64[:, :], float64, float64, float64[:, :, :])"

_lock = threading.Lock()
_ready = threading.Event()
_warm_thread: threading.Thread | None = None
compile_seconds: float | None = None  # how long loading (cache hit) or compiling the kernels took
compile_error: str | None = None
dispatch_error: str | None = None  # set if a call ever had argument types the compiled kernel does not take


def _compile() -> None:
    """Import numba, then load the kernel from the on-disk cache, or compile (and cache) it."""
    global compile_seconds, compile_error
    with _lock:
        if _ready.is_set() or compile_error is not None:
            return
        if not ENABLED:
            compile_error = "disabled by PACI_WATCHDOG_NUMBA"
            return
        start = time.perf_counter()
        try:
            import numba

            module = globals()
            for name in _JITTED:  # callees first: a caller finds their dispatchers when it compiles
                module[name] = _njit(numba, module[name], name in _INLINED)
            cast(Any, _check_kernel).compile(_check_signature(numba))
            cast(Any, _reread_kernel).compile(_reread_signature(numba))
            # only these signatures from now on: a call that needs another one fails loudly instead of
            # silently compiling for seconds mid-run (the wrappers always pass these types)
            cast(Any, _check_kernel).disable_compile()
            cast(Any, _reread_kernel).disable_compile()
            # the dispatcher's first typeof of an array imports numpy.ma (tens of ms): here, not in the first check
            import numpy.ma  # noqa: F401
        except Exception as exc:
            compile_error = repr(exc)
            return
        compile_seconds = time.perf_counter() - start
        _ready.set()


def start_warm_up() -> threading.Thread | None:
    """Load or compile the kernel in a background thread; until it is ready, calls use numpy.

    For the node: its first verdicts must not wait for a compilation (a cold cache takes seconds).
    """
    global _warm_thread
    if _ready.is_set() or compile_error is not None:
        return None
    with _lock:
        if _warm_thread is None:
            _warm_thread = threading.Thread(target=_compile, name="paci_watchdog-jit", daemon=True)
            _warm_thread.start()
    return _warm_thread


def ready(wait: bool = True) -> bool:
    """Is the compiled kernel usable now? With wait and no background warm-up running, load it here."""
    if _ready.is_set():
        return True
    if compile_error is not None:
        return False
    thread = _warm_thread
    if thread is not None and thread.is_alive():
        return False  # warming in the background: do not block, use numpy meanwhile
    if wait:
        _compile()
    return _ready.is_set()


def state() -> str:
    """Which check runs now, for diagnostics: "compiled", or "numpy" with the reason."""
    if _ready.is_set():
        if dispatch_error is None:
            return "compiled"
        return f"compiled (a call it could not take went to numpy: {dispatch_error})"
    if compile_error is not None:
        return f"numpy (compiled kernel unavailable: {compile_error})"
    thread = _warm_thread
    if thread is not None and thread.is_alive():
        return "numpy (compiled kernel loading)"
    return "numpy (compiled kernel not loaded)"


@dataclass
class Checked:
    """What one compiled check returns (`_check_kernel`), every obstacle's results in shared buffers:
    obstacle o owns rows[end(o-1, 0):end(o, 0)] (and likewise far: column 1, inside: 2, hits: 3, its at-risk
    segments: 4), end(o, column) = ends[5 o + column].

    rows (R, 3): start, end, separation lower bound of each (slab, obstacle interval) row; row_slab (R,);
    row_capsule (R,) the closest capsule; far (F, 3): start, end, separation bound of the block pairs settled
    as far; inside (G, 4): start, end, block, separation bound of the blocks inside an obstacle; hits (H, 4):
    start, end, capsule, slab of every possible contact. Views of out_f8 and out_i8, made when read."""

    status: int  # 0 judged; 2 one obstacle needs too many pairs; 3 all of them together do
    needed: list[int]  # status 2: (obstacle, pairs); status 3: (rows,)
    capacity: tuple[int, int, int]  # R, F, G
    out_f8: np.ndarray
    out_i8: np.ndarray
    ends: list[int]  # (O x 5) flat, Python numbers: a numpy scalar costs a microsecond or more per obstacle
    summary: list[float]  # (O x 2) flat: smallest separation bound, first contact time (inf: none)

    def part(self, o: int) -> Callable[[str], np.ndarray]:
        """Obstacle o's arrays by name (rows, row_slab, far, inside, hits), sliced when asked for: the
        `conservative.ConservativeVerdict.detail` of the kernel's verdicts."""
        return functools.partial(self._part, o)

    def _part(self, o: int, name: str) -> np.ndarray:
        column = _PART_COLUMN[name]
        lo = 0 if o == 0 else self.ends[5 * o - 5 + column]
        return self.whole(name)[lo:self.ends[5 * o + column]]

    def segments(self, lo: int, hi: int) -> list[int]:
        """The at-risk segments lo:hi of the list the kernel wrote (obstacle o's: end(o-1, 4):end(o, 4))."""
        at = 2 * self.capacity[0] + 5 * (len(self.ends) // 5) + 3
        return self.out_i8[at + lo:at + hi].tolist()

    def whole(self, name: str) -> np.ndarray:
        """One output whole, as `_check_kernel` carves it."""
        r = self.capacity[0]
        if name == "row_slab":
            return self.out_i8[:r]
        if name == "row_capsule":
            return self.out_i8[r:2 * r]
        start, width, count = _float_outputs(*self.capacity)[name]
        return self.out_f8[start:start + width * count].reshape(count, width)


_PART_COLUMN = {"rows": 0, "row_slab": 0, "far": 1, "inside": 2, "hits": 3}  # Checked.ends' column of each part


@functools.lru_cache(maxsize=8)  # per check: the capacity changes rarely
def _float_outputs(rows: int, far: int, inside: int) -> dict[str, tuple[int, int, int]]:
    """Where out_f8 holds each float output (start, columns, rows), in `_check_kernel`'s order; "end": its size.
    Read only (cached)."""
    layout, start = {}, 0
    for name, width, count in (("rows", 3, rows), ("far", 3, far), ("inside", 4, inside),
                               ("hits", 4, rows + inside)):
        layout[name] = (start, width, count)
        start += width * count
    layout["end"] = (start, 0, 0)
    return layout


class _Workspace(threading.local):
    """Scratch buffers kept between checks (per thread) and the output sizes to allocate next time."""

    def __init__(self) -> None:
        self.capacity = (4096, 1024, 256)  # rows, far, inside: grown to what a check needed
        self.scratch: tuple[np.ndarray, ...] = ()
        self.scratch_for: tuple[tuple[int, int, int], int, int] = ((0, 0, 0), 0, 0)
        self.frames = np.empty((64, 3, 3))  # the obstacles' frames (the kernel writes them; nothing returns them)

    def buffers(self, capsules: int, segments: int) -> tuple[np.ndarray, ...]:
        """The capacity as an array, then scratch_f8 (geometry, sep, key, box), scratch_i8 (frame_of, near,
        heap), scratch_u8 (refined, touched, flags) for it, as `_check_kernel` carves them."""
        if self.scratch_for != (self.capacity, capsules, segments):
            rows = self.capacity[0]
            self.scratch = (np.array(self.capacity, dtype=np.int64), np.empty((8 + capsules) * rows + 7),
                            np.empty(3 * rows, dtype=np.int64),
                            np.empty((capsules + 1) * rows + segments, dtype=np.uint8))
            self.scratch_for = (self.capacity, capsules, segments)
        return self.scratch

    def frames_for(self, count: int) -> np.ndarray:
        if self.frames.shape[0] < count:
            self.frames = np.empty((max(count, 2 * self.frames.shape[0]), 3, 3))
        return self.frames


_workspace = _Workspace()


def _sweep_inputs(sweep: ConservativeSweep) -> tuple:
    """The sweep packed as `_check_kernel` carves it (floats, then the counts and integers), its segment
    numbering and settings (cached: once per plan)."""
    cached = sweep.kernel_inputs
    if cached is None:
        i8 = np.int64
        segment = np.asarray(sweep.slab_segment, dtype=i8)
        offset = -int(segment.min()) if len(segment) else 0
        from paci_watchdog.check.conservative import capsule_table  # conservative imports this module

        table = sweep.capsule_table
        if table is None:  # a sweep not made by build_sweep (the tests' synthetic ones)
            table = capsule_table(sweep.sphere_centre, sweep.sphere_radius, sweep.half_axis, sweep.radius)
        floats = np.concatenate([np.asarray(x, dtype=float).ravel() for x in (
            sweep.slab_start, sweep.slab_end, sweep.robot_centre, sweep.robot_radius, sweep.block_centre,
            sweep.block_radius, sweep.block_start, sweep.block_end, sweep.a, sweep.b, sweep.radius, table)])
        slabs, capsules = sweep.a.shape[:2]
        segments = (int(segment.max()) if len(segment) else 0) + offset + 1
        ints = np.concatenate([[slabs, capsules, len(sweep.block_first), segments], segment, sweep.block_first,
                               sweep.block_count]).astype(i8)
        settings = sweep.settings
        cached = ((floats, ints), offset, segments, (float(settings.distance_horizon), int(settings.refine_iterations)))
        sweep.kernel_inputs = cached
    return cached


def _packed(obstacles: Sequence[ObstaclePrediction], timing_terms: Sequence[float]) -> tuple[tuple[np.ndarray, ...],
                                                                                             int]:
    """The kernel's header (`_check_kernel`: the timing terms, where each obstacle's samples and frames
    start, its roll's cosine and sine and its growth rate), every obstacle's samples and sample table end
    to end, and how many frames the kernel computes (`_segment_frames_into`): max(S-1, 1) per obstacle."""
    if len(obstacles) == 1:
        o = obstacles[0]
        samples = len(o.times)
        frames = max(samples - 1, 1)
        header = np.array([*timing_terms, 0.0, samples, 0.0, frames, math.cos(o.roll), math.sin(o.roll), o.growth_rate])
        return (header, np.ascontiguousarray(o.times), np.ascontiguousarray(o.sample_table)), frames
    sample_first = list(itertools.accumulate((len(o.times) for o in obstacles), initial=0))
    frame_first = list(itertools.accumulate((max(len(o.times) - 1, 1) for o in obstacles), initial=0))
    params = [x for o in obstacles for x in (math.cos(o.roll), math.sin(o.roll), o.growth_rate)]
    header = np.array([*timing_terms, *sample_first, *frame_first, *params], dtype=float)
    return ((header, np.concatenate([o.times for o in obstacles]), np.concatenate([o.sample_table for o in obstacles])),
            frame_first[-1])


def check(sweep: ConservativeSweep, obstacles: Sequence[ObstaclePrediction], timing_terms: Sequence[float],
          band: float, max_rows: int) -> Checked | None:
    """The whole conservative check in one compiled call; None while the kernel is not ready (use numpy)."""
    if not (_ready.is_set() or ready()) or not obstacles:
        return None
    (sweep_f8, sweep_i8), offset, segments, (horizon, iterations) = _sweep_inputs(sweep)
    packed, frame_count = _packed(obstacles, timing_terms)
    frames = _workspace.frames_for(frame_count)
    count, capsules = len(obstacles), int(sweep_i8[1])
    while True:
        rows_cap, far_cap, inside_cap = _workspace.capacity
        scratch = _workspace.buffers(capsules, segments)
        floats = _float_outputs(rows_cap, far_cap, inside_cap)["end"][0]
        out_f8 = np.empty(floats + 2 * count)  # rows, far, inside, hits, summary
        # row_slab, row_capsule, ends, needed, segments
        out_i8 = np.empty(2 * rows_cap + 5 * count + 3 + count * segments, dtype=np.int64)
        try:
            status = _check_kernel(sweep_f8, sweep_i8, *packed, frames, horizon, iterations, band, max_rows, offset,
                                   *scratch, out_f8, out_i8)
        except TypeError as exc:  # types the one compiled signature does not take: numpy answers, never a failure
            global dispatch_error
            dispatch_error = repr(exc)
            return None
        numbers = out_i8[2 * rows_cap:2 * rows_cap + 5 * count + 3].tolist()  # ends, needed
        needed = numbers[5 * count:]
        if status != 1:
            break
        # a buffer was too small: grow to what was needed (and some), judge again
        rows_cap, far_cap, inside_cap = (max(have, int(need * 1.25) + 16)
                                         for have, need in zip(_workspace.capacity, needed, strict=True))
        _workspace.capacity = (rows_cap, far_cap, inside_cap)
    return Checked(int(status), needed, (rows_cap, far_cap, inside_cap), out_f8, out_i8, numbers[:5 * count],
                   out_f8[floats:].tolist())


def reread_numbers(data: bytes, index: np.ndarray, expected: np.ndarray, limits: np.ndarray, factor: np.ndarray,
                   rows: int, obstacles: int) -> tuple[np.ndarray, np.ndarray] | bool:
    """`_reread_kernel` on one message (arguments as it takes them): (stamps, numbers) when it is laid out as
    the layout's and every number is valid, False when not (read it in full), True when the kernel cannot
    answer (not loaded yet, or this machine's byte order: the numpy re-read answers)."""
    if not _ready.is_set():
        return True
    size = len(data)
    out_i8, out_f8 = np.empty(rows, dtype=np.int64), np.empty(10 * rows + 3 * obstacles + 1)
    try:
        status = _reread_kernel(np.frombuffer(data, dtype="<u4", count=size // 4), np.frombuffer(data, dtype=np.uint8),
                                np.frombuffer(data, dtype="<f8", offset=4, count=(size - 4) // 8), index, expected,
                                limits, factor, out_i8, out_f8)
    except TypeError as exc:  # "<u4" is not this machine's uint32 (big-endian): numpy answers
        global dispatch_error
        dispatch_error = repr(exc)
        return True
    return (out_i8, out_f8) if status == 0 else False


def segment_ellipsoid_lower_bound(p0: np.ndarray, p1: np.ndarray, semi: np.ndarray, iterations: int,
                                  need: np.ndarray | None = None) -> np.ndarray:
    """Compiled `segment_ellipsoid_lower_bound_numpy` (same arguments, same result)."""
    need = np.full(len(p0), np.inf) if need is None else np.broadcast_to(need, (len(p0),))
    if not ready():
        return segment_ellipsoid_lower_bound_numpy(p0, p1, semi, iterations, need)
    f8 = np.float64
    out = np.empty(len(p0))
    with _lock:
        if not cast(Any, _segment_bounds_kernel).signatures:  # compiled on first use only: the node never needs it
            cast(Any, _segment_bounds_kernel).compile(_SEGMENT_SIGNATURE)
    _segment_bounds_kernel(np.asarray(p0, dtype=f8), np.asarray(p1, dtype=f8), np.asarray(semi, dtype=f8),
                           int(iterations), np.asarray(need, dtype=f8), out)
    return out


def segment_frames(positions: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """Compiled `obstacles.segment_frames` (the frames the compiled check uses), for the tests."""
    positions = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 3)
    if not ready():
        from paci_watchdog.core.obstacles import segment_frames as numpy_frames

        return numpy_frames(positions, roll)
    out = np.empty((max(len(positions) - 1, 1), 3, 3))
    with _lock:
        if not cast(Any, _segment_frames_kernel).signatures:  # compiled on first use only: the node never needs it
            cast(Any, _segment_frames_kernel).compile(_FRAMES_SIGNATURE)
    _segment_frames_kernel(positions, math.cos(roll), math.sin(roll), out)
    return out


# --------------------------------------------------------------------------------------------------
# numpy original of the narrow phase (used by conservative.check_obstacles_numpy): fallback and reference


def narrow_rows_numpy(sweep: ConservativeSweep, k: np.ndarray, frames: np.ndarray, centre: np.ndarray,
                      extra: np.ndarray, semi: np.ndarray, owner_row: np.ndarray,
                      band: float) -> tuple[np.ndarray, np.ndarray]:
    """Per row (obstacle, sub-slab) near the robot: separation lower bound and the closest capsule."""
    # Broad phase, two valid lower bounds: bounding spheres, and the ellipsoid's own bounding box
    # (a capsule sphere beyond the box along one ellipsoid axis cannot touch it).
    world = sweep.sphere_centre[k] - centre[:, None, :]  # (S, C, 3)
    wx, wy, wz = world[..., 0], world[..., 1], world[..., 2]
    by_sphere = np.sqrt(wx * wx + wy * wy + wz * wz) - semi.max(axis=1)[:, None] - sweep.sphere_radius[k]
    local = _into_frames(world, frames)  # in the ellipsoid frames
    half = np.abs(_into_frames(sweep.half_axis[k], frames))  # the capsule's half axis on each ellipsoid axis
    lx, ly, lz = local[..., 0], local[..., 1], local[..., 2]
    # separating axes along the ellipsoid's own axes (its bounding box) against the capsule itself;
    # elementwise maxima: reductions over a length-3 last axis are slow in numpy
    by_box = np.maximum(np.maximum(np.abs(lx) - half[..., 0] - semi[:, None, 0],
                                   np.abs(ly) - half[..., 1] - semi[:, None, 1]),
                        np.abs(lz) - half[..., 2] - semi[:, None, 2]) - sweep.radius[k]
    sep = np.maximum(by_sphere, by_box) - extra[:, None]
    rows = _NumpyRows(sweep, k, frames, centre, extra, semi, band)
    starts = np.flatnonzero(np.r_[True, owner_row[1:] != owner_row[:-1]])  # each obstacle's first row
    listed = sep <= sweep.settings.distance_horizon  # the pairs the narrow phase may refine
    refined = np.zeros(sep.shape, dtype=bool)
    _settle_possible_contacts(rows, sep, refined, listed)
    # an obstacle without a contact that stands: best first, as the compiled check (its _narrow_group)
    current = np.minimum.reduceat(sep.min(axis=1), starts)
    found = np.minimum.reduceat(np.where(refined, sep, np.inf).min(axis=1), starts)
    ends = np.r_[starts[1:], len(sep)]
    for g in np.flatnonzero(current > 0.0):
        _refine_best_first(rows, sep, refined, listed, int(starts[g]), int(ends[g]), float(found[g]))
    return sep.min(axis=1), np.argmin(sep, axis=1)


class _NumpyRows:
    """The near rows of the numpy narrow phase: refines (row, capsule) pairs as `_refined_bound` does."""

    def __init__(self, sweep: ConservativeSweep, k: np.ndarray, frames: np.ndarray, centre: np.ndarray,
                 extra: np.ndarray, semi: np.ndarray, band: float) -> None:
        self.sweep, self.k, self.frames, self.centre, self.extra, self.semi = sweep, k, frames, centre, extra, semi
        self.band = band

    def local(self, s: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The capsules' axis ends in their rows' ellipsoid frames, and their inflations."""
        kk, rot = self.k[s], self.frames[s]
        rel_a = _into_frames(self.sweep.a[kk, c] - self.centre[s], rot)
        rel_b = _into_frames(self.sweep.b[kk, c] - self.centre[s], rot)
        return rel_a, rel_b, self.sweep.radius[kk, c] + self.extra[s]

    def surely_touching(self, s: np.ndarray, c: np.ndarray) -> np.ndarray:
        rel_a, rel_b, inflate = self.local(s, c)
        return surely_within_numpy(rel_a, rel_b, self.semi[s], inflate)

    def refined(self, s: np.ndarray, c: np.ndarray, broad: np.ndarray) -> np.ndarray:
        rel_a, rel_b, inflate = self.local(s, c)
        lower = segment_ellipsoid_lower_bound_numpy(rel_a, rel_b, self.semi[s], self.sweep.settings.refine_iterations,
                                                    inflate + self.band)
        return np.maximum(broad, lower - inflate)


def _settle_possible_contacts(rows: _NumpyRows, sep: np.ndarray, refined: np.ndarray, listed: np.ndarray) -> None:
    """Every row with possible contacts (bound <= 0) stands if one is surely within reach; else its possible
    contacts are refined from the smallest bound up (ties: capsule order) until one stays <= 0 (the rest
    keep their bounds): the compiled check's order, so the same pairs are refined."""
    s, c = np.nonzero(listed & (sep <= 0.0))
    if not len(s):
        return
    sure = np.zeros(len(sep), dtype=bool)
    sure[s[rows.surely_touching(s, c)]] = True
    todo = ~sure[s]
    s, c = s[todo], c[todo]
    if not len(s):
        return
    order = np.lexsort((c, sep[s, c], s))  # by row, then bound, then capsule
    s, c = s[order], c[order]
    value = rows.refined(s, c, sep[s, c])
    stood = value <= 0.0
    row_start = np.flatnonzero(np.r_[True, s[1:] != s[:-1]])
    before: np.ndarray = np.cumsum(stood) - stood  # contacts that stood before this pair (over all rows)
    kept: np.ndarray = before == np.repeat(before[row_start], np.diff(np.r_[row_start, len(s)]))  # none yet in its row
    refined[s[kept], c[kept]] = True
    sep[s[kept], c[kept]] = value[kept]


def _refine_best_first(rows: _NumpyRows, sep: np.ndarray, refined: np.ndarray, listed: np.ndarray, lo: int, hi: int,
                       found: float) -> None:
    """One obstacle's rows lo:hi: refine its unrefined listed pairs in increasing order of their bound while it is
    at most the smallest bound found (found: the smallest refined so far), in chunks of growing size."""
    s, c = np.nonzero(listed[lo:hi] & ~refined[lo:hi])
    s = s + lo
    bound = sep[s, c]
    order = np.argsort(bound, kind="stable")
    s, c, bound = s[order], c[order], bound[order]
    done, chunk = 0, 32
    while done < len(s):
        end = min(len(s), done + chunk)
        value = rows.refined(s[done:end], c[done:end], bound[done:end])
        # the smallest refined bound before each pair of the chunk
        smallest_before = np.minimum(found, np.minimum.accumulate(np.r_[np.inf, value[:-1]]))
        stop = np.flatnonzero(bound[done:end] > smallest_before)
        if len(stop):
            end, value = done + int(stop[0]), value[:stop[0]]
        refined[s[done:end], c[done:end]] = True
        sep[s[done:end], c[done:end]] = value
        found = min(found, float(value.min(initial=np.inf)))
        if len(stop):
            return
        done, chunk = end, 2 * chunk


def surely_within_numpy(p0: np.ndarray, p1: np.ndarray, semi: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """`_surely_within_s` for P segments: is each surely within reach of its axis-aligned ellipsoid?"""
    d = p1 - p0
    s0, ds = p0 / semi, d / semi
    u = np.clip(-_dot(s0, ds) / np.maximum(_dot(ds, ds), 1e-18), 0.0, 1.0)
    c = s0 + u[:, None] * ds
    scaled = np.sqrt(_dot(c, c))
    p = p0 + u[:, None] * d
    with np.errstate(divide="ignore"):
        upper = np.sqrt(_dot(p, p)) * (1.0 - 1.0 / scaled)
    return (scaled <= 1.0) | (upper <= reach)


def segment_ellipsoid_lower_bound_numpy(p0: np.ndarray, p1: np.ndarray, semi: np.ndarray, iterations: int,
                                        need: np.ndarray | None = None) -> np.ndarray:
    """Lower bound (P,) on the distance from segments p0-p1 to axis-aligned ellipsoids with semi-axes.

    Every unit n gives min(n.p0, n.p1) - sqrt(sum(semi^2 n^2)) <= distance (a separating plane).
    Candidates: the normal at the scaled-space closest point, the direction to the centre's closest
    point, then alternating support point / closest segment point, refined only where the bound is
    still below `need` (the distance that would count as contact). Zero or negative when they meet.
    """
    d = p1 - p0
    s0, ds = p0 / semi, d / semi  # scaled space: the ellipsoid is the unit sphere
    u = np.clip(-_dot(s0, ds) / np.maximum(_dot(ds, ds), 1e-18), 0.0, 1.0)
    scaled_close = s0 + u[:, None] * ds
    inside = _dot(scaled_close, scaled_close) <= 1.0
    semi2 = semi * semi
    best = _plane_bound(scaled_close / semi, p0, p1, semi2)
    w = np.maximum(_dot(d, d), 1e-18)
    closest = p0 + np.clip(-_dot(p0, d) / w, 0.0, 1.0)[:, None] * d
    best = np.maximum(best, _plane_bound(closest, p0, p1, semi2))
    todo = np.flatnonzero(~inside & (best < (need if need is not None else np.inf)))
    if len(todo) and iterations > 0:
        q0, dd, ww, sq, pt = p0[todo], d[todo], w[todo], semi2[todo], closest[todo]
        q1 = q0 + dd
        sub_best = best[todo]
        for _ in range(iterations):
            n = pt - _support(_unit(pt), sq)  # from the ellipsoid's support point towards the segment
            support = _support(_unit(n), sq)
            pt = q0 + np.clip(_dot(support - q0, dd) / ww, 0.0, 1.0)[:, None] * dd
            sub_best = np.maximum(sub_best, _plane_bound(pt - support, q0, q1, sq))
        best[todo] = sub_best
    return np.where(inside, np.minimum(best, 0.0), best)


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Row-wise dot product of (P, 3) arrays, summed x, y, z in turn as the kernel sums them (einsum may
    pair the terms otherwise, and the iterated planes amplify a last-bit difference)."""
    return x[:, 0] * y[:, 0] + x[:, 1] * y[:, 1] + x[:, 2] * y[:, 2]


def _into_frames(x: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """x @ frames: x's rows (S, 3) or (S, C, 3) in the S frames' axes, summed over x's components in turn as
    the kernel sums them (matmul may fuse or pair the terms otherwise)."""
    f = frames if x.ndim == 2 else frames[:, None]
    return x[..., 0:1] * f[..., 0, :] + x[..., 1:2] * f[..., 1, :] + x[..., 2:3] * f[..., 2, :]


def _unit(x: np.ndarray) -> np.ndarray:
    """x normalised as the kernel does it: times the reciprocal of its clamped norm (not divided by it)."""
    return x * (1.0 / np.maximum(np.sqrt(_dot(x, x)), 1e-18))[:, None]


def _plane_bound(n: np.ndarray, p0: np.ndarray, p1: np.ndarray, semi2: np.ndarray) -> np.ndarray:
    """min over the segment of n.x minus the ellipsoid's support h(n), for unit n (any n is valid)."""
    n = _unit(n)
    return np.minimum(_dot(n, p0), _dot(n, p1)) - np.sqrt(_dot(semi2, n * n))


def _support(n: np.ndarray, semi2: np.ndarray) -> np.ndarray:
    """Support point of an axis-aligned ellipsoid in unit directions n: semi^2 n / |semi n|."""
    return semi2 * n * (1.0 / np.maximum(np.sqrt(_dot(semi2, n * n)), 1e-18))[:, None]
