"""The paper's method as published (sections 2.2-2.4): Coons-patch robot sweep, swept ellipse, grid overlay.

Kept faithful on purpose, approximations included, so the conservative method can be measured
against it. Pure core: numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.obstacles import ObstaclePrediction
from paci_watchdog.core.plan import Plan
from paci_watchdog.core.settings import WatchdogSettings

# Grid keys pack (ix, iy, iz, it) into one int64: 16 bits per spatial axis, 15 for time.
_SPATIAL_BITS = 16
_TIME_BITS = 15
_SPATIAL_OFFSET = 1 << (_SPATIAL_BITS - 1)
_TIME_OFFSET = 1 << (_TIME_BITS - 1)


def coons_patch(c0: np.ndarray, c1: np.ndarray, d0: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """Discrete Coons patch (Eq. 3) from its four boundary curves.

    c0, c1: (..., m, D) boundaries at v=0 and v=1 (indexed by i along u);
    d0, d1: (..., n, D) boundaries at u=0 and u=1 (indexed by j along v).
    Returns (..., m, n, D); its boundary rows and columns are the given curves exactly.
    """
    m, n = c0.shape[-2], d0.shape[-2]
    u = np.linspace(0.0, 1.0, m)[:, None, None]
    v = np.linspace(0.0, 1.0, n)[None, :, None]
    c0e, c1e = c0[..., :, None, :], c1[..., :, None, :]
    d0e, d1e = d0[..., None, :, :], d1[..., None, :, :]
    p00, p10 = c0[..., None, None, 0, :], c0[..., None, None, -1, :]
    p01, p11 = c1[..., None, None, 0, :], c1[..., None, None, -1, :]
    ruled_v = (1 - v) * c0e + v * c1e
    ruled_u = (1 - u) * d0e + u * d1e
    bilinear = (1 - u) * (1 - v) * p00 + u * (1 - v) * p10 + (1 - u) * v * p01 + u * v * p11
    return ruled_v + ruled_u - bilinear


def _lines(p: np.ndarray, q: np.ndarray, count: int) -> np.ndarray:
    """Straight boundary curves from p (..., D) to q (..., D) with count nodes: (..., count, D)."""
    s = np.linspace(0.0, 1.0, count)[:, None]
    return p[..., None, :] * (1 - s) + q[..., None, :] * s


def patch_normals(patch_xyz: np.ndarray) -> np.ndarray:
    """Unit normal (Eq. 4) per patch (..., m, n, 3) from its centre and two corners on the t_k edge.

    A degenerate patch (a link that does not move, or a zero-area patch) has no normal from Eq. 4;
    it takes a unit vector perpendicular to the link so the offset surfaces still exist.
    """
    m, n = patch_xyz.shape[-3], patch_xyz.shape[-2]
    centre = patch_xyz[..., (m - 1) // 2: m // 2 + 1, (n - 1) // 2: n // 2 + 1, :].mean(axis=(-3, -2))
    corner_a = patch_xyz[..., 0, 0, :]
    corner_b = patch_xyz[..., 0, n - 1, :]
    normal = np.cross(corner_a - centre, corner_b - centre)
    length = np.linalg.norm(normal, axis=-1, keepdims=True)
    link = corner_b - corner_a
    fallback = np.cross(link, np.array([0.0, 0.0, 1.0]))
    weak = np.linalg.norm(fallback, axis=-1, keepdims=True) < 1e-9
    fallback = np.where(weak, np.cross(link, np.array([1.0, 0.0, 0.0])), fallback)
    fb_len = np.linalg.norm(fallback, axis=-1, keepdims=True)
    fallback = np.where(fb_len > 1e-12, fallback / np.maximum(fb_len, 1e-12), np.array([0.0, 0.0, 1.0]))
    degenerate = length < 1e-12
    return np.where(degenerate, fallback, normal / np.maximum(length, 1e-12))


@dataclass
class PaperSweep:
    """The robot's space-time point cloud, with grid keys sorted once per plan for re-checks."""

    points: np.ndarray  # (M, 4) x, y, z, t
    segment: np.ndarray  # (M,) plan segment of each point
    link: np.ndarray  # (M,) link index of each point
    sorted_keys: np.ndarray  # (M,) grid keys, ascending
    order: np.ndarray  # (M,) permutation: sorted_keys = keys[order]
    unique_keys: np.ndarray  # sorted distinct robot cells
    settings: WatchdogSettings
    pose_times: np.ndarray


