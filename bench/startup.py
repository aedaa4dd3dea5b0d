"""Start-up: node executable started -> first verdict on a latched plan (issue target <= 3 s, JIT included).

usage: .venv/bin/python -m bench.startup [--runs 5] [--baseline DIR] [--timeout 60] [--out startup]
       (writes bench/results/OUT.json; --baseline: that source tree too, in turns)
       .venv/bin/python -m bench.startup --bare-pair 10 [--out startup]
       (DDS discovery alone: "bare_pair" added to OUT.json, the rest of it kept)
A probe publishes a UR5 100-waypoint plan latched (TRANSIENT_LOCAL; the node subscribes with the
durability override) and a person in the arm's way at 20 Hz, then starts the node and times the
first judged collision: a finite, positive ~/time_to_collision (the person is met about 40 s ahead).
A fail-safe verdict (no predictions yet: every segment flagged, time to collision 0) does not count. Variants, in
turns so that machine load spreads over all of them:
  numpy        PACI_WATCHDOG_NUMBA=0 (the numpy check: before)
  cold cache   a fresh NUMBA_CACHE_DIR: the kernel compiles (in the background: numpy answers meanwhile)
  warm cache   a NUMBA_CACHE_DIR the tree's kernels were compiled into before the runs (untimed): the kernel loads
               from it (the cold run's cache cannot serve: it ends at its first verdict, seconds before its
               compilation would)
  cold, first check compiles   no background warm-up: the first check waits for the compilation
Each run also records when the probe first saw the node's plan subscription (matched_s: DDS discovery, which on
this machine is bimodal with Fast DDS whatever the node does: a pair of bare rclpy nodes match either at once or
about 3 s after the participant was created, its periodic announcement) and the first verdict after it.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.common import REPO, write
from bench.latency import node_variant
from bench.timing import person, smooth_plan

EXECUTABLE = str(Path(sys.executable).with_name("paci_watchdog"))
VARIANT = [sys.executable, str(REPO / "bench" / "diagnose" / "node_variant.py"), "main", "first-check"]


def first_verdict_s(command: list[str], env: dict, timeout: float = 60.0, detail: dict | None = None) -> float | None:
    """Seconds from starting `command` to its first judged collision (a finite, positive time to collision;
    None: none in time).

    detail, if given, receives "first_message_s": the node's first at_risk_segments of any content
    (it publishes one when it has judged anything, a fail-safe verdict included: the split between
    start-up and judging), and "matched_s": when the probe's plan publisher first saw a subscription (the node's
    plan subscription discovered: DDS discovery, not the node's work)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64, Int32MultiArray
    from trajectory_msgs.msg import JointTrajectory
    from visualization_msgs.msg import MarkerArray

    from paci_watchdog.ros import node as wd
    from paci_watchdog.ros.build import obstacles_to_markers, plan_to_msg
    from paci_watchdog.tools.scenario import cached_robot

    domain = random.randint(150, 200)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    probe = rclpy.create_node("paci_startup_probe", context=context)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    plan_pub = probe.create_publisher(JointTrajectory, "plan", latched)
    obstacles_pub = probe.create_publisher(MarkerArray, "obstacles", wd.OBSTACLES_QOS)
    got: list[float] = []
    seen: list[float] = []
    matched: list[float] = []

    def on_time_to_collision(msg: Float64) -> None:
        if 0.0 < msg.data < float("inf"):  # judged: plan and person (a fail-safe verdict says 0)
            got.append(time.perf_counter())

    probe.create_subscription(Int32MultiArray, "paci_watchdog/at_risk_segments",
                              lambda _: seen.append(time.perf_counter()), wd.LATCHED_VERDICT_QOS)
    probe.create_subscription(Float64, "paci_watchdog/time_to_collision", on_time_to_collision, wd.STREAM_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    robot = cached_robot("ur5", None, ())
    start_ns = probe.get_clock().now().nanoseconds + int(40e9)
    plan_pub.publish(plan_to_msg(smooth_plan(robot), start_ns))
    near = obstacles_to_markers([person(0.3)], start_ns)
    args = [*command, "--ros-args", "--log-level", "error", "-p", "publish_markers:=false",
            "-p", "prediction_timeout:=30.0", "-p", "max_prediction_lead:=60.0",
            "-p", "qos_overrides./plan.subscription.durability:=transient_local"]
    env = dict(os.environ, **env, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    started = time.perf_counter()
    proc = subprocess.Popen(args, env=env)
    try:
        next_send = 0.0
        while not got and time.perf_counter() - started < timeout and proc.poll() is None:
            if time.perf_counter() >= next_send:
                obstacles_pub.publish(near)
                next_send = time.perf_counter() + 0.05
            if not matched and plan_pub.get_subscription_count():
                matched.append(time.perf_counter())
            executor.spin_once(timeout_sec=0.005)
        if detail is not None:
            detail["first_message_s"] = seen[0] - started if seen else None
            detail["matched_s"] = matched[0] - started if matched else None
        return got[0] - started if got else None
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:  # mid-compilation (numba holds the GIL): its handler cannot run
            proc.kill()
            proc.wait()
        executor.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown(context=context)


BARE_NODE = ("import rclpy; from rclpy.qos import qos_profile_sensor_data as q; from visualization_msgs.msg import "
             "MarkerArray as M; rclpy.init(); n = rclpy.create_node('paci_watchdog'); "
             "n.create_subscription(M, 'obstacles', lambda m: None, q); rclpy.spin(n)")


def bare_match_s(settle: float, timeout: float = 10.0) -> dict:
    """DDS discovery without the watchdog: a bare rclpy node subscribing at once (as bench.startup starts the node:
    private domain, LOCALHOST range) and a probe publisher, created `settle` s before the node starts. Seconds from
    the node's start to its node being created (stamped by the node on stderr) and to the probe matching it."""
    import rclpy
    from visualization_msgs.msg import MarkerArray

    from paci_watchdog.ros import node as wd

    domain = random.randint(150, 200)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    probe = rclpy.create_node("paci_startup_probe", context=context)
    publisher = probe.create_publisher(MarkerArray, "obstacles", wd.OBSTACLES_QOS)
    time.sleep(settle)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    code = BARE_NODE.replace("rclpy.spin(n)", "import sys, time; print(time.perf_counter(), file=sys.stderr, "
                             "flush=True); rclpy.spin(n)")
    started = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, stderr=subprocess.PIPE, text=True)
    matched = None
    try:
        while time.perf_counter() - started < timeout and proc.poll() is None:
            if publisher.get_subscription_count():
                matched = time.perf_counter() - started
                break
            time.sleep(0.005)
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
        probe.destroy_node()
        rclpy.try_shutdown(context=context)
    stamps = [float(line) for line in err.split() if line.replace(".", "", 1).isdigit()]
    return {"settle_s": settle, "matched_s": matched, "node_created_s": stamps[0] - started if stamps else None}


def warm_cache(root: Path | None, cache: str) -> None:
    """Compile `root`'s kernels (None: the installed package's) into `cache` as its node loads them (the node module
    imported first: the MarkerArray re-read kernel too), untimed."""
    layered = root is None or (root / "paci_watchdog" / "ros" / "entry.py").exists()
    node, kernels = (("paci_watchdog.ros.node", "paci_watchdog.check.kernels") if layered
                     else ("paci_watchdog.node", "paci_watchdog.kernels"))
    code = f"import {node}, {kernels} as k; assert k.ready(), k.compile_error"
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, **({"PYTHONPATH": str(root)} if root else {}))
    subprocess.run([sys.executable, *(["-P"] if root else []), "-c", code], env=env, check=True)


