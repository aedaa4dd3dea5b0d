"""Two source trees' obstacle callbacks, alternated message by message in one process: the node's Python work
per snapshot (decode, judge, outputs), measured as a ratio that a machine drifting by tens of percent cannot blur.

usage: .venv/bin/python -m bench.diagnose.callback_ab TREE_A TREE_B [--people 1 10] [--messages 3000] [--runs 2]
                                             [--pause 0.002] [--name callback_ab]   (writes out/diagnose/NAME.json)
Each tree's package is imported under an alias (bench/common.load_tree) with a numba cache of its own, and
each runs its own PaciWatchdogNode in an rclpy Context of its own (its own domain, nothing listening), as
bench/diagnose/node_stages.py's direct loop does but without its timing wrappers: a UR5 100-waypoint plan 20 min ahead
(a run ends before it starts: both trees judge the same motion), snapshots alternating between people in the
arm's way and people passing by, so every message changes the verdict (and /diagnostics is built each time).
Message i goes to A then B (B then A on odd rounds), --pause apart (2 ms: a few hundred Hz); per tree p50/p99,
B / A at the median and as the median of per-message ratios, and the time until the verdict was published
(~/at_risk_segments, the first output). Every message's verdict (level, at-risk segments, time to collision,
separation) is compared between the trees.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import math
import os
import tempfile
import time

import numpy as np
import rclpy
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message

from bench.common import load_tree
from bench.common import write_diagnosis as write
from bench.latency import people
from bench.timing import smooth_plan

PLAN_LEAD_S = 1200.0  # s from a run's start to its plan's: a run on a slow machine takes minutes, not 20


class TreeNode:
    """One tree's node, fed its obstacle callback directly."""

    def __init__(self, path: str, alias: str, domain: int, people_count: int, start: int) -> None:
        import numba

        load_tree(path, alias)
        digest = hashlib.sha1(os.path.realpath(path).encode()).hexdigest()[:12]
        numba.config.CACHE_DIR = os.path.join(tempfile.gettempdir(), f"paci_callback_ab-{os.getuid()}",
                                              f"{alias}-{digest}")
        kernels = importlib.import_module(f"{alias}.kernels")
        if not kernels.ready():
            raise SystemExit(f"{path}: the compiled kernel is unavailable: {kernels.compile_error}")
        node_module = importlib.import_module(f"{alias}.node")
        conv = importlib.import_module(f"{alias}.conversions")
        robot = importlib.import_module(f"{alias}.scenario").cached_robot("ur5", None, ())
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain, args=["callback_ab", "--ros-args", "--log-level", "fatal"])
        self.node = node_module.PaciWatchdogNode(context=self.context, parameter_overrides=[
            Parameter("publish_markers", value=False), Parameter("prediction_timeout", value=60.0),
            Parameter("max_prediction_lead", value=PLAN_LEAD_S + 60.0),  # predictions on the plan's clock
            Parameter("check_rate", value=1.0)])
        self.node._on_plan(conv.plan_to_msg(smooth_plan(robot), start))
        self.messages = [serialize_message(conv.obstacles_to_markers(people(people_count, near), start))
                         for near in (True, False)]
        self.callback = next(s for s in self.node.subscriptions if s.topic_name.endswith("/obstacles")).callback
        self.verdict_sent: float | None = None  # when the callback published ~/at_risk_segments (the verdict)
        publisher = getattr(self.node, "publishers_by_output", {}).get("at_risk_segments")
        if publisher is not None:
            publish = publisher.publish

            def timed(msg) -> None:
                self.verdict_sent = time.perf_counter()
                publish(msg)

            publisher.publish = timed

    def run(self, i: int) -> tuple[float, float, tuple]:
        """The callback's time on message i and its time until the verdict was published (ms), and the verdict."""
        message = self.messages[i % 2]
        self.verdict_sent = None
        t = time.perf_counter()
        self.callback(message)
        end = time.perf_counter()
        to_verdict = ((self.verdict_sent or math.nan) - t) * 1e3
        j = self.node.last_judgement
        return (end - t) * 1e3, to_verdict, (j.level, tuple(j.at_risk_segments), j.time_to_collision,
                                             round(j.min_separation, 9))

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def one_run(args, count: int) -> dict:
    # both plans on one schedule, far enough ahead that neither starts during the run: their verdicts agree
    start = time.time_ns() + int(PLAN_LEAD_S * 1e9)
    a = TreeNode(args.tree_a, "paci_cb_a", 91, count, start)
    b = TreeNode(args.tree_b, "paci_cb_b", 92, count, start)
    try:
        for i in range(300):  # warm up: kernels, caches
            a.run(i), b.run(i)
        times_a, times_b, verdict_a, verdict_b, differ = [], [], [], [], 0
        for i in range(args.messages):
            order = (a, b) if i % 4 < 2 else (b, a)  # each message parity in both orders
            results = {}
            for tree in order:
                results[id(tree)] = tree.run(i)
                time.sleep(args.pause)
            (ta, wa, va), (tb, wb, vb) = results[id(a)], results[id(b)]
            times_a.append(ta)
            times_b.append(tb)
            verdict_a.append(wa)
            verdict_b.append(wb)
            differ += va[:2] != vb[:2] or va[3] != vb[3] or not (va[2] == vb[2] or abs(va[2] - vb[2]) <= 0.05)
        ta, tb, wa, wb = (np.array(x) for x in (times_a, times_b, verdict_a, verdict_b))
        row = {"people": count, "messages": args.messages, "pause_s": args.pause, "verdicts_differ": differ,
               "a_p50_ms": float(np.median(ta)), "a_p99_ms": float(np.percentile(ta, 99)),
               "b_p50_ms": float(np.median(tb)), "b_p99_ms": float(np.percentile(tb, 99)),
               "b_over_a_p50": float(np.median(tb) / np.median(ta)), "b_over_a_median_ratio": float(np.median(tb / ta)),
               # until the verdict was published (NaN for a tree whose node has no publishers_by_output)
               "a_to_verdict_p50_ms": float(np.median(wa)), "b_to_verdict_p50_ms": float(np.median(wb)),
               "to_verdict_b_over_a_p50": float(np.median(wb) / np.median(wa))}
        print(f"{count:>2} people: A p50 {row['a_p50_ms']:.3f} p99 {row['a_p99_ms']:.3f} ms | "
              f"B p50 {row['b_p50_ms']:.3f} p99 {row['b_p99_ms']:.3f} ms | "
              f"B/A p50 {row['b_over_a_p50']:.3f}, median ratio {row['b_over_a_median_ratio']:.3f} | "
              f"to the verdict: A {row['a_to_verdict_p50_ms']:.3f} B {row['b_to_verdict_p50_ms']:.3f} ms, "
              f"B/A {row['to_verdict_b_over_a_p50']:.3f} | verdicts differ {differ}", flush=True)
        return row
    finally:
        a.close()
        b.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("tree_a")
    ap.add_argument("tree_b")
    ap.add_argument("--people", type=int, nargs="+", default=[1, 10])
    ap.add_argument("--messages", type=int, default=3000)
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--pause", type=float, default=0.002,
                    help="s after each callback (0.01: at 100 Hz, each callback starts with cold caches)")
    ap.add_argument("--name", default="callback_ab")
    args = ap.parse_args()
    rows = [one_run(args, count) for _ in range(args.runs) for count in args.people]
    write(args.name, {"tree_a": args.tree_a, "tree_b": args.tree_b, "rows": rows})


if __name__ == "__main__":
    main()