def grid_keys(xyz: np.ndarray, t: np.ndarray, grid: float, time_step: float) -> tuple[np.ndarray, np.ndarray]:
    """Pack rounded (x, y, z, t) cells into int64 keys; also a mask of points the key can represent."""
    cells = np.rint(xyz / grid).astype(np.int64) + _SPATIAL_OFFSET
    tbin = np.rint(t / time_step).astype(np.int64) + _TIME_OFFSET
    ok = np.all((cells >= 0) & (cells < (1 << _SPATIAL_BITS)), axis=-1) & (tbin >= 0) & (tbin < (1 << _TIME_BITS))
    cells = np.where(ok[:, None], cells, 0)
    tbin = np.where(ok, tbin, 0)
    keys = (((cells[:, 0] << _SPATIAL_BITS) | cells[:, 1]) << _SPATIAL_BITS | cells[:, 2]) << _TIME_BITS | tbin
    return keys, ok


MAX_SWEEP_POINTS = 50_000_000  # points of a robot sweep or of one obstacle's cloud: beyond it refused, never allocated


def build_robot_sweep(robot: RobotModel, plan: Plan, settings: WatchdogSettings) -> PaperSweep:
    """Robot sweep of section 2.2: FK at `resolution` poses, a Coons patch per link and pose pair,
    offset by +/- half the arm width along the patch normal."""
    resolution = max(int(settings.resolution), 2)
    m, n = settings.mesh
    points = 2 * (resolution - 1) * len(robot.links) * m * n
    if points > MAX_SWEEP_POINTS:
        raise InputError(f"the paper sweep needs {points} points (resolution {resolution} x {len(robot.links)} "
                         f"links x mesh {m}x{n}, both sides); the limit is {MAX_SWEEP_POINTS}: refusing rather than "
                         "allocating it")
    pose_times = np.linspace(*plan.window, resolution)  # poses on the controller's polynomials
    chain = robot.chain_points(plan.interpolate(pose_times))  # (P, K, 3)
    a = chain[:, robot.links[:, 0]]  # (P, L, 3) one end of every link
    b = chain[:, robot.links[:, 1]]  # (P, L, 3) the other end
    links = a.shape[1]
    tt = np.broadcast_to(pose_times[:, None, None], (resolution, links, 1))
    a4 = np.concatenate([a, tt], axis=-1)  # x, y, z, t
    b4 = np.concatenate([b, tt], axis=-1)
    a0, a1, b0, b1 = a4[:-1], a4[1:], b4[:-1], b4[1:]
    curve1 = _lines(a0, a1, m)  # joint a from t_k to t_k+1   (v = 0)
    curve3 = _lines(b0, b1, m)  # joint b from t_k to t_k+1   (v = 1)
    curve4 = _lines(a0, b0, n)  # along the link at t_k        (u = 0)
    curve2 = _lines(a1, b1, n)  # along the link at t_k+1      (u = 1)
    patch = coons_patch(curve1, curve3, curve4, curve2)  # (P-1, L, m, n, 4)
    normal = patch_normals(patch[..., :3])  # (P-1, L, 3)
    offset = 0.5 * settings.arm_width * normal[:, :, None, None, :]
    xyz = np.concatenate([patch[..., :3] + offset, patch[..., :3] - offset], axis=0)
    t = np.concatenate([patch[..., 3], patch[..., 3]], axis=0)
    link_idx = np.broadcast_to(np.arange(links)[None, :, None, None], t.shape)
    xyz = xyz.reshape(-1, 3)
    t = t.reshape(-1)
    segment = plan.segment_at(t)
    keys, ok = grid_keys(xyz, t, settings.grid, settings.time_step)
    if not ok.all():  # a part of the sweep no obstacle key could ever match: it would go unchecked
        raise InputError(f"the paper sweep leaves the grid keys' range (each axis within "
                         f"{(1 << (_SPATIAL_BITS - 1)) * settings.grid:g} m of the origin, plan time within "
                         f"{(1 << (_TIME_BITS - 1)) * settings.time_step:g} s at time_step {settings.time_step:g} s)")
    order = np.argsort(keys)
    sorted_keys = keys[order]
    first = np.empty(len(sorted_keys), dtype=bool)  # distinct cells straight from the sorted keys
    first[:1] = True
    np.not_equal(sorted_keys[1:], sorted_keys[:-1], out=first[1:])
    unique_keys = sorted_keys[first & (sorted_keys >= 0)]
    return PaperSweep(np.column_stack([xyz, t]), segment, link_idx.reshape(-1).copy(), sorted_keys, order,
                      unique_keys, settings, pose_times)


