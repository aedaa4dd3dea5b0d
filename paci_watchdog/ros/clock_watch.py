"""The node's watch on its ROS clock: a sim clock that leaps ahead or stops must fail safe, not run on.

A clock that leaps forward would make the nominal schedule run through the leap and the predictions look
current (backward jumps the session notices itself, from the stamps it is fed); one that stops would stop
the re-check timer on ROS time with it and leave the last verdict latched, so it is watched on the steady
clock, which it cannot stop.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from rclpy.clock import Clock, ClockType, JumpThreshold, ROSClock, TimeJump
from rclpy.duration import Duration
from rclpy.node import Node

from paci_watchdog.session.session import CLOCK_JUMP_FORWARD_NS, WatchdogSession

WATCH_PERIOD = 1.0  # s of steady time between looks at the ROS clock

Guard = Callable[[str, Callable], Callable]  # the node's _guarded: a callback that fails safe, never escapes


class ClockWatch:
    """Tells the session of forward leaps of the node's clock, and fails safe (internal error "clock") while a
    ROS time source has not advanced for prediction_timeout of wall time; judged again through `evaluate`."""

    def __init__(self, node: Node, session: WatchdogSession, guarded: Guard, evaluate: Callable[[], None]) -> None:
        self._node, self._session, self._evaluate = node, session, evaluate
        self._seen: tuple[int, float] | None = None  # (ROS time, steady time when it last changed)
        self._jump_handler = node.get_clock().create_jump_callback(  # kept: the callback lives as long as it
            JumpThreshold(min_forward=Duration(nanoseconds=CLOCK_JUMP_FORWARD_NS), min_backward=None,
                          on_clock_change=False), post_callback=guarded("clock jump", self.on_jump))
        node.create_timer(WATCH_PERIOD, guarded("clock watch", self.watch),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _now_ns(self) -> int:
        return self._node.get_clock().now().nanoseconds

    def on_jump(self, jump: TimeJump) -> None:
        self._session.clock_jumped_forward(jump.delta.nanoseconds, self._now_ns())
        self._evaluate()

    def watch(self) -> None:
        """Under use_sim_time, a /clock that has not advanced for prediction_timeout of wall time (stopped, or
        never started) fails safe: the timer on ROS time would stop with it and leave the last verdict latched."""
        now, steady = self._now_ns(), time.monotonic()
        if self._seen is None or self._seen[0] != now:
            self._seen = (now, steady)
        stalled = steady - self._seen[1]
        errors, timeout = self._session.internal_errors, self._session.config.prediction_timeout
        clock = self._node.get_clock()
        if isinstance(clock, ROSClock) and clock.ros_time_is_active and stalled > timeout:
            reason = (f"the ROS clock has not advanced for {stalled:.1f} s of wall time (use_sim_time: is /clock "
                      "published?)")
            first = "clock" not in errors
            errors["clock"] = reason
            if first:
                self._node.get_logger().error(reason)
            self._evaluate()
        elif errors.pop("clock", None) is not None:
            self._evaluate()
