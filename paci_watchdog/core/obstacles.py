"""Obstacle predictions: timed centroid samples, the intrinsic frame and the growing ellipsoid.

Geometry follows the scenario semantics, version 2 (test/scenarios/README.md): gravity-aligned
Frenet frame, roll about the tangent, semi-axes (depth/2+g, width/2+g, height/2+g) along (T, N, B),
g = rate * max(0, t - t_first). An obstacle never vanishes: before its first sample it stands at the
first, after its last it stands at the last (still growing); a single sample is a standing obstacle.
Per-sample extents are interpolated linearly between samples and held outside them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.limits import MAX_LENGTH, MOVING_STEP


@dataclass(frozen=True)
class ObstaclePrediction:
    """One predicted obstacle: sizes are full lengths in metres, times on the plan's clock."""

    id: str
    width: float
    height: float
    depth: float
    times: np.ndarray  # (S,)
    positions: np.ndarray  # (S, 3)
    growth_rate: float = 0.0
    roll: float = 0.0
    extents: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))  # (S, 3) depth, width, height per
    # sample; empty: every sample has the size above

    def __post_init__(self) -> None:
        if len(self.extents) == 0:
            base = np.array([self.depth, self.width, self.height], dtype=float)
            object.__setattr__(self, "extents", np.tile(base, (len(self.times), 1)))

    @property
    def largest_extents(self) -> np.ndarray:
        """(3,) the largest depth, width, height over the samples."""
        return self.extents.max(axis=0)

    def extents_at(self, t: np.ndarray) -> np.ndarray:
        """Full extents (len(t), 3) along (T, N, B) at times t: linear between samples, held outside."""
        t = np.asarray(t, dtype=float)
        return np.stack([np.interp(t, self.times, self.extents[:, k]) for k in range(3)], axis=-1)

    @cached_property
    def frames(self) -> np.ndarray:
        """(max(S-1, 1), 3, 3) rotation per sample segment; columns are T, N, B (roll applied).

        Computed once per prediction: re-checks against several plans reuse it.
        """
        return segment_frames(self.positions, self.roll)

    @cached_property
    def sample_table(self) -> np.ndarray:
        """(S, 6) centre and extents per sample, interpolated together (one search for both); the compiled
        check reads it as it is."""
        return np.hstack([self.positions, self.extents])

    def centre_and_extents(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """centre(t) and extents_at(t) (each (len(t), 3)) in one pass: the checker's hot path."""
        t = np.asarray(t, dtype=float)
        table = self.sample_table
        if len(self.times) == 1:
            row = np.broadcast_to(table[0], (len(t), 6))
            return row[:, :3], row[:, 3:]
        tc = np.clip(t, self.times[0], self.times[-1])
        i = np.clip(np.searchsorted(self.times, tc, side="right") - 1, 0, len(self.times) - 2)
        a = ((tc - self.times[i]) / (self.times[i + 1] - self.times[i]))[:, None]
        out = table[i] + a * (table[i + 1] - table[i])
        return out[:, :3], out[:, 3:]

    def growth(self, t: np.ndarray) -> np.ndarray:
        """Added semi-axis length g(t) (m) at times t."""
        return self.growth_rate * np.maximum(np.asarray(t, dtype=float) - self.times[0], 0.0)

    def centre(self, t: np.ndarray) -> np.ndarray:
        """Centroid (len(t), 3): linear between samples, held at the first/last sample outside them."""
        t = np.asarray(t, dtype=float)
        return np.stack([np.interp(t, self.times, self.positions[:, k]) for k in range(3)], axis=-1)

    def segment_index(self, t: np.ndarray) -> np.ndarray:
        """Index of the sample segment [t_s, t_s+1) holding each time (clamped to valid segments)."""
        count = max(len(self.times) - 1, 1)
        return np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, count - 1)