def obstacle_cloud(obstacle: ObstaclePrediction, settings: WatchdogSettings,
                   t_min: float = -np.inf, t_max: float = np.inf) -> np.ndarray:
    """Swept ellipse of section 2.3 (Eq. 5-9): perimeter points (M, 4) at every standard time step.

    The obstacle never vanishes: over [t_min, t_max] it is held before its first and after its last
    sample (infinite bounds: just its samples). Each step takes its own predicted extents."""
    t0 = obstacle.times[0] if not np.isfinite(t_min) else t_min
    t1 = obstacle.times[-1] if not np.isfinite(t_max) else t_max
    dt = settings.time_step
    first, last = np.ceil(t0 / dt - 1e-9), np.floor(t1 / dt + 1e-9)  # floats: a span of 1e300 s must not wrap
    if last < first:
        return np.empty((0, 4))
    if last - first + 1 > MAX_SWEEP_POINTS:
        raise InputError(f"the paper method's cloud of obstacle '{obstacle.id}' needs {last - first + 1:.3g} time "
                         f"steps of {dt:g} s; the limit is {MAX_SWEEP_POINTS} points: refusing rather than "
                         "allocating it")
    steps = np.arange(int(first), int(last) + 1) * dt
    g = obstacle.growth(steps)
    extents = obstacle.extents_at(steps)
    semi_w = 0.5 * extents[:, 1] + g
    semi_h = 0.5 * extents[:, 2] + g
    perimeter = max(16.0, float(np.ceil(2 * np.pi * max(semi_w.max(), semi_h.max()) / settings.grid)))
    if len(steps) * perimeter > MAX_SWEEP_POINTS:  # e.g. a 1 m person at grid 1e-4 m over 15 000 time steps
        raise InputError(f"the paper method's cloud of obstacle '{obstacle.id}' needs {len(steps) * perimeter:.3g} "
                         f"points ({len(steps)} time steps of {dt:g} s x {perimeter:.0f} perimeter points at grid "
                         f"{settings.grid:g} m); the limit is {MAX_SWEEP_POINTS}: refusing rather than allocating it")
    count = int(perimeter)
    theta = np.linspace(0.0, 2 * np.pi, count, endpoint=False)
    frames = obstacle.frames[obstacle.segment_index(steps)]  # (T, 3, 3) columns T, N, B
    centre = obstacle.centre(steps)
    local_n = semi_w[:, None] * np.cos(theta)[None, :]
    local_b = semi_h[:, None] * np.sin(theta)[None, :]
    xyz = centre[:, None, :] + local_n[..., None] * frames[:, None, :, 1] + local_b[..., None] * frames[:, None, :, 2]
    t = np.broadcast_to(steps[:, None], local_n.shape)
    return np.column_stack([xyz.reshape(-1, 3), t.reshape(-1)])


@dataclass
class PaperVerdict:
    collision: bool
    first_collision_time: float | None
    at_risk_segments: list[int]
    colliding_points: np.ndarray  # (M, 4) robot points in common cells


def check_obstacle(sweep: PaperSweep, obstacle: ObstaclePrediction, t_from: float = -np.inf) -> PaperVerdict:
    """Overlay of section 2.4: common (x, y, z, t) cells of the two clouds are collisions."""
    settings = sweep.settings
    t_lo = max(float(sweep.pose_times[0]), t_from)
    t_hi = float(sweep.pose_times[-1]) + settings.time_step
    cloud = obstacle_cloud(obstacle, settings, t_lo - settings.time_step, t_hi)
    if len(cloud) == 0 or len(sweep.unique_keys) == 0:
        return PaperVerdict(False, None, [], np.empty((0, 4)))
    keys, ok = grid_keys(cloud[:, :3], cloud[:, 3], settings.grid, settings.time_step)
    keys = keys[ok]
    pos = np.searchsorted(sweep.unique_keys, keys)
    pos = np.minimum(pos, len(sweep.unique_keys) - 1)
    common = np.unique(keys[sweep.unique_keys[pos] == keys])
    if len(common) == 0:
        return PaperVerdict(False, None, [], np.empty((0, 4)))
    lo = np.searchsorted(sweep.sorted_keys, common, side="left")
    hi = np.searchsorted(sweep.sorted_keys, common, side="right")
    counts = hi - lo
    starts = np.repeat(lo - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
    idx = sweep.order[starts]
    points = sweep.points[idx]
    keep = points[:, 3] >= t_from - 0.5 * settings.time_step
    idx, points = idx[keep], points[keep]
    if len(idx) == 0:
        return PaperVerdict(False, None, [], np.empty((0, 4)))
    first = float(np.rint(points[:, 3].min() / settings.time_step) * settings.time_step)
    return PaperVerdict(True, first, sorted(int(s) for s in np.unique(sweep.segment[idx])), points)
