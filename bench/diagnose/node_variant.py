"""The watchdog node as `paci_watchdog.ros.node.main()` runs it, with the executor and the kernel warm-up chosen.

usage: python bench/diagnose/node_variant.py {main,events} {background,after-node,first-check} --ros-args ...
For bench/latency.py and bench/startup.py: alternatives measured against each other in the same run.
`main` spins as the tree's `node.main()` does (paci_watchdog.ros.node.spin where there is one, else rclpy.spin:
older trees; rclpy's SingleThreadedExecutor in this one), `events` rclpy.experimental.EventsExecutor.
`background` warms the kernel up from the start, `after-node` once the node is created, and `first-check`
not at all, so the first check loads (or compiles) the kernel itself.
"""

from __future__ import annotations

import os
import sys

import rclpy
from rclpy.experimental import EventsExecutor

from paci_watchdog.check import kernels
from paci_watchdog.ros.node import PaciWatchdogNode, run


def cache_checks() -> None:
    """PACI_BENCH_CACHED_CHECK=1: Watchdog.check answers a snapshot it has seen from a cache (bench/latency.py:
    the node's time without the check; right only while the verdicts cannot change, the plan far ahead)."""
    from paci_watchdog.check.watchdog import Watchdog

    check, seen = Watchdog.check, {}

    def cached(self, obstacles, timing=None):
        obstacles = list(obstacles)
        key = tuple((o.id, o.times.tobytes(), o.positions.tobytes(), o.extents.tobytes()) for o in obstacles)
        if key not in seen:
            seen[key] = check(self, obstacles, timing)
        return seen[key]

    Watchdog.check = cached


def main() -> None:
    kind, warm_up, args = sys.argv[1], sys.argv[2], sys.argv[3:]
    if os.environ.get("PACI_BENCH_CACHED_CHECK") == "1":
        cache_checks()

    def spin(node: PaciWatchdogNode) -> None:
        if warm_up == "after-node":
            kernels.start_warm_up()
        if kind == "main":
            from paci_watchdog.ros import node as module

            getattr(module, "spin", rclpy.spin)(node)
            return
        if kind != "events":
            raise SystemExit(f"node_variant.py: unknown executor {kind!r} (main or events)")
        executor = EventsExecutor()
        executor.add_node(node)
        try:
            # EventsExecutor.spin() of this rclpy (7.1.6 wheel) never runs a callback: it spins at
            # full CPU and ignores SIGTERM. spin_once works, so drive it as rclpy.spin drives the other.
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        finally:
            executor.shutdown()

    run(spin, [sys.argv[0], *args], warm_up=warm_up == "background")


if __name__ == "__main__":
    main()
