"""In-process ROS harness: the node and a peer in their own Context, spun for bounded times."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import Float64, Int32MultiArray, String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from paci_watchdog.ros import node as wd

from .conftest import domain_base

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# the first of ten ROS domains this test process may use (DOMAIN_ID + 0..9): test/conftest.py gives each
# pytest-xdist worker a block of its own
DOMAIN_ID = int(os.environ.get("PACI_TEST_DOMAIN_ID") or domain_base())  # set by conftest under pytest


class Harness:
    """The watchdog node plus a peer node publishing inputs and recording outputs."""

    def __init__(self, **parameters: Any) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        # the tests publish predictions on the plan's clock, for plans starting up to a minute ahead (the default
        # max_prediction_lead, 2 s, is for a live predictor whose first step is the present)
        parameters = {"max_prediction_lead": 60.0, **parameters}
        overrides = [Parameter(k, value=v) for k, v in parameters.items()]
        self.node = wd.PaciWatchdogNode(context=self.context, parameter_overrides=overrides)
        self.peer = rclpy.create_node("paci_test_peer", context=self.context)
        self.plan_pub = self.peer.create_publisher(JointTrajectory, "plan", wd.PLAN_QOS)
        self.obstacles_pub = self.peer.create_publisher(MarkerArray, "obstacles", wd.OBSTACLES_QOS)
        self.description_pub = self.peer.create_publisher(String, "robot_description", wd.ROBOT_DESCRIPTION_QOS)
        self.at_risk: list[list[int]] = []
        self.ttc: list[float] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.peer.create_subscription(Int32MultiArray, "paci_watchdog/at_risk_segments",
                                      lambda m: self.at_risk.append(list(m.data)), wd.LATCHED_VERDICT_QOS)
        self.peer.create_subscription(Float64, "paci_watchdog/time_to_collision", lambda m: self.ttc.append(m.data),
                                      wd.STREAM_QOS)
        self.peer.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, wd.STREAM_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)  # what node.main() spins
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)

    def now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, condition: Callable[[], bool], timeout: float = 10.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)
            if condition():
                return True
        return False

    def wait_connected(self, timeout: float = 10.0) -> None:
        ok = self.spin_until(lambda: self.plan_pub.get_subscription_count() > 0
                             and self.obstacles_pub.get_subscription_count() > 0, timeout)
        assert ok, "the node's subscriptions were not discovered"

    def last_status(self):
        return self.diagnostics[-1].status[0] if self.diagnostics else None

    def judgement(self):
        return self.node.last_judgement

    def settle(self, predicate: Callable[[Any], bool], timeout: float = 10.0):
        """Spin until the node's latest judgement satisfies predicate; return it."""
        ok = self.spin_until(lambda: self.judgement() is not None and predicate(self.judgement()), timeout)
        assert ok, f"judgement never matched; last: {self.judgement()}"
        return self.judgement()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()
        rclpy.try_shutdown(context=self.context)


def offline(path):
    """A scenario and the offline check's verdict on it (the default method)."""
    from paci_watchdog.check.watchdog import Watchdog
    from paci_watchdog.tools.scenario import load_scenario

    scenario = load_scenario(str(path))
    dog = Watchdog(scenario.robot)
    dog.set_plan(scenario.plan)
    return scenario, dog.check(scenario.obstacles)


def scenario_inputs(scenario, start_ns: int):
    """The plan and obstacle messages of a scenario whose plan starts at start_ns."""
    from paci_watchdog.ros.build import obstacles_to_markers, plan_to_msg

    return plan_to_msg(scenario.plan, start_ns), obstacles_to_markers(scenario.obstacles, start_ns)
