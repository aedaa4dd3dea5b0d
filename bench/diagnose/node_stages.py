"""Where the node's time goes per obstacle message: the node in-process, its stages timed one by one.

usage: .venv/bin/python -m bench.diagnose.node_stages [--seconds 5] [--people 1 10] [--markers] [--profile N]
                                             [--out node_stages]
                                             (writes out/diagnose/<out>.json)
The node runs in this process with its own rclpy Context, as in the latency benchmark: a UR5
100-waypoint plan, obstacle snapshots (serialized MarkerArrays, as the raw subscription takes them)
alternating between people in the arm's way and people passing by, so every message changes the
verdict. Two loops, per number of people:

  direct  the obstacle subscription's callback called with the CDR bytes: the node's Python work
          alone, split into stages by timing wrappers around the functions of each stage
  spin    a peer node in the same Context publishes the bytes over DDS (loopback) and the node's
          executor (rclpy's SingleThreadedExecutor, what node.main() spins) runs (spin_once) until the
          callback ran: adds the executor's wait set, the take and the time the message takes to arrive

Stages (exclusive times; `callback, rest` is what no named stage covers):
  take           executor: the raw message taken from the middleware (spin loop only)
  decode         CDR bytes -> columns (read_marker_array_cdr) -> ObstacleSnapshot (obstacles_from_markers)
  on_obstacles   the rest of WatchdogSession.on_obstacles (bookkeeping)
  check          Watchdog.check (the core check: not this benchmark's subject)
  anchor         _obstacles_on_plan_clock; timing: _timing
  judge, rest    the rest of WatchdogSession.judge (the judgement's fields and values)
  outputs        building the messages (session.outputs / node's message builders)
  publish <name> each publisher's publish
--profile N: also cProfile N direct callbacks of the first count and print the top functions.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time
from collections import defaultdict

import numpy as np
import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from visualization_msgs.msg import MarkerArray

from bench.common import write_diagnosis as write
from bench.latency import people
from bench.timing import smooth_plan
from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.ros import build as ros_build
from paci_watchdog.ros import marker_cdr, marker_decode
from paci_watchdog.ros import node as wd
from paci_watchdog.ros.build import obstacles_to_markers, plan_to_msg
from paci_watchdog.tools.scenario import cached_robot


class Stages:
    """Inclusive times of wrapped calls per message; exclusive times derived from the nesting."""

    def __init__(self) -> None:
        self.current: dict[str, float] = defaultdict(float)
        self.stack: list[str] = []
        self.child: dict[str, float] = defaultdict(float)
        self.rows: list[dict[str, float]] = []

    def wrap(self, owner, attr: str, name: str) -> None:
        setattr(owner, attr, self.timed(getattr(owner, attr), name))

    def wrap_builders(self, owner, attr: str, name: str) -> None:
        """owner.attr gives (output, build) pairs (a list, or a generator run as the node publishes): each
        build is timed as `name`, not the making of the pairs."""
        original = getattr(owner, attr)

        def builders(*args, **kwargs):
            for output, build in original(*args, **kwargs):
                yield output, self.timed(build, name)

        setattr(owner, attr, builders)

    def timed(self, original, name: str):
        def timed(*args, **kwargs):
            parent = self.stack[-1] if self.stack else None
            self.stack.append(name)
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                spent = time.perf_counter() - start
                self.stack.pop()
                self.current[name] += spent
                if parent is not None:
                    self.child[parent] += spent

        return timed

    def finish(self) -> None:
        row = {name: (total - self.child.get(name, 0.0)) * 1e3 for name, total in self.current.items()}
        self.rows.append(row)
        self.current, self.child = defaultdict(float), defaultdict(float)

    def discard(self) -> None:
        self.current, self.child = defaultdict(float), defaultdict(float)

    def summary(self) -> dict[str, dict[str, float]]:
        names = sorted({n for r in self.rows for n in r}, key=lambda n: -np.median([r.get(n, 0.0) for r in self.rows]))
        out = {}
        for n in names:
            a = np.array([r.get(n, 0.0) for r in self.rows])
            out[n] = {"p50_ms": round(float(np.percentile(a, 50)), 4), "mean_ms": round(float(a.mean()), 4),
                      "p99_ms": round(float(np.percentile(a, 99)), 4)}
        return out


PLAN_LEAD_S = 1200.0  # s to the plan's start: a run on a slow machine lasts minutes, and its verdicts must not move


def instrument(node: wd.PaciWatchdogNode, stages: Stages, executor: Executor | None) -> None:
    session = node.session
    sub = next(s for s in node.subscriptions if s.topic_name.endswith("/obstacles"))
    stages.wrap(sub, "callback", "callback, rest")
    stages.wrap(marker_cdr, "read_marker_array_cdr", "decode")
    stages.wrap(marker_decode, "obstacles_from_markers", "decode")
    if hasattr(session, "_marker_reader"):  # after the change: the layout-reusing reader
        stages.wrap(session._marker_reader, "read", "decode")
    stages.wrap(session, "on_obstacles", "on_obstacles")
    stages.wrap(session, "judge", "judge, rest")
    stages.wrap(session, "_obstacles_on_plan_clock", "anchor")
    stages.wrap(session, "_timing", "timing")
    stages.wrap(Watchdog, "check", "check")
    if hasattr(session, "output_builders"):
        stages.wrap_builders(session, "output_builders", "outputs")
    for owner, attr in ((session, "outputs"), (ros_build, "diagnostics_msg"), (ros_build, "diagnostics_cdr"),
                        (ros_build, "at_risk_msg"), (ros_build, "float_msg"), (ros_build, "to_stamp")):
        if hasattr(owner, attr):  # the node before and after the change: both are timed
            stages.wrap(owner, attr, "outputs")
    for name, pub in node.publishers_by_output.items():
        stages.wrap(pub, "publish", f"publish {name}")
    if executor is not None:
        stages.wrap(executor, "_take_subscription", "take")


def start(people_count: int, markers: bool):
    context = rclpy.Context()
    rclpy.init(context=context, args=["node_stages", "--ros-args", "--log-level", "error"])  # as the benchmarks
    node = wd.PaciWatchdogNode(context=context, parameter_overrides=[
        Parameter("publish_markers", value=markers), Parameter("prediction_timeout", value=30.0),
        Parameter("max_prediction_lead", value=PLAN_LEAD_S + 60.0),  # predictions on the plan's clock
        Parameter("check_rate", value=1.0)])
    robot = cached_robot("ur5", None, ())
    plan_start = node.get_clock().now().nanoseconds + int(PLAN_LEAD_S * 1e9)
    node._on_plan(plan_to_msg(smooth_plan(robot), plan_start))
    near = serialize_message(obstacles_to_markers(people(people_count, True), plan_start))
    far = serialize_message(obstacles_to_markers(people(people_count, False), plan_start))
    return context, node, (near, far)


def direct(args, count: int) -> tuple[dict, Stages]:
    context, node, messages = start(count, args.markers)
    try:
        stages = Stages()
        instrument(node, stages, None)
        callback = next(s for s in node.subscriptions if s.topic_name.endswith("/obstacles")).callback
        totals = []
        for i in range(200):  # warm up: kernel, caches
            callback(messages[i % 2])
        stages.discard()
        end = time.monotonic() + args.seconds
        i = 0
        while time.monotonic() < end:
            t = time.perf_counter()
            callback(messages[i % 2])
            totals.append((time.perf_counter() - t) * 1e3)
            stages.finish()
            i += 1
            time.sleep(0.002)  # not back to back, as at 100 Hz: caches cool a little between messages
        assert bool(node.last_judgement.at_risk_segments) == (i % 2 == 1)
        return {"messages": len(totals), **_dist(totals)}, stages
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def spin(args, count: int) -> tuple[dict, Stages]:
    context, node, messages = start(count, args.markers)
    peer = rclpy.create_node("paci_stages_peer", context=context)
    try:
        pub = peer.create_publisher(MarkerArray, "obstacles", wd.OBSTACLES_QOS)
        executor = SingleThreadedExecutor(context=context)  # what node.main() spins
        executor.add_node(node)
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        stages = Stages()
        instrument(node, stages, executor)
        before = node.session.snapshots_received
        totals, lost = [], 0
        end = time.monotonic() + args.seconds + 1.0
        warm_until = time.monotonic() + 1.0
        i = 0
        while time.monotonic() < end:
            want = node.session.snapshots_received + 1
            t = time.perf_counter()
            pub.publish(messages[i % 2])  # bytes: rclpy publishes serialized messages as they are
            while node.session.snapshots_received < want and time.perf_counter() - t < 0.05:
                executor.spin_once(timeout_sec=0.01)
            if node.session.snapshots_received < want:
                lost += 1
                stages.discard()
            elif time.monotonic() < warm_until:
                stages.discard()
            else:
                totals.append((time.perf_counter() - t) * 1e3)
                stages.finish()
            i += 1
            time.sleep(0.005)
        executor.shutdown()
        assert node.session.snapshots_received > before
        return {"messages": len(totals), "lost": lost, **_dist(totals)}, stages
    finally:
        peer.destroy_node()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def _dist(ms: list[float]) -> dict:
    a = np.array(ms)
    return {"p50_ms": round(float(np.percentile(a, 50)), 4), "p99_ms": round(float(np.percentile(a, 99)), 4),
            "mean_ms": round(float(a.mean()), 4)}


def profile(args, count: int) -> str:
    context, node, messages = start(count, args.markers)
    try:
        callback = next(s for s in node.subscriptions if s.topic_name.endswith("/obstacles")).callback
        for i in range(200):
            callback(messages[i % 2])
        prof = cProfile.Profile()
        prof.enable()
        for i in range(args.profile):
            callback(messages[i % 2])
        prof.disable()
        out = io.StringIO()
        pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(35)
        return out.getvalue()
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--people", type=int, nargs="+", default=[1, 10])
    ap.add_argument("--markers", action="store_true", help="publish_markers:=true (the benchmarks turn it off)")
    ap.add_argument("--profile", type=int, default=0, help="cProfile this many direct callbacks")
    ap.add_argument("--label", default="", help="stored with the results")
    ap.add_argument("--turns", type=int, default=1, help="the loops this many times, in turns")
    ap.add_argument("--out", default="node_stages", help="results file name in out/diagnose (without .json)")
    args = ap.parse_args()
    rows = []
    loops = [("direct", direct), ("spin", spin)]
    for _ in range(args.turns):
        for count in args.people:
            for name, loop in loops:
                total, stages = loop(args, count)
                summary = stages.summary()
                rows.append({"people": count, "loop": name, "total": total, "stages": summary})
                print(f"{count:>2} people, {name:<11}: p50 {total['p50_ms']:.3f} ms, p99 {total['p99_ms']:.3f} "
                      f"ms, mean {total['mean_ms']:.3f} ms over {total['messages']} messages", flush=True)
                for stage, st in summary.items():
                    print(f"      {stage:<28} p50 {st['p50_ms']:.3f}  mean {st['mean_ms']:.3f}  p99 {st['p99_ms']:.3f}")
    if args.profile:
        print(profile(args, args.people[0]))
    write(args.out, {"label": args.label, "markers": args.markers, "seconds": args.seconds, "rows": rows})


if __name__ == "__main__":
    main()
