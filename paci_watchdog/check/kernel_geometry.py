"""The compiled check's geometry (numba, `jit`): scalar separation bounds and the obstacles' frames and extents.

Why scalars: in the compiled check every capsule-ellipsoid pair is a few dozen floating point operations in
registers; the numpy originals (`narrow_numpy`, `core.obstacles`) do the same arithmetic in the same order on
whole arrays, so both give the same bounds to the bit (test_kernels.py compares them). Everything here runs in
the ellipsoid's frame, where it is axis-aligned. Called from `kernel_check`; `_segment_bounds_kernel` and
`_segment_frames_kernel` are the tests' entries (`kernels.segment_ellipsoid_lower_bound`, `kernels.segment_frames`).
"""

from __future__ import annotations

import numpy as np

from paci_watchdog.check.jit import jit, jit_inlined
from paci_watchdog.core.limits import MOVING_STEP

# the tests' entries, compiled on first use only (the node never needs them)
SEGMENT_SIGNATURE = "void(float64[:, :], float64[:, :], float64[:, :], int64, float64[:], float64[:])"
FRAMES_SIGNATURE = "void(float64[:, :], float64, float64, float64[:, :, :])"


# --------------------------------------------------------------------------------------------------
# separation bounds of one capsule (a segment and a radius) and one axis-aligned ellipsoid


@jit
def _plane_bound_s(nx: float, ny: float, nz: float, p0x: float, p0y: float, p0z: float, p1x: float, p1y: float,
                   p1z: float, s2x: float, s2y: float, s2z: float) -> float:
    """min over the segment of n.x minus the ellipsoid's support h(n), for n normalised (any n is valid)."""
    inv = 1.0 / max(np.sqrt(nx * nx + ny * ny + nz * nz), 1e-18)
    nx, ny, nz = nx * inv, ny * inv, nz * inv
    return (min(nx * p0x + ny * p0y + nz * p0z, nx * p1x + ny * p1y + nz * p1z)
            - np.sqrt(s2x * (nx * nx) + s2y * (ny * ny) + s2z * (nz * nz)))


@jit
def _support_s(nx: float, ny: float, nz: float, s2x: float, s2y: float, s2z: float) -> tuple[float, float, float]:
    """Support point of the ellipsoid in the direction of n (normalised here): semi^2 n / |semi n|."""
    inv = 1.0 / max(np.sqrt(nx * nx + ny * ny + nz * nz), 1e-18)
    nx, ny, nz = nx * inv, ny * inv, nz * inv
    h = 1.0 / max(np.sqrt(s2x * (nx * nx) + s2y * (ny * ny) + s2z * (nz * nz)), 1e-18)
    return s2x * nx * h, s2y * ny * h, s2z * nz * h


@jit
def _scaled_closest_s(p0x: float, p0y: float, p0z: float, dx: float, dy: float, dz: float, ax: float, ay: float,
                      az: float) -> tuple[float, float, float, float]:
    """The point p0 + u d of a segment closest to the centre in the ellipsoid's scaled space (where it is
    the unit ball): u and that point, scaled."""
    s0x, s0y, s0z = p0x / ax, p0y / ay, p0z / az
    dsx, dsy, dsz = dx / ax, dy / ay, dz / az
    u = -(s0x * dsx + s0y * dsy + s0z * dsz) / max(dsx * dsx + dsy * dsy + dsz * dsz, 1e-18)
    u = min(max(u, 0.0), 1.0)
    return u, s0x + u * dsx, s0y + u * dsy, s0z + u * dsz


@jit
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


@jit
def _segment_bounds_kernel(p0: np.ndarray, p1: np.ndarray, semi: np.ndarray, iterations: int, need: np.ndarray,
                           out: np.ndarray) -> None:
    """_segment_bound_s over P segment-ellipsoid pairs into out (for tests and the reference comparison)."""
    for i in range(p0.shape[0]):
        out[i] = _segment_bound_s(p0[i, 0], p0[i, 1], p0[i, 2], p1[i, 0], p1[i, 1], p1[i, 2], semi[i, 0],
                                  semi[i, 1], semi[i, 2], iterations, need[i])


@jit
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


