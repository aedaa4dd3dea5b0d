"""Every tunable of both methods in one frozen dataclass: a sweep always knows what built it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError

METHODS = ("conservative", "paper")


@dataclass(frozen=True)
class WatchdogSettings:
    """Every tunable of both methods, frozen so a sweep always knows what built it."""

    method: str = "conservative"
    # paper method
    resolution: int = 15
    mesh: tuple[int, int] = (8, 8)
    grid: float = 0.02
    time_step: float = 0.05
    arm_width: float = 0.12
    # conservative method
    safety_margin: float = 0.0
    joint_uncertainty: float = 0.0
    interpolation_tolerance: float = 0.02
    max_slab_duration: float = 0.02
    distance_horizon: float = 0.5
    max_slabs: int = 200_000
    refine_iterations: int = 2

    def __post_init__(self) -> None:
        problems = []
        if self.method not in METHODS:
            problems.append(f"method must be one of {METHODS}, got '{self.method}'")
        if int(self.resolution) < 2:
            problems.append(f"resolution must be >= 2, got {self.resolution}")
        if len(self.mesh) != 2 or min(self.mesh) < 2:
            problems.append(f"mesh must be two integers >= 2, got {self.mesh}")
        for name in ("grid", "time_step", "interpolation_tolerance", "max_slab_duration"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                problems.append(f"{name} must be > 0, got {value}")
        for name in ("arm_width", "safety_margin", "joint_uncertainty", "distance_horizon"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                problems.append(f"{name} must be >= 0, got {value}")
        if int(self.max_slabs) < 1:
            problems.append(f"max_slabs must be >= 1, got {self.max_slabs}")
        if problems:
            raise InputError("; ".join(problems))
