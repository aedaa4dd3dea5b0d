"""End-to-end latency of the running node: obstacle message published -> at_risk_segments received.

usage: .venv/bin/python -m bench.latency [--seconds 10] [--rate 100] [--runs 3] [--people 1 10]
                                         [--variants ...] [--baseline DIR] [--tree NAME=DIR] [--param NAME:=VALUE]
                                         [--probe rclpy lean] [--out latency]
                                         (writes bench/results/<out>.json)
Starts the node, sends a UR5 100-waypoint plan over 5 s, then obstacle snapshots at --rate Hz that
alternate between people in the arm's way and people passing by, so every message changes the
verdict; the time until the changed verdict arrives is the latency. The snapshots are published as
their serialized bytes (what rclpy would send for the message objects: serializing 510 markers in
this process took longer than the 10 ms period). Variants, run in turns (so that machine load
spreads over all of them), each --runs times per number of people:
  main            as node.main() runs it (rclpy's SingleThreadedExecutor), compiled kernel
  main, numpy     the same, numpy check (PACI_WATCHDOG_NUMBA=0)
  events          rclpy.experimental.EventsExecutor, compiled kernel
  main, cached check   Watchdog.check answered from a cache after its first
                  call per snapshot content (the plan starts far ahead, so its verdicts stand): the
                  node's time without the check
--baseline DIR adds "baseline" and "baseline, cached check": the node as that tree's node.main() runs it,
from another source tree (e.g. `git archive <rev> | tar -x -C DIR`, with PYTHONPATH=DIR), in turns with
the others; --tree NAME=DIR (repeatable) adds NAME and "NAME, cached check" likewise.
Each tree's own node_variant.py picks the executor (bench/diagnose/ here, bench/ in trees before the layer
packages: this tree's imports paci_watchdog.ros, which an older tree's package has not).
The latency is counted from the probe's publish() returning (the figure as before). On this 2-core
machine the node often wakes, and even answers, before that publish returns (bench/diagnose/latency_trace.py:
the node preempts the probe), so each run also gives it counted from the publish's start
(from_publish_start_*; the snapshot is already serialized, so that adds only the probe's DDS write).
Each run also gives the node process's CPU time (all threads) per message over the measurement: less
noisy than the latencies on a shared machine, and what the node costs its cores.
--probe: how the probe receives ~/at_risk_segments (several: each run in turns, every variant with each):
  rclpy  (the default figure) a subscription deserializing Int32MultiArray, spun by rclpy's
         SingleThreadedExecutor.spin_once(timeout 1 ms); the time is taken in its callback. It includes
         the probe's own executor round (it rebuilds its wait set on every call) and the deserialization.
  lean   a raw subscription, the probe waiting on a wait set holding only it; the time is taken when the
         take returns. Everything the node does and DDS to the probe is in it; the probe's executor is not.
"""

from __future__ import annotations

import argparse
import os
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
from bench.timing import person, smooth_plan
from paci_watchdog.ros import node as wd
from paci_watchdog.ros.build import obstacles_to_markers, plan_to_msg
from paci_watchdog.tools.scenario import cached_robot

VARIANTS = {"main": ("main", {}), "main, numpy": ("main", {"PACI_WATCHDOG_NUMBA": "0"}),
            "events": ("events", {}),
            "main, cached check": ("main", {"PACI_BENCH_CACHED_CHECK": "1"})}
PROBES = ("rclpy", "lean")


def node_variant(root: Path) -> Path:
    """The node_variant.py that runs `root`'s node (bench/diagnose/ from the layer packages on, bench/ before)."""
    here = root / "bench" / "diagnose" / "node_variant.py"
    return here if here.exists() else root / "bench" / "node_variant.py"


