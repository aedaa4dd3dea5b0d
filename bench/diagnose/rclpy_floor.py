"""What a received message costs a node that does nothing with it: rclpy's executor and Fast DDS alone.

usage: .venv/bin/python -m bench.diagnose.rclpy_floor [--runs 3] [--messages 3000] [--baseline DIR]
                                                      [--out bench/results/rclpy_floor.json]

A bare node (5 raw subscriptions, as the watchdog has inputs, and rclpy's 7 parameter/type services) receives a
3-marker MarkerArray at 500 Hz from a peer process; its process CPU (every thread: the executor and DDS) per
message is measured, in turns: rclpy's SingleThreadedExecutor without and with the watchdog's 10 QoS event
handlers (incompatible QoS and type on each input), and with the handlers rclpy.experimental.EventsExecutor (its
spin_once) and, with --baseline DIR, the `NodeExecutor` of that tree (7d1e2e0's paci_watchdog/executor.py, rclpy
private API). The floor under the watchdog's own work per message (issue 28: the CPU per message A/B against
7d1e2e0). rclpy's executor rebuilds its wait set on every wake and, after each callback, triggers its own guard
condition: a second, empty wake per message.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

PEER = """
import sys, time
import rclpy
from visualization_msgs.msg import Marker, MarkerArray
rclpy.init(domain_id=int(sys.argv[1]))
node = rclpy.create_node("rclpy_floor_peer")
pub = node.create_publisher(MarkerArray, "t0", 10)
msg = MarkerArray(markers=[Marker() for _ in range(3)])
while pub.get_subscription_count() == 0:
    time.sleep(0.05)
time.sleep(1.0)
for _ in range(int(sys.argv[2])):
    pub.publish(msg)
    time.sleep(0.002)
"""


def measure(variant: str, messages: int, domain: int, baseline: Path | None) -> float:
    """One run in this process: process CPU (us) per message received by a bare node spun by `variant`."""
    import rclpy
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64
    from visualization_msgs.msg import MarkerArray

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("rclpy_floor", context=context)
    received = [0]

    def count(_msg: bytes) -> None:
        received[0] += 1

    handlers = variant.endswith("10 event handlers")
    for i in range(5):
        events = (SubscriptionEventCallbacks(incompatible_qos=lambda _e: None, incompatible_type=lambda _e: None)
                  if handlers else SubscriptionEventCallbacks(use_default_callbacks=False))
        node.create_subscription(MarkerArray if i == 0 else Float64, f"t{i}", count, 10, event_callbacks=events,
                                 raw=True)
    if variant.startswith("events executor"):
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor(context=context)
    elif variant.startswith("baseline NodeExecutor"):
        sys.path.insert(0, str(baseline))
        from paci_watchdog.executor import NodeExecutor  # the baseline tree's (rclpy private API)
        executor = NodeExecutor(context=context)
    else:
        executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    peer = subprocess.Popen([sys.executable, "-c", PEER, str(domain), str(messages)])
    try:
        while received[0] == 0:
            executor.spin_once(timeout_sec=0.1)
        before, first = resource.getrusage(resource.RUSAGE_SELF), received[0]
        while peer.poll() is None:
            executor.spin_once(timeout_sec=0.1)
        after = resource.getrusage(resource.RUSAGE_SELF)
    finally:
        if peer.poll() is None:
            peer.kill()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return cpu / max(received[0] - first, 1) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--messages", type=int, default=3000)
    ap.add_argument("--baseline", type=Path, help="a source tree whose paci_watchdog/executor.py is measured too")
    ap.add_argument("--out", type=Path, default=Path("bench/results/rclpy_floor.json"))
    ap.add_argument("--one", nargs=2, metavar=("VARIANT", "DOMAIN"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:  # a child: one run of one variant (each in a fresh process: no rclpy state carried over)
        print(json.dumps(measure(args.one[0], args.messages, int(args.one[1]), args.baseline)))
        return
    variants = ["single", "single, 10 event handlers", "events executor, 10 event handlers"]
    variants += ["baseline NodeExecutor, 10 event handlers"] if args.baseline else []
    runs: dict[str, list[float]] = {v: [] for v in variants}
    for r in range(args.runs):
        for variant in variants:  # in turns: the machine's drift spread over every variant
            command = [sys.executable, "-m", "bench.diagnose.rclpy_floor", "--messages", str(args.messages),
                       "--one", variant, str(95 + r % 3)]
            if args.baseline:
                command += ["--baseline", str(args.baseline.resolve())]
            out = subprocess.run(command, capture_output=True, text=True, timeout=120, check=True)
            runs[variant].append(float(out.stdout.strip().splitlines()[-1]))
            print(f"run {r + 1} {variant:<40} {runs[variant][-1]:7.1f} us CPU per message", flush=True)
    summary = {v: {"median_us_per_message": statistics.median(x), "runs_us": x} for v, x in runs.items()}
    args.out.write_text(json.dumps({"command": " ".join(sys.argv[1:]), "messages": args.messages,
                                    "when": time.strftime("%Y-%m-%dT%H:%M:%S"), "variants": summary}, indent=1))
    for v, s in summary.items():
        print(f"{v:<40} median {s['median_us_per_message']:7.1f} us CPU per message")


if __name__ == "__main__":
    main()
