"""The numpy original of the compiled narrow phase: the fallback while the kernel loads, and its reference.

Why beside the kernel, not inside it: `conservative.check_obstacles_numpy` runs it when numba is missing,
disabled or still compiling, and the tests (test_kernels.py: both against each other on random plans,
obstacles and timing, and the bound against coal and a dense truth) and benchmarks compare the kernel
against it. It does the kernel's arithmetic in the kernel's order (no einsum, no matmul: their summation
order is numpy's choice), so the two agree to the bit.
"""

from __future__ import annotations

import numpy as np

from paci_watchdog.check.sweep import ConservativeSweep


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