def people(count: int, near: bool) -> list:
    """In the way: the first person crosses the arm; passing: everyone 1.2 m and more off its path."""
    first = 0.3 if near else 1.2
    return [person(first + (0.25 * i if near else 0.3 * i), f"p{i}") for i in range(count)]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--people", type=int, nargs="+", default=[1, 10])
    ap.add_argument("--variants", nargs="+", default=["main"], choices=list(VARIANTS))
    ap.add_argument("--baseline", type=Path, help="a source tree to run as the baseline variants, in turns")
    ap.add_argument("--tree", action="append", default=[], metavar="NAME=DIR",
                    help="another source tree to run in turns, as variants NAME and NAME, cached check")
    ap.add_argument("--param", action="append", default=[],
                    help="a node parameter, e.g. publish_markers:=true (the default here is false)")
    ap.add_argument("--probe", nargs="+", default=["rclpy"], choices=PROBES,
                    help="how the probe receives the verdict (see above); several: each, in turns")
    ap.add_argument("--no-cached", action="store_true", help="trees without their cached-check variants")
    ap.add_argument("--out", default="latency", help="results file name in bench/results (without .json)")
    args = ap.parse_args()
    variants = {v: (*VARIANTS[v], {}, REPO) for v in args.variants}
    trees = [f"baseline={args.baseline}"] if args.baseline else []
    for name, root in (t.split("=", 1) for t in trees + args.tree):
        tree = {"PYTHONPATH": str(Path(root).resolve())}
        variants[name] = (*VARIANTS["main"], tree, Path(root).resolve())
        if not args.no_cached:
            variants[f"{name}, cached check"] = (*VARIANTS["main, cached check"], tree, Path(root).resolve())
    cells = [(v, p) for v in variants for p in args.probe]
    label = {cell: cell[0] if len(args.probe) == 1 else f"{cell[0]} [{cell[1]} probe]" for cell in cells}
    runs: dict[tuple[str, str], dict[int, list[dict]]] = {c: {n: [] for n in args.people} for c in cells}
    for _ in range(args.runs):
        for count in args.people:
            for variant, probe in cells:
                executor, env, tree, root = variants[variant]
                command = [sys.executable, str(node_variant(root)), executor, "background"]
                with running_node("paci_latency_probe", "check_rate:=1.0", *args.param, command=command,
                                  env={**env, **tree}) as (proc, peer):
                    result = _run(args, peer, count, probe, proc.pid)
                runs[variant, probe][count].append(result)
                print(f"{label[variant, probe]:<14} {count:>2} people: p50 {result['p50_ms']:.2f} ms, "
                      f"p99 {result['p99_ms']:.2f} ms, max {result['max_ms']:.2f} ms, "
                      f"{result['no_verdict_within_50ms']} of {result['messages']} without a verdict within 50 ms, "
                      f"node CPU {result['node_cpu_ms_per_message']:.3f} ms per message; from the publish's start "
                      f"p50 {result['from_publish_start_p50_ms']:.2f} ms, "
                      f"p99 {result['from_publish_start_p99_ms']:.2f} ms", flush=True)
    rows = []
    for (variant, probe), by_count in runs.items():
        for count, results in by_count.items():
            p50 = [r["p50_ms"] for r in results]
            p99 = [r["p99_ms"] for r in results]
            cpu = [r["node_cpu_ms_per_message"] for r in results if "node_cpu_ms_per_message" in r]
            start50 = [r["from_publish_start_p50_ms"] for r in results]
            start99 = [r["from_publish_start_p99_ms"] for r in results]
            rows.append({"node_cpu_ms_per_message_median": float(np.median(cpu)) if cpu else None,
                         "from_publish_start_p50_ms_median": float(np.median(start50)),
                         "from_publish_start_p99_ms_median": float(np.median(start99)),
                         "variant": variant, "probe": probe, "label": label[variant, probe], "people": count,
                         "runs": results,
                         "p50_ms_range": [min(p50), max(p50)], "p99_ms_range": [min(p99), max(p99)],
                         "p50_ms_median": float(np.median(p50)), "p99_ms_median": float(np.median(p99))})
    print(f"obstacle message -> at_risk_segments, UR5 100-waypoint plan, {args.rate:.0f} Hz, {args.runs} runs of "
          f"{args.seconds:.0f} s per cell (ranges over runs):")
    for r in rows:
        (a, b), (c, d) = r["p50_ms_range"], r["p99_ms_range"]
        print(f"  {r['label']:<14} {r['people']:>2} people: p50 {a:.2f}-{b:.2f} ms, p99 {c:.2f}-{d:.2f} ms "
              f"(medians {r['p50_ms_median']:.2f}, {r['p99_ms_median']:.2f}; from the publish's start "
              f"{r['from_publish_start_p50_ms_median']:.2f}, {r['from_publish_start_p99_ms_median']:.2f}; node CPU "
              f"per message {r['node_cpu_ms_per_message_median']:.3f} ms)")
    write(args.out, {"rate_hz": args.rate, "seconds_per_run": args.seconds, "command": " ".join(sys.argv[1:]),
                      "rows": rows})


