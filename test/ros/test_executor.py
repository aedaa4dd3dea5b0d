"""NodeExecutor (what node.main() spins) serves every kind of callback rclpy's executor serves, picks up
entities created and destroyed in callbacks, and ends on shutdown. (The node's own behaviour under it:
test_node.py and test_parameters.py, whose harnesses spin it; the process: test_faults.py.)"""

from __future__ import annotations

import threading
import time

import pytest
import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from std_msgs.msg import Int32

from paci_watchdog.ros.executor import NodeExecutor

from ..ros_harness import DOMAIN_ID


@pytest.fixture
def pair():
    """A node spun by NodeExecutor and a peer in another context spun by rclpy's executor, one thread."""
    contexts = [rclpy.Context(), rclpy.Context()]
    for context in contexts:
        rclpy.init(context=context, domain_id=DOMAIN_ID + 2)
    node = rclpy.create_node("executor_test_node", context=contexts[0])
    peer = rclpy.create_node("executor_test_peer", context=contexts[1])
    ours, theirs = NodeExecutor(context=contexts[0]), SingleThreadedExecutor(context=contexts[1])
    ours.add_node(node)
    theirs.add_node(peer)

    def spin_until(condition, timeout: float = 10.0) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            ours.spin_once(timeout_sec=0.005)
            theirs.spin_once(timeout_sec=0.005)
            if condition():
                return True
        return False

    yield node, peer, ours, spin_until
    for executor in (ours, theirs):
        executor.shutdown()
    node.destroy_node()
    peer.destroy_node()
    for context in contexts:
        rclpy.try_shutdown(context=context)


def test_subscriptions_timers_and_entities_made_in_callbacks(pair):
    node, peer, _, spin_until = pair
    got: list[int] = []
    ticks: list[str] = []
    node.create_subscription(Int32, "numbers", lambda m: got.append(m.data), 10)
    pub = peer.create_publisher(Int32, "numbers", 10)
    assert spin_until(lambda: pub.get_subscription_count() > 0)

    def first() -> None:  # replaces itself with another timer (as the node does on a check_rate change)
        ticks.append("first")
        node.destroy_timer(timer)
        node.create_timer(0.01, lambda: ticks.append("second"))

    timer = node.create_timer(0.01, first)
    for i in range(5):
        pub.publish(Int32(data=i))
    assert spin_until(lambda: len(got) == 5 and ticks.count("second") >= 3)
    assert got == list(range(5)) and ticks.count("first") == 1


def test_parameter_services_are_served(pair):
    node, peer, _, spin_until = pair
    node.declare_parameter("gain", 1.0)
    client = peer.create_client(SetParameters, "/executor_test_node/set_parameters")
    assert spin_until(client.service_is_ready)
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=2.5)
    future = client.call_async(SetParameters.Request(parameters=[ParameterMsg(name="gain", value=value)]))
    assert spin_until(future.done)
    assert future.result().results[0].successful and node.get_parameter("gain").value == 2.5


def test_qos_events_reach_their_callbacks(pair):
    node, peer, _, spin_until = pair
    events: list[object] = []
    node.create_subscription(Int32, "strict", lambda m: None, QoSProfile(depth=1,
                             reliability=ReliabilityPolicy.RELIABLE),
                             event_callbacks=SubscriptionEventCallbacks(incompatible_qos=events.append))
    peer.create_publisher(Int32, "strict", QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    assert spin_until(lambda: bool(events))


def test_coroutine_callbacks_run_to_completion_across_spins(pair):
    node, _, _, spin_until = pair
    gate, done = Future(), []

    async def waits() -> None:
        done.append(await gate)

    timer = node.create_timer(0.01, lambda: (timer.cancel(), waits())[1])
    assert not spin_until(lambda: bool(done), 0.2)  # started, waiting on the gate
    node.create_timer(0.01, lambda: gate.done() or gate.set_result("opened"))
    assert spin_until(lambda: bool(done)) and done == ["opened"]


def test_callback_exceptions_propagate_like_rclpys(pair):
    node, _, ours, _ = pair

    def fails() -> None:
        raise RuntimeError("boom")

    node.create_timer(0.001, fails)
    with pytest.raises(RuntimeError, match="boom"):
        for _ in range(100):
            ours.spin_once(timeout_sec=0.01)


def test_spin_ends_on_executor_shutdown_and_on_context_shutdown():
    for how in ("executor", "context"):
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=DOMAIN_ID + 2)
        node = rclpy.create_node("executor_shutdown_node", context=context)
        node.create_timer(0.5, lambda: None)
        executor = NodeExecutor(context=context)
        executor.add_node(node)
        ended: list[str] = []

        def run(executor=executor, ended=ended) -> None:
            try:
                executor.spin()
                ended.append("returned")
            except ExternalShutdownException:
                ended.append("external")

        thread = threading.Thread(target=run)
        thread.start()
        time.sleep(0.2)
        if how == "executor":
            executor.shutdown()
        else:
            rclpy.shutdown(context=context)
        thread.join(5.0)
        assert not thread.is_alive(), how
        assert ended == (["returned"] if how == "executor" else ["external"]), how  # as rclpy's executor
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