@jit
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


@jit_inlined
def _surely_touching(r: int, c: int, slab: np.ndarray, geometry: np.ndarray, frame_of: np.ndarray,
                     frames: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray) -> bool:
    """Is capsule c surely within reach of row r's ellipsoid? Then no separating plane exists: a possible
    contact that refining could not clear."""
    p0x, p0y, p0z, p1x, p1y, p1z, inflate = _pair_local(r, c, slab, geometry, frame_of, frames, a, b, radius)
    return _surely_within_s(p0x, p0y, p0z, p1x, p1y, p1z, geometry[r, 3], geometry[r, 4], geometry[r, 5], inflate)


@jit_inlined
def _refined_bound(r: int, c: int, slab: np.ndarray, geometry: np.ndarray, frame_of: np.ndarray,
                   frames: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray, iterations: int,
                   band: float) -> float:
    """The narrow-phase separation bound of capsule c (row r's slab) against row r's ellipsoid."""
    p0x, p0y, p0z, p1x, p1y, p1z, inflate = _pair_local(r, c, slab, geometry, frame_of, frames, a, b, radius)
    return _segment_bound_s(p0x, p0y, p0z, p1x, p1y, p1z, geometry[r, 3], geometry[r, 4], geometry[r, 5],
                            iterations, inflate + band) - inflate


# --------------------------------------------------------------------------------------------------
# an obstacle's samples: where an interval of it is, and its intrinsic frames


@jit
def _after(times: np.ndarray, first: int, count: int, t: float, guess: int) -> int:
    """np.searchsorted(times[first:first+count], t, side="right"), walking from guess (usually right already)."""
    g = min(max(guess, 0), count)
    while g > 0 and times[first + g - 1] > t:
        g -= 1
    while g < count and times[first + g] <= t:
        g += 1
    return g


@jit
def _interval_bounds(times: np.ndarray, table: np.ndarray, first: int, count: int, rate: float, t0: float,
                     t1: float, j: int, geometry: np.ndarray, at: int, tfirst: int) -> float:
    """`conservative._obstacle_bounds` over [t0, t1] within obstacle interval j: centre (3), semi-axes (3)
    and added distance into geometry[at] (7 columns; a row index, not a view of the row: a view per row cost
    2.5 % of a whole check); returns the radius of a ball about the centre it contains.

    The obstacle's sample times are times[first:first+count], its sample table rows table[tfirst:tfirst+count]
    (apart: the speed advice's runs share one table under several timings). Centre and extents at t0 and t1
    as `ObstaclePrediction.centre_and_extents` has them (the same clamping, sample index and arithmetic, so
    the same values to the bit)."""
    tm = 0.5 * (t0 + t1)
    start = times[first]
    grown = rate * max(tm - start, 0.0)
    i0, i1, a0, a1 = 0, 0, 0.0, 0.0
    if count > 1:
        last = times[first + count - 1]
        tc0, tc1 = min(max(t0, start), last), min(max(t1, start), last)
        i0 = min(max(_after(times, first, count, tc0, j) - 1, 0), count - 2)
        i1 = min(max(_after(times, first, count, tc1, j) - 1, 0), count - 2)
        a0 = (tc0 - times[first + i0]) / (times[first + i0 + 1] - times[first + i0])
        a1 = (tc1 - times[first + i1]) / (times[first + i1 + 1] - times[first + i1])
    i0 += tfirst
    i1 += tfirst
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


@jit
def _step_s(table: np.ndarray, row: int) -> tuple[float, float, float, float]:
    """The step from position row to row + 1 of a sample table, and its length."""
    dx, dy, dz = table[row + 1, 0] - table[row, 0], table[row + 1, 1] - table[row, 1], table[row + 1, 2] - table[row, 2]
    return dx, dy, dz, np.sqrt(dx * dx + dy * dy + dz * dz)


@jit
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


@jit
def _segment_frames_kernel(positions: np.ndarray, c: float, s: float, frames: np.ndarray) -> None:
    """_segment_frames_into for one polyline (for the tests: the compiled frames against the numpy ones)."""
    _segment_frames_into(positions, 0, positions.shape[0], c, s, frames, 0)
