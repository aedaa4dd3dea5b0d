"""The newest obstacle predictions: one MarkerArray snapshot and the newest path of each path topic."""

from __future__ import annotations

import numpy as np

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.obstacles import ObstaclePrediction, make_obstacle
from paci_watchdog.core.settings import SessionConfig
from paci_watchdog.session import freshness
from paci_watchdog.session.records import PathSamples, Undecodable
from paci_watchdog.session.snapshot import ObstacleSnapshot
from paci_watchdog.session.state import PathPrediction


class Predictions:
    """Snapshot and paths as received, checked for age and lead at every judgement, and anchored on the
    plan's clock once per change (timer re-checks reuse the anchoring)."""

    def __init__(self) -> None:
        self.snapshot: ObstacleSnapshot | None = None
        self.received_ns: int | None = None  # when the snapshot arrived
        self.error: str | None = None  # why the newest snapshot cannot be used
        self.paths: dict[str, PathPrediction] = {}
        self.ignored_marker_types: set[int] = set()
        self.snapshots_received = 0
        self.paths_received = 0
        self._version = 0  # bumped whenever snapshot or paths change
        self._anchored: tuple[tuple, list[ObstaclePrediction]] | None = None  # reused by timer re-checks

    def take_snapshot(self, snapshot: ObstacleSnapshot | Undecodable, now_ns: int) -> bool:
        """A MarkerArray snapshot replaces all snapshot predictions; True when it is usable."""
        self._version += 1
        self.snapshots_received += 1
        self.received_ns = now_ns
        if isinstance(snapshot, Undecodable):
            self.snapshot, self.error = None, f"obstacle prediction rejected: {snapshot.reason}"
            return False
        self.ignored_marker_types = snapshot.ignored_types
        self.snapshot, self.error = snapshot, None
        return True

    def take_path(self, path: PathSamples, now_ns: int) -> bool:
        """A path as one obstacle: pose stamps are the times; True when it is usable."""
        self.paths_received += 1
        self._version += 1
        error = None if path.error is None else f"path prediction rejected: {path.error}"
        self.paths[path.topic] = PathPrediction(path.topic, now_ns, path.size, path.stamps_ns, path.positions, error)
        return error is None

    def drop(self, reason: str, only_seen: bool) -> None:
        """Predictions that can no longer be used (another planning frame, another timeline) fail safe with
        `reason`: the snapshot until /obstacles sends again (only_seen: only if one was received or refused),
        each path per topic until that topic publishes again (forgetting them would make their obstacles
        vanish)."""
        if not only_seen or self.snapshot is not None or self.error is not None:
            self.error = reason
        self.snapshot, self.received_ns = None, None
        for topic, path in self.paths.items():
            self.paths[topic] = PathPrediction(topic, path.received_ns, path.size, np.empty(0, dtype=np.int64),
                                               np.empty((0, 3)), f"path '{topic}': {reason}")
        self._version += 1

    def on_plan_clock(self, plan_start_ns: int, now_ns: int, cfg: SessionConfig,
                      clock_error: str | None = None) -> list[ObstaclePrediction]:
        """The newest predictions anchored on the plan's clock; InputError when they cannot be trusted (or the
        clock jumped since they arrived: clock_error)."""
        if self.error:
            raise InputError(self.error)
        if clock_error:
            raise InputError(clock_error)
        if cfg.require_predictions:
            if self.snapshots_received == 0 and self.paths_received == 0:
                raise InputError("no predictions yet")
            silent = [t for t in cfg.path_topic_names if t not in self.paths]
            if silent:  # a configured source that never spoke: its person would be missing, not absent
                raise InputError(f"no predictions yet on the path topics {silent}")
        if self.snapshot is not None:
            freshness.check_snapshot(self.snapshot, self.received_ns, now_ns, cfg)
        for path in self.paths.values():
            freshness.check_path(path, now_ns, cfg)
        key = (self._version, plan_start_ns, cfg.growth_rate)
        if self._anchored is not None and self._anchored[0] == key:
            return self._anchored[1]  # the same inputs as the last check: only the time moved on
        obstacles: list[ObstaclePrediction] = []
        if self.snapshot is not None:
            obstacles = self.snapshot.anchored(plan_start_ns, cfg.growth_rate)
        for path in self.paths.values():
            if len(path.stamps_ns):  # an empty path: nobody on that topic
                width, height, depth = path.size
                obstacles.append(make_obstacle(path.topic, width, height, depth,
                                               (path.stamps_ns - plan_start_ns) * 1e-9, path.positions,
                                               cfg.growth_rate, 0.0))
        self._anchored = (key, obstacles)
        return obstacles
