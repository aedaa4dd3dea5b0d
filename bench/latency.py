"""End-to-end latency of the running node: obstacle message published -> at_risk_segments received.

usage: .venv/bin/python bench/latency.py [--seconds 20] [--rate 100]   (writes bench/results/latency.json)
Starts the installed `paci_watchdog` executable, sends a UR5 100-waypoint plan over 5 s, then obstacle
snapshots at --rate Hz that alternate between a person in the arm's way and one far off, so every
message changes the verdict; the time until the changed verdict arrives is the latency.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from common import running_node, write
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Int32MultiArray
from timing import person, smooth_plan
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from paci_watchdog import conversions as conv
from paci_watchdog import node as wd
from paci_watchdog.scenario import cached_robot


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--rate", type=float, default=100.0)
    args = ap.parse_args()
    with running_node("paci_latency_probe", "check_rate:=1.0") as (proc, peer):
        _run(args, proc, peer)


def _run(args, proc, peer) -> None:
    latest: list[tuple[float, list[int]]] = []
    plan_pub = peer.create_publisher(JointTrajectory, "plan", wd.PLAN_QOS)
    obstacles_pub = peer.create_publisher(MarkerArray, "obstacles", wd.OBSTACLES_QOS)
    peer.create_subscription(Int32MultiArray, "paci_watchdog/at_risk_segments",
                             lambda m: latest.append((time.perf_counter(), list(m.data))), wd.LATCHED_VERDICT_QOS)
    executor = SingleThreadedExecutor(context=peer.context)
    executor.add_node(peer)
    deadline = time.monotonic() + 30
    while (plan_pub.get_subscription_count() == 0 or not latest) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    robot = cached_robot("ur5", None, ())
    plan = smooth_plan(robot)
    start = peer.get_clock().now().nanoseconds + int(40e9)  # ahead: nothing executes meanwhile
    plan_pub.publish(conv.plan_to_msg(plan, start))
    near = conv.obstacles_to_markers([person(0.3)], start)
    far = conv.obstacles_to_markers([person(3.0)], start)
    for _ in range(50):
        executor.spin_once(timeout_sec=0.02)
    latencies, lost = [], 0
    period = 1.0 / args.rate
    end = time.monotonic() + args.seconds
    state = False
    while time.monotonic() < end:
        tick = time.perf_counter()
        state = not state
        latest.clear()
        obstacles_pub.publish(near if state else far)
        sent = time.perf_counter()
        got = None
        while time.perf_counter() - sent < 0.05 and got is None:
            executor.spin_once(timeout_sec=0.001)
            for stamp, data in latest:
                if bool(data) == state:
                    got = stamp
                    break
        if got is None:
            lost += 1
        else:
            latencies.append((got - sent) * 1e3)
        time.sleep(max(0.0, period - (time.perf_counter() - tick)))
    a = np.array(latencies)
    result = {"rate_hz": args.rate, "messages": len(a) + lost, "no_verdict_within_50ms": lost,
              "p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)),
              "max_ms": float(a.max())}
    print(f"obstacle message -> at_risk_segments, UR5 100-waypoint plan, {args.rate:.0f} Hz, "
          f"{result['messages']} messages: p50 {result['p50_ms']:.2f} ms, p99 {result['p99_ms']:.2f} ms, "
          f"max {result['max_ms']:.2f} ms, {lost} without a verdict within 50 ms (best effort)")
    write("latency", result)


if __name__ == "__main__":
    main()
