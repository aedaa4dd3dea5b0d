"""The narrow phase of the compiled check (numba, `jit`): one obstacle's near rows refined capsule by capsule.

Why a module of its own: `kernel_check` holds the pass over the rows; this is the part that bounds the
separation of each near (slab, obstacle interval) row, best first from a heap, refining only where it can
matter (`narrow_numpy` is its numpy original). `jit` binds these names in `kernel_check` to their dispatchers.
"""

from __future__ import annotations

import numpy as np

from paci_watchdog.check.jit import jit
from paci_watchdog.check.kernel_geometry import _refined_bound, _surely_touching


@jit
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


@jit
def _smallest_unrefined(sep: np.ndarray, refined: np.ndarray, i: int, caps: int) -> int:
    """The capsule of the smallest bound not refined yet in row i (first of equals), -1 when none is left."""
    pick = -1
    for c in range(caps):
        if refined[i, c] == 0 and (pick < 0 or sep[i, c] < sep[i, pick]):
            pick = c
    return pick


@jit
def _touch(i: int, refined: np.ndarray, touched: np.ndarray) -> None:
    """Row i is about to have a bound refined: its refined flags start at 0 (set lazily, rows no refinement
    touches never pay for them)."""
    if not touched[i]:
        refined[i, :] = 0
        touched[i] = 1


@jit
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