def tree_commands(root: Path) -> tuple[list[str], list[str]]:
    """(the node as its executable starts it, the first-check variant) for source tree `root`, run with
    PYTHONPATH=root: its own entry module (-P: not the working directory's package) and node_variant.py (an older
    tree's package is flat)."""
    layered = (root / "paci_watchdog" / "ros" / "entry.py").exists()
    entry = "paci_watchdog.ros.entry" if layered else "paci_watchdog.entry"
    return ([sys.executable, "-P", "-c", f"import sys; from {entry} import main; sys.exit(main())"],
            [sys.executable, str(node_variant(root)), "main", "first-check"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--baseline", type=Path, help="a source tree started as well, in turns (both trees then start "
                    "as `python -c 'from <entry> import main'` with PYTHONPATH=<tree>, the executable's own code)")
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds to wait for a first verdict")
    ap.add_argument("--out", default="startup", help="results file name in bench/results (without .json)")
    ap.add_argument("--bare-pair", type=int, default=0, metavar="N",
                    help="only DDS discovery: N runs of a bare rclpy pair each with a fresh probe and one settled 4 s")
    args = ap.parse_args()
    if args.bare_pair:
        runs = [bare_match_s(settle) for _ in range(args.bare_pair) for settle in (0.0, 4.0)]
        for run in runs:
            print(run, flush=True)
        path = REPO / "bench" / "results" / f"{args.out}.json"
        kept = json.loads(path.read_text()) if path.exists() else {}
        kept.pop("machine", None)
        bare = {"node": BARE_NODE, "runs": runs, "load_average": os.getloadavg()}
        print(f"written {write(args.out, {**kept, 'bare_pair': bare})}")
        return
    trees = {"node": ([EXECUTABLE], VARIANT, {}, None)}
    if args.baseline:
        trees = {name: (*tree_commands(root.resolve()), {"PYTHONPATH": str(root.resolve())}, root.resolve())
                 for name, root in (("node", REPO), ("baseline", args.baseline))}
    names = ("numpy", "cold cache", "warm cache", "cold, first check compiles")
    samples: dict[str, dict[str, list]] = {tree: {name: [] for name in names} for tree in trees}
    matched: dict[str, dict[str, list]] = {tree: {name: [] for name in names} for tree in trees}
    warm = {tree: tempfile.mkdtemp(prefix="paci-numba-warm-") for tree in trees}
    try:
        for tree, (*_, root) in trees.items():
            warm_cache(root, warm[tree])
        for _ in range(args.runs):
            for tree, (node, variant, path, _root) in trees.items():
                cache = tempfile.mkdtemp(prefix="paci-numba-")
                try:
                    runs = [("numpy", node, {"PACI_WATCHDOG_NUMBA": "0"}),
                            ("cold cache", node, {"NUMBA_CACHE_DIR": cache}),
                            ("warm cache", node, {"NUMBA_CACHE_DIR": warm[tree]})]
                    for name, command, env in runs:
                        detail: dict = {}
                        samples[tree][name].append(first_verdict_s(command, {**path, **env}, args.timeout, detail))
                        matched[tree][name].append(detail.get("matched_s"))
                    shutil.rmtree(cache)
                    os.makedirs(cache)
                    detail = {}
                    samples[tree][names[3]].append(first_verdict_s(variant, {**path, "NUMBA_CACHE_DIR": cache},
                                                                   args.timeout, detail))
                    matched[tree][names[3]].append(detail.get("matched_s"))
                finally:
                    shutil.rmtree(cache, ignore_errors=True)
                print(f"{tree}: " + ", ".join(f"{n} {v[-1]} (matched {matched[tree][n][-1]})"
                                              for n, v in samples[tree].items()), flush=True)
    finally:
        for path in warm.values():
            shutil.rmtree(path, ignore_errors=True)
    by_tree = {}
    for tree, by_name in samples.items():
        rows = by_tree[tree] = {}
        for name, values in by_name.items():
            ok = np.array([v for v in values if v is not None])
            found = [m for m in matched[tree][name] if m is not None]
            after = [v - m for v, m in zip(values, matched[tree][name], strict=True) if v is not None and m is not None]
            rows[name] = {"runs": len(values), "no_verdict": len(values) - len(ok),
                          "min_s": float(ok.min()) if len(ok) else None,
                          "p50_s": float(np.median(ok)) if len(ok) else None,
                          "max_s": float(ok.max()) if len(ok) else None, "samples_s": ok.tolist(),
                          "matched_samples_s": matched[tree][name],
                          "matched_p50_s": float(np.median(found)) if found else None,
                          "after_match_p50_s": float(np.median(after)) if after else None}
            if len(ok):
                print(f"{tree:<9} {name:<28} first verdict p50 {rows[name]['p50_s']:.2f} s (min "
                      f"{rows[name]['min_s']:.2f}, max {rows[name]['max_s']:.2f}; {len(ok)}/{len(values)} runs); "
                      f"plan subscription matched p50 {rows[name]['matched_p50_s']}")
            else:
                print(f"{tree:<9} {name:<28} no verdict within {args.timeout:.0f} s in {len(values)} runs")
    extra = {"trees": by_tree, "baseline": str(args.baseline)} if args.baseline else {}
    path = write(args.out, {"target_s": 3.0, "plan": "UR5, 100 waypoints, latched", "rows": by_tree["node"],
                            "load_average": os.getloadavg(), **extra})
    print(f"written {path}")


if __name__ == "__main__":
    main()
