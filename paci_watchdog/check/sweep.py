"""The conservative method's sweep: the robot's inflated capsules per time slab, built once per plan.

Why a module of its own: `conservative` builds it and `kernels` packs it for the compiled check; with the
type here neither imports the other for it (kernels stays a leaf on arrays).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from paci_watchdog.core.settings import WatchdogSettings


@dataclass
class ConservativeSweep:
    """Cached per plan: slab times (plan clock) and the inflated capsules valid over each slab."""

    slab_start: np.ndarray  # (K,)
    slab_end: np.ndarray  # (K,)
    slab_segment: np.ndarray  # (K,) plan segment of each slab (APPROACH = -1 included)
    a: np.ndarray  # (K, C, 3)
    b: np.ndarray  # (K, C, 3)
    radius: np.ndarray  # (K, C) inflated radius
    sphere_centre: np.ndarray  # (K, C, 3) bounding sphere of each capsule
    sphere_radius: np.ndarray  # (K, C)
    motion_bound: np.ndarray  # (K,) largest interpolation bound in the slab (m)
    half_axis: np.ndarray  # (K, C, 3) (b - a) / 2
    robot_centre: np.ndarray  # (K, 3) one sphere around the whole robot per slab: a first, cheap cut
    robot_radius: np.ndarray  # (K,)
    boundaries: np.ndarray  # (K+1,)
    settings: WatchdogSettings
    # blocks of BLOCK consecutive slabs: one sphere and one time span each, the first cut of a check
    block_first: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=int))  # (B,) first slab
    block_count: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=int))  # (B,)
    block_centre: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))  # (B, 3)
    block_radius: np.ndarray = field(default_factory=lambda: np.empty(0))  # (B,)
    block_start: np.ndarray = field(default_factory=lambda: np.empty(0))  # (B,)
    block_end: np.ndarray = field(default_factory=lambda: np.empty(0))  # (B,)
    # (K, 8, C) per slab: sphere centre x, y, z, sphere radius, half axis x, y, z, radius: the capsules with
    # capsules innermost, so that the compiled broad phase runs over them in SIMD (None: made on first check)
    capsule_table: np.ndarray | None = field(default=None, repr=False, compare=False)
    kernel_inputs: tuple | None = field(default=None, repr=False, compare=False)  # the compiled check's view

    @property
    def resolution(self) -> int:
        """Number of poses the sweep was built from (slab boundaries)."""
        return len(self.boundaries)

    @property
    def window_start(self) -> float:
        return float(self.boundaries[0])

    @property
    def nbytes(self) -> int:
        return sum(getattr(self, n).nbytes for n in ("a", "b", "radius", "sphere_centre", "sphere_radius",
                                                        "slab_start", "slab_end", "motion_bound", "boundaries",
                                                        "robot_centre", "robot_radius", "half_axis", "slab_segment",
                                                        "block_centre", "block_radius", "block_start", "block_end")
                   ) + (self.capsule_table.nbytes if self.capsule_table is not None else 0)


CAPSULE_TABLE_ROWS = 8  # ConservativeSweep.capsule_table: sphere centre (3), sphere radius, half axis (3), radius


def capsule_table(sphere_centre: np.ndarray, sphere_radius: np.ndarray, half_axis: np.ndarray,
                  radius: np.ndarray) -> np.ndarray:
    """ConservativeSweep.capsule_table from its (K, C, ...) fields."""
    table = np.empty((len(radius), CAPSULE_TABLE_ROWS, radius.shape[1]))
    table[:, 0:3], table[:, 3] = sphere_centre.transpose(0, 2, 1), sphere_radius
    table[:, 4:7], table[:, 7] = half_axis.transpose(0, 2, 1), radius
    return table
