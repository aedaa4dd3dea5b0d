"""Soak the running node: obstacle snapshots at up to 1 kHz and plans at 10 Hz for a fixed time.

usage: .venv/bin/python bench/soak.py [--seconds 60]   (writes bench/results/soak.json)
Prints the verdict latency (the person is moved in and out of the arm's way every 50 ms inside the
1 kHz stream; latency = first publish of the new state -> changed ~/at_risk_segments), dropped
plans (sent vs the node's own count), predictions processed vs sent (the node keeps only the
newest), and the node's RSS over time.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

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


def rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    with running_node("paci_soak") as (proc, peer):
        _run(args, proc, peer)


def _run(args, proc, peer) -> None:
    verdicts: list[tuple[float, bool]] = []
    status: list[dict] = []
    plan_pub = peer.create_publisher(JointTrajectory, "plan", wd.PLAN_QOS)
    obstacles_pub = peer.create_publisher(MarkerArray, "obstacles", wd.OBSTACLES_QOS)
    peer.create_subscription(Int32MultiArray, "paci_watchdog/at_risk_segments",
                             lambda m: verdicts.append((time.perf_counter(), bool(m.data))), wd.LATCHED_VERDICT_QOS)
    from diagnostic_msgs.msg import DiagnosticArray

    peer.create_subscription(DiagnosticArray, "/diagnostics",
                             lambda m: status.append({kv.key: kv.value for kv in m.status[0].values}), wd.STREAM_QOS)
    executor = SingleThreadedExecutor(context=peer.context)
    executor.add_node(peer)
    deadline = time.monotonic() + 30
    while (plan_pub.get_subscription_count() == 0 or not verdicts) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    robot = cached_robot("ur5", None, ())
    plan = smooth_plan(robot)
    start = peer.get_clock().now().nanoseconds + int(50e9)
    plan_msg = conv.plan_to_msg(plan, start)
    near = conv.obstacles_to_markers([person(0.3)], start)
    far = conv.obstacles_to_markers([person(3.0)], start)
    plans_sent = obstacles_sent = 0
    latencies, rss = [], [(0.0, rss_kib(proc.pid))]
    state, toggled_at, waiting = False, None, False
    t0 = time.monotonic()
    next_plan = next_toggle = next_rss = t0
    while (now := time.monotonic()) - t0 < args.seconds:
        if now >= next_plan:
            plan_msg.header.stamp = conv.to_stamp(start)  # the same plan start: re-sent plans stay judged
            plan_pub.publish(plan_msg)
            plans_sent += 1
            next_plan += 0.1
        if now >= next_toggle:
            state, toggled_at, waiting = not state, time.perf_counter(), True
            next_toggle += 0.05
        obstacles_pub.publish(near if state else far)
        obstacles_sent += 1
        executor.spin_once(timeout_sec=0.0)
        if waiting and verdicts and verdicts[-1][1] == state and verdicts[-1][0] >= toggled_at:
            latencies.append((verdicts[-1][0] - toggled_at) * 1e3)
            waiting = False
        if now >= next_rss:
            rss.append((now - t0, rss_kib(proc.pid)))
            next_rss += 1.0
        time.sleep(max(0.0, 0.001 - (time.monotonic() - now)))
    end = time.monotonic() + 10
    while time.monotonic() < end and not (status and status[-1].get("plans received") == str(plans_sent)):
        executor.spin_once(timeout_sec=0.05)
    received = int(status[-1].get("plans received", 0)) if status else 0
    processed = int(status[-1].get("predictions received", 0)) if status else 0
    a = np.array(latencies)
    result = {"seconds": args.seconds, "plans_sent": plans_sent, "plans_judged": received,
              "dropped_plans": plans_sent - received, "obstacle_messages_sent": obstacles_sent,
              "obstacle_messages_processed": processed, "toggles_measured": len(a),
              "latency_p50_ms": float(np.percentile(a, 50)), "latency_p99_ms": float(np.percentile(a, 99)),
              "latency_max_ms": float(a.max()), "rss_kib": rss}
    print(f"soak {args.seconds:.0f} s: {obstacles_sent / args.seconds:.0f} obstacle msg/s sent, "
          f"{processed / args.seconds:.0f}/s processed (newest kept); plans {plans_sent} sent, {received} "
          f"judged, {plans_sent - received} dropped")
    print(f"verdict latency after a change: p50 {result['latency_p50_ms']:.1f} ms, p99 "
          f"{result['latency_p99_ms']:.1f} ms, max {result['latency_max_ms']:.1f} ms ({len(a)} changes)")
    print(f"node RSS: start {rss[0][1] / 1024:.1f} MiB, end {rss[-1][1] / 1024:.1f} MiB, "
          f"max {max(r for _, r in rss) / 1024:.1f} MiB")
    write("soak", result)


if __name__ == "__main__":
    main()