def make_obstacle(obstacle_id: str, width: float, height: float, depth: float,
                  times: ArrayLike, positions: ArrayLike,
                  growth_rate: float = 0.0, roll: float = 0.0,
                  extents: ArrayLike | None = None) -> ObstaclePrediction:
    """Validate an obstacle prediction. Raises InputError naming the obstacle and the problem.

    extents: optional (S, 3) full depth, width, height per sample (a predictor whose uncertainty
    changes per step); without it every sample has width/height/depth.
    """
    name = str(obstacle_id)
    for label, value in (("width", width), ("height", height), ("depth", depth)):
        if not np.isfinite(value) or value <= 0 or value > MAX_LENGTH:
            raise InputError(f"obstacle '{name}': {label} must be a positive length up to {MAX_LENGTH:g} m, "
                             f"got {value}")
    if not np.isfinite(growth_rate) or growth_rate < 0 or growth_rate > MAX_LENGTH:
        raise InputError(f"obstacle '{name}': growth_rate must be finite, >= 0 and at most {MAX_LENGTH:g} m/s, got "
                         f"{growth_rate}")
    if not np.isfinite(roll):
        raise InputError(f"obstacle '{name}': roll must be finite, got {roll}")
    t = np.asarray(times, dtype=float).reshape(-1)
    if len(t) == 0:
        raise InputError(f"obstacle '{name}' has no samples")
    try:
        p = np.asarray(positions, dtype=float).reshape(len(t), 3)
    except ValueError as exc:
        raise InputError(f"obstacle '{name}': every sample needs a 3-D position ({exc})") from exc
    if not np.all(np.isfinite(t)):
        raise InputError(f"obstacle '{name}': sample time {int(np.argmin(np.isfinite(t)))} is not finite")
    bad = np.where(~np.all(np.isfinite(p), axis=1))[0]
    if len(bad):
        raise InputError(f"obstacle '{name}': sample {int(bad[0])} has a NaN or infinite position")
    bad = np.where(np.abs(p).max(axis=1) > MAX_LENGTH)[0]
    if len(bad):
        raise InputError(f"obstacle '{name}': sample {int(bad[0])} is {np.abs(p[bad[0]]).max():g} m from the origin "
                         f"(the limit is {MAX_LENGTH:g} m)")
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        raise InputError(f"obstacle '{name}': sample times must increase strictly (sample {i + 1}, t={t[i + 1]:g})")
    sizes = np.empty((0, 3))
    if extents is not None:
        try:
            sizes = np.asarray(extents, dtype=float).reshape(len(t), 3)
        except (TypeError, ValueError) as exc:
            raise InputError(f"obstacle '{name}': needs depth, width, height for each of its {len(t)} samples "
                             f"({exc})") from exc
        bad = np.where(~np.all(np.isfinite(sizes) & (sizes > 0) & (sizes <= MAX_LENGTH), axis=1))[0]
        if len(bad):
            raise InputError(f"obstacle '{name}': sample {int(bad[0])} size must be positive lengths up to "
                             f"{MAX_LENGTH:g} m, "
                             f"got {sizes[bad[0]].tolist()}")
    return ObstaclePrediction(name, float(width), float(height), float(depth), t, p, float(growth_rate), float(roll),
                              sizes)


def segment_frames(positions: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """Intrinsic frames (S-1, 3, 3), columns T, N, B, of a polyline (Eq. 5-7, gravity-aligned).

    T: segment direction; a zero-length segment takes the nearest earlier moving segment, then the
    nearest later one, else +x. N = normalize(z x T) (+x when T is vertical). B = T x N. N and B
    are rotated by roll about T (Eq. 8).
    """
    positions = np.asarray(positions, dtype=float)
    d = np.zeros((1, 3)) if len(positions) < 2 else np.diff(positions, axis=0)
    length = np.linalg.norm(d, axis=1)
    moving = length > MOVING_STEP
    count = len(d)
    idx = np.arange(count)
    # nearest earlier moving segment (forward fill), then nearest later one (backward fill)
    earlier = np.maximum.accumulate(np.where(moving, idx, -1))
    later = np.minimum.accumulate(np.where(moving, idx, count)[::-1])[::-1]
    source = np.where(earlier >= 0, earlier, np.where(later < count, later, -1))
    tangent = np.tile(np.array([1.0, 0.0, 0.0]), (count, 1))
    ok = source >= 0
    tangent[ok] = d[source[ok]] / length[source[ok], None]
    z = np.array([0.0, 0.0, 1.0])
    normal = np.cross(z, tangent)
    n_len = np.linalg.norm(normal, axis=1)
    vertical = n_len < 1e-9
    normal[vertical] = np.array([1.0, 0.0, 0.0])
    normal[~vertical] /= n_len[~vertical, None]
    binormal = np.cross(tangent, normal)
    c, s = math.cos(roll), math.sin(roll)  # as the compiled check has them (kernels._segment_frames_into)
    normal_r = c * normal + s * binormal
    binormal_r = -s * normal + c * binormal
    return np.stack([tangent, normal_r, binormal_r], axis=-1)
