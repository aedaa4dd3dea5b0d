"""Where one obstacle message's end-to-end latency goes: the latency benchmark's probe and the node process,
timestamped on the one monotonic clock both share (time.perf_counter).

usage: .venv/bin/python -m bench.diagnose.latency_trace [--seconds 6] [--people 1] [--cached-check] [--tree DIR]
                                               [--probe rclpy|lean]
The probe runs bench/latency.py's loop (100 Hz, verdict changing every message; --probe as there); the node
runs as node.main() spins it (rclpy's SingleThreadedExecutor), with wrappers that record:
the executor's wait returning (rclpy's WaitSet is wrapped: bench only), the take, the callback,
WatchdogSession.on_obstacles / judge / _timing / _obstacles_on_plan_clock, Watchdog.check, and the
at-risk segments' publish. Per message, p50/p90/p99 of:
  sent->woke     probe's publish returned -> the node's wait returned (DDS, the wake-up)
  woke->take     rclpy's executor after the wait (ready entities, its task) -> the take starts
  take, take->cb the raw take; the executor until the callback runs
  cb->pub        the callback until the at-risk segments are published (decode, judge, check)
  pub            that publish (a RELIABLE, TRANSIENT_LOCAL write to the probe)
  pub_end->got   -> the probe's subscription callback (DDS, the probe's executor; --probe lean: its take)
  pub->got       the same from the publish's start (pub_end->got is negative when the probe had it first)
  sent->got      the whole chain of the messages traced (the end-to-end figure above is over all messages)
--tree DIR runs the node from another source tree (PYTHONPATH=DIR).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import tempfile
import time
import types
from pathlib import Path

import numpy as np


def node_main() -> None:
    """The node side (run with TRACE_OUT=path): the node as node.main() spins it, timed."""
    import node_variant  # run as a script (sys.path[0] is bench/diagnose), under the tree's own paci_watchdog
    import rclpy.executors as executors
    from rclpy.executors import SingleThreadedExecutor

    from paci_watchdog.check.watchdog import Watchdog
    from paci_watchdog.ros.node import run

    if os.environ.get("PACI_BENCH_CACHED_CHECK") == "1":
        node_variant.cache_checks()
    clock, records = time.perf_counter, []
    wait_set_class = executors._rclpy.WaitSet

    class TimedWaitSet:
        def __init__(self, *args) -> None:
            self._wait_set = wait_set_class(*args)

        def wait(self, timeout) -> None:
            self._wait_set.wait(timeout)
            records.append(("woke", clock(), 0.0))

        def __getattr__(self, name):
            return getattr(self._wait_set, name)

    module = types.SimpleNamespace(**{k: getattr(executors._rclpy, k) for k in dir(executors._rclpy)
                                      if not k.startswith("__")})
    module.WaitSet = TimedWaitSet
    executors._rclpy = module

    def timed(owner, attr: str, name: str) -> None:
        inner = getattr(owner, attr)

        def wrapper(*args, **kwargs):
            start = clock()
            try:
                return inner(*args, **kwargs)
            finally:
                records.append((name, start, clock()))

        setattr(owner, attr, wrapper)

    def spin(node) -> None:
        executor = SingleThreadedExecutor()
        attr = "_take_subscription"
        executor.add_node(node)
        take = getattr(executor, attr)

        def timed_take(sub):
            start = clock()
            handler = take(sub)
            if sub.topic_name.endswith("/obstacles"):
                records.append(("take", start, clock()))
            return handler

        setattr(executor, attr, timed_take)
        sub = next(s for s in node.subscriptions if s.topic_name.endswith("/obstacles"))
        timed(sub, "callback", "cb")
        for attr in ("on_obstacles", "judge", "_timing", "_obstacles_on_plan_clock"):
            timed(node.session, attr, attr)
        timed(Watchdog, "check", "check")
        timed(node.publishers_by_output["at_risk_segments"], "publish", "pub")
        try:
            executor.spin()
        finally:
            Path(os.environ["TRACE_OUT"]).write_text(json.dumps(records))

    run(spin, [sys.argv[0], *sys.argv[2:]])


def main() -> None:
    from bench.common import REPO, running_node
    from bench.latency import _run

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--people", type=int, default=1)
    ap.add_argument("--cached-check", action="store_true")
    ap.add_argument("--tree", type=Path)
    ap.add_argument("--probe", choices=["rclpy", "lean"], default="rclpy")
    args = ap.parse_args()
    out = Path(tempfile.mkdtemp()) / "node.json"
    env = {"TRACE_OUT": str(out),
           **({"PACI_BENCH_CACHED_CHECK": "1"} if args.cached_check else {}),
           **({"PYTHONPATH": f"{args.tree.resolve()}{os.pathsep}{REPO / 'bench' / 'diagnose'}"} if args.tree
              else {"PYTHONPATH": str(REPO / "bench" / "diagnose")})}
    probe: list[tuple[str, float]] = []
    command = [sys.executable, str(Path(__file__).resolve()), "node"]
    with running_node("paci_latency_probe", "check_rate:=1.0", command=command, env=env) as (_proc, peer):
        create_publisher, create_subscription = peer.create_publisher, peer.create_subscription

        def publisher(kind, topic, qos):
            pub = create_publisher(kind, topic, qos)
            if topic == "obstacles":
                publish = pub.publish
                pub.publish = lambda m: (probe.append(("send", time.perf_counter())), publish(m),
                                         probe.append(("sent", time.perf_counter())))
            return pub

        def subscription(kind, topic, callback, qos, **options):
            return create_subscription(kind, topic, lambda m: (probe.append(("got", time.perf_counter())),
                                                               callback(m)), qos, **options)

        peer.create_publisher, peer.create_subscription = publisher, subscription
        result = _run(types.SimpleNamespace(seconds=args.seconds, rate=100.0), peer, args.people, args.probe)
    for _ in range(50):
        if out.exists():
            break
        time.sleep(0.1)
    node = json.loads(out.read_text())
    starts = {k: np.array(sorted(s for n, s, _ in node if n == k)) for k in ("woke", "take", "cb", "pub")}
    ends = {k: np.array(sorted(e for n, _, e in node if n == k)) for k in ("take", "pub")}
    got = np.array(sorted(t for n, t in probe if n == "got"))
    spans: dict[str, list[float]] = {k: [] for k in ("sent->woke", "woke->take", "take", "take->cb", "cb->pub", "pub",
                                                     "pub_end->got", "pub->got")}

    def after(values: np.ndarray, t: float) -> float | None:
        i = np.searchsorted(values, t)
        return float(values[i]) if i < len(values) else None

    def before(values: np.ndarray, t: float) -> float | None:
        i = np.searchsorted(values, t, side="right")
        return float(values[i - 1]) if i else None

    # Matched from the probe's publish *start*: on the other core the node can wake, take, even publish its
    # verdict before the probe's publish() returns (then sent->woke, pub_end->got are negative); the spans are
    # from the publish's return, as the end-to-end figure.
    pairs = [(a, b) for (na, a), (nb, b) in itertools.pairwise(probe) if na == "send" and nb == "sent"]
    measured = pairs[-result["messages"]:]  # the measurement's messages (the settling sends many more, faster)
    for s0, s in measured:
        take = after(starts["take"], s0)
        woke = before(starts["woke"], take) if take is not None else None  # the wake that led to the take
        if take is None or woke is None or woke < s0:
            continue
        take_end = after(ends["take"], take)
        cb = after(starts["cb"], take_end)
        pub = after(starts["pub"], cb) if cb else None
        pub_end = after(ends["pub"], pub) if pub else None
        receipt = after(got, pub) if pub_end else None
        if receipt is None:
            continue
        for key, value in (("sent->woke", woke - s), ("woke->take", take - woke), ("take", take_end - take),
                           ("take->cb", cb - take_end), ("cb->pub", pub - cb), ("pub", pub_end - pub),
                           ("pub_end->got", receipt - pub_end), ("pub->got", receipt - pub),
                           ("sent->got", receipt - s)):
            spans.setdefault(key, []).append(value * 1e3)
    print(f"end to end: p50 {result['p50_ms']:.2f} ms, p99 {result['p99_ms']:.2f} ms ({result['messages']} messages, "
          f"{len(spans['sent->got'])} of them traced: the node woke after the probe's publish started; "
          f"probe {args.probe})")
    for name in ("on_obstacles", "judge", "check", "_obstacles_on_plan_clock", "_timing"):
        spans[name] = [(e - s) * 1e3 for n, s, e in node if n == name and s >= measured[0][0]]
    for name, values in spans.items():
        a = np.array(values)
        print(f"  {name:<26} p50 {np.percentile(a, 50):.3f} ms  p90 {np.percentile(a, 90):.3f}  "
              f"p99 {np.percentile(a, 99):.3f}  mean {a.mean():.3f}")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "node":
        node_main()
    else:
        main()