def _cpu_seconds(pid: int) -> float:
    """User plus system CPU time of a process so far (all its threads: rclpy, DDS)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _run(args, peer, count: int, probe: str = "rclpy", pid: int | None = None) -> dict:
    latest: list[tuple[float, object]] = []  # (received, data: true when segments are at risk)
    plan_pub = peer.create_publisher(JointTrajectory, "plan", wd.PLAN_QOS)
    obstacles_pub = peer.create_publisher(MarkerArray, "obstacles", wd.OBSTACLES_QOS)
    if probe == "lean":  # the raw CDR: at_risk_cdr's segment count is the uint32 at byte 12
        sub = peer.create_subscription(Int32MultiArray, "paci_watchdog/at_risk_segments",
                                       lambda m: latest.append((time.perf_counter(), m[12:16] != bytes(4))),
                                       wd.LATCHED_VERDICT_QOS, raw=True)
        receive = _lean_receive(peer, sub)
    else:
        peer.create_subscription(Int32MultiArray, "paci_watchdog/at_risk_segments",
                                 lambda m: latest.append((time.perf_counter(), list(m.data))), wd.LATCHED_VERDICT_QOS)
        executor = SingleThreadedExecutor(context=peer.context)
        executor.add_node(peer)
        receive = executor.spin_once
    deadline = time.monotonic() + 30
    while (plan_pub.get_subscription_count() == 0 or not latest) and time.monotonic() < deadline:
        receive(timeout_sec=0.05)
    robot = cached_robot("ur5", None, ())
    plan = smooth_plan(robot)
    start = peer.get_clock().now().nanoseconds + int(40e9)  # ahead: nothing executes meanwhile
    plan_pub.publish(plan_to_msg(plan, start))
    near = serialize_message(obstacles_to_markers(people(count, True), start))
    far = serialize_message(obstacles_to_markers(people(count, False), start))
    settle = time.monotonic() + 2.0  # the kernel is loaded in the background meanwhile (warm cache)
    while time.monotonic() < settle:
        obstacles_pub.publish(far)
        receive(timeout_sec=0.02)
    latencies, from_start, lost = [], [], 0
    cpu_start = _cpu_seconds(pid) if pid else 0.0
    period = 1.0 / args.rate
    end = time.monotonic() + args.seconds
    state = False
    while time.monotonic() < end:
        tick = time.perf_counter()
        state = not state
        latest.clear()
        sending = time.perf_counter()
        obstacles_pub.publish(near if state else far)
        sent = time.perf_counter()
        got = None
        while time.perf_counter() - sent < 0.05 and got is None:
            receive(timeout_sec=0.001)
            for stamp, data in latest:
                if bool(data) == state:
                    got = stamp
                    break
        if got is None:
            lost += 1
        else:
            latencies.append((got - sent) * 1e3)
            from_start.append((got - sending) * 1e3)
        time.sleep(max(0.0, period - (time.perf_counter() - tick)))
    if probe != "lean":
        executor.shutdown()
    cpu = (_cpu_seconds(pid) - cpu_start) if pid else None
    a = np.array(latencies)
    result = {"messages": len(a) + lost, "no_verdict_within_50ms": lost, "p50_ms": float(np.percentile(a, 50)),
              "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max()),
              "from_publish_start_p50_ms": float(np.percentile(from_start, 50)),
              "from_publish_start_p99_ms": float(np.percentile(from_start, 99))}
    if cpu is not None:  # the node process's CPU time over the measurement, per message sent
        result["node_cpu_ms_per_message"] = cpu * 1e3 / result["messages"]
    return result


def _lean_receive(peer, sub):
    """receive(timeout_sec): wait on a wait set holding only the verdict's raw subscription, then take every
    message there is and pass it to the subscription's callback (which records the time)."""
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    with peer.context.handle:
        wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, peer.context.handle)

    def receive(timeout_sec: float) -> None:
        with sub.handle:
            wait_set.clear_entities()
            wait_set.add_subscription(sub.handle)
            wait_set.wait(int(timeout_sec * 1e9))
            if wait_set.get_ready_entities("subscription"):
                while (taken := sub.handle.take_message(sub.msg_type, True)) is not None:
                    sub.callback(taken[0])

    return receive


if __name__ == "__main__":
    main()
