"""Soak the running node: obstacle snapshots at --rate (1 kHz) and plans at --plan-rate (10 Hz) for a fixed time.

usage: .venv/bin/python -m bench.soak [--seconds 60] [--rate 1000] [--plan-rate 10] [--baseline DIR]
                                      [--out soak]   (writes bench/results/soak.json)
The soak starts once the node's diagnostics say its check is compiled (steady state: while the kernel
loads, the node judges with numpy, and a run that started then lost twice the snapshots), or that its
kernel is unavailable; after STEADY_WAIT_S without either it starts with a warning, and a tree whose
diagnostics have no "check" (--baseline/--tree older than that key) is not waited for. --rate, --plan-rate
and --seconds must be > 0.
Prints the verdict latency (the person is moved in and out of the arm's way every 50 ms inside the
stream; latency = first publish of the new state -> changed ~/at_risk_segments), dropped plans
(sent vs the node's own count), predictions processed vs sent (the node keeps only the newest),
the snapshots sent back to back (the sender woke late and caught up: the newest of such a burst
supersedes the others), and the node's RSS over time. Snapshots are sent on a fixed schedule
(catching up after a late one) as their serialized bytes: serializing the message objects took
0.8 ms each in this process, which held the stream below 800/s.
--baseline DIR / --tree NAME=DIR: the same soak, in turns, with the node run from another source
tree (PYTHONPATH=DIR, as bench/latency.py --baseline); --runs: turns of each; --cached-check: each
also with Watchdog.check cached (the node without the check).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import serialize_message
from std_msgs.msg import Int32MultiArray
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from bench.common import REPO, running_node, write
from bench.latency import node_variant
from bench.timing import person, smooth_plan
from paci_watchdog.ros import node as wd
from paci_watchdog.ros.build import obstacles_to_markers, plan_to_msg, to_stamp
from paci_watchdog.tools.scenario import cached_robot

BACK_TO_BACK_S = 0.0002  # a send this soon after the one before is a catch-up burst, not the schedule
STEADY_WAIT_S = 120.0  # for the kernel to load: a cold compilation took 11-32 s on this machine


def rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=1000.0, help="obstacle snapshots per second")
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--plan-rate", type=float, default=10.0, help="plans re-sent per second")
    ap.add_argument("--out", default="soak", help="results file name in bench/results (without .json)")
    ap.add_argument("--baseline", type=Path, help="a source tree to soak as well, in turns")
    ap.add_argument("--tree", action="append", default=[], metavar="NAME=DIR", help="another source tree, likewise")
    ap.add_argument("--cached-check", action="store_true",
                    help="also each variant with Watchdog.check cached (bench/latency.py): the node without the check")
    args = ap.parse_args()
    for option, value in (("--rate", args.rate), ("--plan-rate", args.plan_rate), ("--seconds", args.seconds)):
        if not value > 0:  # a rate of 0 divides by zero mid-soak, a negative one re-sends every iteration
            ap.error(f"{option} must be > 0 (got {value})")
    trees = {"node": (REPO, {})}
    for name, root in (t.split("=", 1) for t in ([f"baseline={args.baseline}"] if args.baseline else []) + args.tree):
        trees[name] = (Path(root).resolve(), {"PYTHONPATH": str(Path(root).resolve())})
    variants = {}
    for name, (root, env) in trees.items():
        variants[name] = (root, env)
        if args.cached_check:
            variants[f"{name}, cached check"] = (root, {**env, "PACI_BENCH_CACHED_CHECK": "1"})
    results: dict[str, list[dict]] = {name: [] for name in variants}
    for _ in range(args.runs):
        for name, (root, env) in variants.items():
            # as node.main() spins (the tree's own node_variant.py and, by PYTHONPATH, its own paci_watchdog)
            command = [sys.executable, str(node_variant(root)), "main", "background"]
            print(f"== {name}", flush=True)
            with running_node("paci_soak", command=command, env=env) as (proc, peer):
                results[name].append(_run(args, proc, peer))
    write(args.out, {"command": " ".join(sys.argv[1:]), **results["node"][-1],
                   "runs": {name: [{**{k: v for k, v in r.items() if k != "rss_kib"},  # every run's RSS in brief
                                    "rss_kib_start_max_end": [r["rss_kib"][0][1], max(k for _, k in r["rss_kib"]),
                                                              r["rss_kib"][-1][1]]} for r in rs]
                            for name, rs in results.items()}})


def _run(args, proc, peer) -> dict:
    verdicts: list[tuple[float, bool]] = []
    status: list[tuple[float, dict]] = []  # (received at, time.monotonic(); the key-values)
    plan_pub = peer.create_publisher(JointTrajectory, "plan", wd.PLAN_QOS)
    obstacles_pub = peer.create_publisher(MarkerArray, "obstacles", wd.OBSTACLES_QOS)
    peer.create_subscription(Int32MultiArray, "paci_watchdog/at_risk_segments",
                             lambda m: verdicts.append((time.perf_counter(), bool(m.data))), wd.LATCHED_VERDICT_QOS)
    from diagnostic_msgs.msg import DiagnosticArray

    peer.create_subscription(DiagnosticArray, "/diagnostics",
                             lambda m: status.append((time.monotonic(),
                                                      {kv.key: kv.value for kv in m.status[0].values})),
                             wd.STREAM_QOS)
    executor = SingleThreadedExecutor(context=peer.context)
    executor.add_node(peer)
    deadline = time.monotonic() + 30
    while (plan_pub.get_subscription_count() == 0 or not verdicts) and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    # steady state: the node's kernel loaded (until then it judges with numpy, at a third of the rate), with a
    # deadline of its own. "compiled (a call it could not take went to numpy: ...)" is loaded too; a tree whose
    # diagnostics have no "check" (older than this key) or whose kernel is unavailable is not waited for.
    steady_deadline = time.monotonic() + STEADY_WAIT_S
    while not (status and _settled(status[-1][1].get("check"))) and time.monotonic() < steady_deadline:
        executor.spin_once(timeout_sec=0.05)
    check_at_start = status[-1][1].get("check", "?") if status else "?"
    if not check_at_start.startswith("compiled"):
        said = ("no diagnostics" if not status else "no check in its diagnostics (an older tree)"
                if check_at_start == "?" else f"its check {check_at_start!r}")
        print(f"warning: the soak starts with {said}, not known to be the compiled steady state", flush=True)
    robot = cached_robot("ur5", None, ())
    plan = smooth_plan(robot)
    start = peer.get_clock().now().nanoseconds + int(50e9)
    plan_msg = plan_to_msg(plan, start)
    near = serialize_message(obstacles_to_markers([person(0.3)], start))
    far = serialize_message(obstacles_to_markers([person(3.0)], start))
    plans_sent = obstacles_sent = back_to_back = 0
    last_send = -1.0
    latencies, rss = [], [(0.0, rss_kib(proc.pid))]
    state, toggled_at, waiting = False, None, False
    t0 = time.monotonic()
    next_plan = next_toggle = next_rss = next_send = t0
    period = 1.0 / args.rate
    back_to_back_s = min(BACK_TO_BACK_S, period / 2)  # above 2500/s, half the period: on schedule is not a burst
    while (now := time.monotonic()) - t0 < args.seconds:
        if now < next_send:
            time.sleep(min(next_send - now, 0.0005))
            continue
        next_send += period
        if now >= next_plan:
            plan_msg.header.stamp = to_stamp(start)  # the same plan start: re-sent plans stay judged
            plan_pub.publish(plan_msg)
            plans_sent += 1
            next_plan += 1.0 / args.plan_rate
        if now >= next_toggle:
            state, toggled_at, waiting = not state, time.perf_counter(), True
            next_toggle += 0.05
        obstacles_pub.publish(near if state else far)
        obstacles_sent += 1
        sent_at = time.monotonic()
        back_to_back += sent_at - last_send < back_to_back_s  # caught up after a late wake: may be superseded
        last_send = sent_at
        executor.spin_once(timeout_sec=0.0)
        if waiting and verdicts and verdicts[-1][1] == state and verdicts[-1][0] >= toggled_at:
            latencies.append((verdicts[-1][0] - toggled_at) * 1e3)
            waiting = False
        if now >= next_rss:
            rss.append((now - t0, rss_kib(proc.pid)))
            next_rss += 1.0
    end = time.monotonic() + 10
    while time.monotonic() < end and not (status and status[-1][1].get("plans received") == str(plans_sent)):
        executor.spin_once(timeout_sec=0.05)
    checks = sorted({values.get("check", "?") for at, values in status if at >= t0})
    last = status[-1][1] if status else {}
    received = int(last.get("plans received", 0))
    processed = int(last.get("predictions received", 0))
    a = np.array(latencies)
    result = {"seconds": args.seconds, "plans_sent": plans_sent, "plans_judged": received,
              "dropped_plans": plans_sent - received, "obstacle_messages_sent": obstacles_sent,
              "obstacle_messages_processed": processed, "sent_back_to_back": back_to_back,
              "check_at_start": check_at_start, "checks": checks,
              "toggles_measured": len(a),
              "latency_p50_ms": float(np.percentile(a, 50)), "latency_p99_ms": float(np.percentile(a, 99)),
              "latency_max_ms": float(a.max()), "rss_kib": rss}
    print(f"soak {args.seconds:.0f} s: {obstacles_sent / args.seconds:.0f} obstacle msg/s sent, "
          f"{processed / args.seconds:.0f}/s processed (newest kept); plans {plans_sent} sent, {received} "
          f"judged, {plans_sent - received} dropped; the node's check: {', '.join(checks)}")
    print(f"snapshots sent back to back (< {back_to_back_s * 1e3:.2f} ms after the one before: the sender woke late "
          f"and caught up; the node keeps the newest): {back_to_back} of {obstacles_sent}, "
          f"not processed: {obstacles_sent - processed}")
    print(f"verdict latency after a change: p50 {result['latency_p50_ms']:.1f} ms, p99 "
          f"{result['latency_p99_ms']:.1f} ms, max {result['latency_max_ms']:.1f} ms ({len(a)} changes)")
    print(f"node RSS: start {rss[0][1] / 1024:.1f} MiB, end {rss[-1][1] / 1024:.1f} MiB, "
          f"max {max(r for _, r in rss) / 1024:.1f} MiB")
    return result


def _settled(check: str | None) -> bool:
    """Whether the node's check, as its diagnostics say, will not change by waiting: compiled (also after a call
    went to numpy), unavailable, or not reported at all (a source tree older than the "check" key)."""
    return check is None or check.startswith("compiled") or "unavailable" in check


if __name__ == "__main__":
    main()
