"""Real processes over DDS on loopback: the installed `paci_watchdog` executable and this test's peer."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Int32MultiArray
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.ros import node as wd
from paci_watchdog.ros.build import obstacles_to_markers, plan_to_msg
from paci_watchdog.session.records import stamp_text
from paci_watchdog.tools.scenario import load_scenario

from ..conftest import SCENARIOS
from ..ros_harness import DOMAIN_ID


def _executable() -> str:
    local = Path(sys.executable).with_name("paci_watchdog")
    found = str(local) if local.exists() else shutil.which("paci_watchdog")
    if not found:
        pytest.fail("the paci_watchdog executable is not installed (pip install . puts it beside python)")
    return found


@pytest.mark.parametrize("name", ["s101_0002_ur5_time_shift", "s101_0000_ur5_normal"])
def test_installed_node_over_dds_gives_the_offline_check_verdict(name):
    domain = DOMAIN_ID + 1
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.Popen([_executable(), "--ros-args", "-p", "publish_markers:=false", "-p",
                             "prediction_timeout:=30.0"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    peer = rclpy.create_node("paci_process_peer", context=context)
    try:
        scenario = load_scenario(str(SCENARIOS / f"{name}.yaml"))
        dog = Watchdog(scenario.robot)
        dog.set_plan(scenario.plan)
        expected = dog.check(scenario.obstacles).at_risk_segments
        received: list[list[int]] = []
        plan_pub = peer.create_publisher(JointTrajectory, "plan", wd.PLAN_QOS)
        obstacles_pub = peer.create_publisher(MarkerArray, "obstacles", wd.OBSTACLES_QOS)
        peer.create_subscription(Int32MultiArray, "paci_watchdog/at_risk_segments",
                                 lambda m: received.append(list(m.data)), wd.LATCHED_VERDICT_QOS)
        judged: list[dict] = []
        peer.create_subscription(DiagnosticArray, "/diagnostics",
                                 lambda m: judged.append({kv.key: kv.value for kv in m.status[0].values}),
                                 wd.STREAM_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(peer)

        def spin_until(condition, timeout):
            end = time.monotonic() + timeout
            while time.monotonic() < end and proc.poll() is None:
                executor.spin_once(timeout_sec=0.02)
                if condition():
                    return True
            return False

        assert spin_until(lambda: plan_pub.get_subscription_count() > 0 and received, 60.0), "node not discovered"
        start = peer.get_clock().now().nanoseconds + int(20e9)
        plan = scenario.plan
        plan_pub.publish(plan_to_msg(plan, start))
        markers = obstacles_to_markers(scenario.obstacles, start)

        stamp = stamp_text(start)

        def settled():
            obstacles_pub.publish(markers)  # best effort: repeat until the verdict arrives
            # the verdict on this plan with these obstacles (diagnostics and segments come from one callback)
            return bool(judged) and judged[-1].get("plan stamp") == stamp and \
                judged[-1].get("obstacles") == str(len(scenario.obstacles))

        assert spin_until(settled, 30.0), f"no verdict on the plan; last diagnostics {judged[-1:]}"
        executor.spin_once(timeout_sec=0.1)
        assert received[-1] == expected
        assert judged[-1]["at-risk segments"] == (",".join(map(str, expected)) or "none")
    finally:
        peer.destroy_node()
        rclpy.try_shutdown(context=context)
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
    assert proc.returncode == 0, out
    assert "Traceback" not in out


def test_params_file_applies_in_a_namespace_and_topics_follow_it(tmp_path):
    import yaml

    domain = DOMAIN_ID + 5
    config = yaml.safe_load((Path(__file__).resolve().parents[2] / "config" / "paci_watchdog.yaml").read_text())
    assert list(config) == ["/**/paci_watchdog"]
    config["/**/paci_watchdog"]["ros__parameters"]["method"] = "paper"
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(config))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.Popen([_executable(), "--ros-args", "-r", "__ns:=/cell1", "--params-file", str(params)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    peer = rclpy.create_node("paci_ns_peer", context=context)
    try:
        seen: list[dict] = []
        segments: list[list[int]] = []
        peer.create_subscription(DiagnosticArray, "/diagnostics",
                                 lambda m: seen.append({kv.key: kv.value for kv in m.status[0].values}), wd.STREAM_QOS)
        peer.create_subscription(Int32MultiArray, "/cell1/paci_watchdog/at_risk_segments",
                                 lambda m: segments.append(list(m.data)), wd.LATCHED_VERDICT_QOS)
        plan_pub = peer.create_publisher(JointTrajectory, "/cell1/plan", wd.PLAN_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(peer)
        end = time.monotonic() + 60
        while time.monotonic() < end and not (seen and segments and plan_pub.get_subscription_count()):
            executor.spin_once(timeout_sec=0.05)
        assert seen and segments, "nothing from the namespaced node"
        assert seen[-1]["method"] == "paper"  # the file's value, under the wildcard key, in a namespace
    finally:
        peer.destroy_node()
        rclpy.try_shutdown(context=context)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=15)
    assert proc.returncode == 0, out
