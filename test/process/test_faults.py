"""Faults: node restarts, clocks that jump back, plans racing each other, a short load run."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.ros import node as wd
from paci_watchdog.ros.build import obstacles_to_markers, to_stamp
from paci_watchdog.ros.marker_decode import obstacles_from_markers
from paci_watchdog.session.records import stamp_text
from paci_watchdog.session.session import ERROR, WARN
from paci_watchdog.tools.scenario import load_scenario

from ..conftest import SCENARIOS
from ..ros_harness import DOMAIN_ID, Harness, offline, scenario_inputs

COLLIDING = SCENARIOS / "s101_0002_ur5_time_shift.yaml"
OTHER = SCENARIOS / "s101_0006_ur5_normal.yaml"


class Peer:
    """A separate process's view: a latched plan publisher, a predictor, a diagnostics listener."""

    def __init__(self, domain: int) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("paci_fault_peer", context=self.context)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.plan_pub = self.node.create_publisher(JointTrajectory, "plan", latched)
        self.obstacles_pub = self.node.create_publisher(MarkerArray, "obstacles", wd.OBSTACLES_QOS)
        self.status: list[dict] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, wd.STREAM_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        status = msg.status[0]
        values = {kv.key: kv.value for kv in status.values}
        values["level"] = int.from_bytes(status.level, "little")
        values["message"] = status.message
        self.status.append(values)

    def spin_until(self, condition, timeout: float, every=None) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if every is not None:
                every()
            self.executor.spin_once(timeout_sec=0.02)
            if condition():
                return True
        return False

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _start_node(domain: int, *params: str, env: dict[str, str] | None = None) -> subprocess.Popen:
    exe = Path(sys.executable).with_name("paci_watchdog")
    env = dict(os.environ, **(env or {}), ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    # predictions on the plan's clock, for plans starting seconds ahead: max_prediction_lead raised for them
    args = [str(exe), "--ros-args", "-p", "publish_markers:=false", "-p", "prediction_timeout:=30.0",
            "-p", "max_prediction_lead:=60.0"]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _stop(proc: subprocess.Popen, sig=signal.SIGTERM) -> tuple[int, str]:
    proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return proc.returncode, out


def test_restarted_node_picks_up_the_latched_plan_and_judges_it():
    domain = DOMAIN_ID + 3
    scenario, expected = offline(COLLIDING)
    peer = Peer(domain)
    proc = _start_node(domain, "qos_overrides./plan.subscription.durability:=transient_local")
    try:
        start = peer.node.get_clock().now().nanoseconds + int(60e9)
        plan_msg, markers = scenario_inputs(scenario, start)
        stamp = stamp_text(start)
        peer.plan_pub.publish(plan_msg)  # once: latched from now on

        def judged():
            return any(s.get("plan stamp") == stamp and s["level"] == WARN
                       and s["at-risk segments"] == ",".join(map(str, expected.at_risk_segments))
                       for s in peer.status[-5:])

        assert peer.spin_until(judged, 60.0, every=lambda: peer.obstacles_pub.publish(markers))
        code, out = _stop(proc)
        assert code == 0 and "Traceback" not in out, out  # SIGTERM is a clean exit
        peer.status.clear()
        proc = _start_node(domain, "qos_overrides./plan.subscription.durability:=transient_local")
        assert peer.spin_until(judged, 60.0, every=lambda: peer.obstacles_pub.publish(markers)), \
            "the restarted node did not re-receive the latched plan"
    finally:
        code, out = _stop(proc, signal.SIGINT)
        peer.close()
    assert code == 0, out


def test_clock_jumping_back_under_sim_time_fails_safe_then_recovers():
    h = Harness(use_sim_time=True, prediction_timeout=5.0, check_rate=10.0, publish_markers=False)
    clock_pub = h.peer.create_publisher(Clock, "/clock", 10)
    try:
        h.wait_connected()
        scenario, expected = offline(COLLIDING)

        def tick(ns):
            clock_pub.publish(Clock(clock=to_stamp(ns)))
            h.spin_until(lambda: h.now_ns() == ns, 5.0)

        base = 1_000 * 10**9
        tick(base)
        plan_msg, markers = scenario_inputs(scenario, base + 10 * 10**9)
        h.plan_pub.publish(plan_msg)
        h.obstacles_pub.publish(markers)
        h.settle(lambda j: j.level == WARN)
        restart = base - 100 * 10**9  # the simulation restarted, then runs on
        for k in range(5):
            tick(restart + k * 100_000_000)
        j = h.settle(lambda j: j.level == ERROR)
        assert "clock jumped back" in j.message
        assert j.at_risk_segments == list(range(scenario.plan.segment_count))
        plan_msg, markers = scenario_inputs(scenario, base - 90 * 10**9)
        h.plan_pub.publish(plan_msg)
        h.obstacles_pub.publish(markers)
        j = h.settle(lambda j: j.level == WARN)
        assert j.at_risk_segments == expected.at_risk_segments
    finally:
        h.close()


def _sim_clock(h: Harness):
    clock_pub = h.peer.create_publisher(Clock, "/clock", 10)

    def tick(ns: int) -> None:
        clock_pub.publish(Clock(clock=to_stamp(ns)))
        assert h.spin_until(lambda: h.now_ns() == ns, 5.0)

    return tick


SIM_BASE = 1_000 * 10**9  # ns: the sim clock's time when the colliding plan is sent, 2 s before it starts


def _warned_on_sim_clock(h: Harness):
    """The colliding plan and its person sent at SIM_BASE on the sim clock, judged WARN: (tick, scenario,
    expected)."""
    h.wait_connected()
    tick = _sim_clock(h)
    scenario, expected = offline(COLLIDING)
    tick(SIM_BASE)
    plan_msg, markers = scenario_inputs(scenario, SIM_BASE + 2 * 10**9)
    h.plan_pub.publish(plan_msg)
    h.obstacles_pub.publish(markers)
    h.settle(lambda j: j.level == WARN)
    return tick, scenario, expected


def test_clock_jumping_forward_under_sim_time_fails_safe_then_recovers():
    """A sim clock that leaps past the plan's end: on the nominal schedule the plan would read "finished"
    (clear) though nothing was checked through the leap; the node fails safe, every segment flagged."""
    h = Harness(use_sim_time=True, prediction_timeout=5.0, check_rate=10.0, publish_markers=False)
    try:
        tick, scenario, expected = _warned_on_sim_clock(h)
        base = SIM_BASE
        tick(base + 100 * 10**9)
        j = h.settle(lambda j: j.level == ERROR)
        assert "clock jumped forward" in j.message and j.at_risk_segments == list(range(scenario.plan.segment_count))
        plan_msg, markers = scenario_inputs(scenario, base + 102 * 10**9)
        h.plan_pub.publish(plan_msg)
        h.obstacles_pub.publish(markers)
        assert h.settle(lambda j: j.level == WARN).at_risk_segments == expected.at_risk_segments
    finally:
        h.close()


def test_a_plan_that_arrives_before_the_sim_clock_starts_is_never_judged_finished():
    """Stamped 0 (start on receipt) while ROS time still reads 0: when /clock starts at 1000 s the plan is
    not "finished" (clear): it fails safe with every segment flagged until a plan on the running clock."""
    h = Harness(use_sim_time=True, prediction_timeout=5.0, check_rate=10.0, publish_markers=False)
    try:
        h.wait_connected()
        scenario, _ = offline(COLLIDING)
        plan_msg, markers = scenario_inputs(scenario, 0)
        h.plan_pub.publish(plan_msg)
        h.obstacles_pub.publish(markers)
        # both taken (the obstacles may come first: a judgement before the plan flags only its approach, -1)
        j = h.settle(lambda j: j.level == ERROR and h.node.session.snapshots_received > 0
                     and h.node.session.plans_received > 0)
        assert j.at_risk_segments == list(range(scenario.plan.segment_count))
        _sim_clock(h)(1_000 * 10**9)
        j = h.settle(lambda j: "clock jumped forward" in j.message)
        assert j.level == ERROR and j.at_risk_segments == list(range(scenario.plan.segment_count))
        h.spin_until(lambda: False, 0.5)
        assert h.judgement().level == ERROR and h.judgement().message != "plan finished"
    finally:
        h.close()


def test_a_sim_clock_that_stops_fails_safe_on_the_wall_clock_then_recovers():
    """/clock stops mid-plan: the re-check timer runs on ROS time and stops with it, so the last verdict would
    stay latched; within prediction_timeout of wall time (plus the 1 s watch) the node fails safe instead."""
    h = Harness(use_sim_time=True, prediction_timeout=1.0, check_rate=10.0, publish_markers=False)
    try:
        tick, scenario, expected = _warned_on_sim_clock(h)
        stopped = time.monotonic()
        j = h.settle(lambda j: j.level == ERROR, timeout=10.0)
        assert time.monotonic() - stopped > 1.0 and "has not advanced" in j.message
        assert j.at_risk_segments == list(range(scenario.plan.segment_count))
        tick(SIM_BASE + 100_000_000)
        assert h.settle(lambda j: j.level == WARN, timeout=10.0).at_risk_segments == expected.at_risk_segments
        from rclpy.parameter import Parameter

        (result,) = h.node.set_parameters([Parameter("use_sim_time", value=False)])
        assert not result.successful and "start-up only" in result.reason
    finally:
        h.close()


def test_plans_racing_each_other_never_mix_in_one_verdict():
    h = Harness(prediction_timeout=30.0, check_rate=50.0, publish_markers=False)
    try:
        h.wait_connected()
        first, second = load_scenario(str(COLLIDING)), load_scenario(str(OTHER))
        second.obstacles = [dataclasses.replace(o, id=f"other_{o.id}") for o in second.obstacles]
        start = h.now_ns() + int(30e9)
        obstacles = obstacles_to_markers(first.obstacles + second.obstacles, start)
        expected = {}
        for scenario, offset in ((first, 0), (second, 1_000_000)):
            # each plan judged on its own against the one snapshot holding everybody's obstacles
            dog = Watchdog(scenario.robot)
            dog.set_plan(scenario.plan)
            snapshot = obstacles_from_markers(obstacles, "world")
            segments = dog.check(snapshot.anchored(start + offset, 0.05)).at_risk_segments
            expected[stamp_text(start + offset)] = ",".join(map(str, segments)) or "none"
        assert len(set(expected.values())) == 2  # the two plans really have different verdicts
        h.obstacles_pub.publish(obstacles)
        for _ in range(5):  # plans back to back, each arriving while the other's sweep may be building
            for scenario, offset in ((first, 0), (second, 1_000_000)):
                plan_msg, _ = scenario_inputs(scenario, start + offset)
                h.plan_pub.publish(plan_msg)
        h.spin(2.0)
        seen = [(kv["plan stamp"], kv["at-risk segments"]) for kv in
                ({v.key: v.value for v in d.status[0].values} for d in h.diagnostics)
                if kv["plan stamp"] in expected and kv.get("obstacles") == str(len({m.ns for m in obstacles.markers}))]
        assert {stamp for stamp, _ in seen} == set(expected), "a plan got no verdict"
        for stamp, segments in seen:
            assert segments == expected[stamp]
        assert 2 <= h.node.session.plans_received <= 10  # a burst may overwrite queued plans: newest wins
    finally:
        h.close()


@pytest.mark.parametrize("seconds", [4.0])
def test_short_load_every_plan_judged_newest_prediction_kept_memory_flat(seconds):
    domain = DOMAIN_ID + 4
    peer = Peer(domain)
    proc = _start_node(domain, "check_rate:=5.0")
    scenario, expected = offline(COLLIDING)
    try:
        assert peer.spin_until(lambda: peer.plan_pub.get_subscription_count() > 0 and peer.status, 60.0)
        rss_before = _rss_kib(proc.pid)
        start = peer.node.get_clock().now().nanoseconds + int(60e9)
        plan_msg, markers = scenario_inputs(scenario, start)
        sent_plans = 0
        next_plan = time.monotonic()
        end = time.monotonic() + seconds
        while time.monotonic() < end:  # obstacles as fast as this process can (aiming at 1 kHz), plans at 10 Hz
            now = time.monotonic()
            if now >= next_plan:
                peer.plan_pub.publish(plan_msg)
                sent_plans += 1
                next_plan = now + 0.1
            peer.obstacles_pub.publish(markers)
            peer.executor.spin_once(timeout_sec=0.0005)
        assert peer.spin_until(lambda: peer.status and peer.status[-1].get("plans received") == str(sent_plans),
                               20.0), f"plans lost: sent {sent_plans}, last status {peer.status[-1:]}"
        last = peer.status[-1]
        assert last["level"] == WARN and last["at-risk segments"] == ",".join(map(str, expected.at_risk_segments))
        rss_after = _rss_kib(proc.pid)
        assert proc.poll() is None
        assert rss_after - rss_before < 64 * 1024, (rss_before, rss_after)  # no queue growth: bounded memory
    finally:
        code, out = _stop(proc)
        peer.close()
    assert code == 0, out


def _rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_stopping_while_snapshots_stream_in_is_a_quiet_clean_exit(sig):
    """Judging a streamed plan and snapshots, then stopped mid-stream (a callback is likely judging or publishing
    as the context shuts down): exit 0, and the shutdown is not logged as an internal error (publishing into a
    context that is gone)."""
    domain = DOMAIN_ID + 6
    scenario, _ = offline(COLLIDING)
    peer = Peer(domain)
    proc = _start_node(domain, "qos_overrides./plan.subscription.durability:=transient_local")
    try:
        start = peer.node.get_clock().now().nanoseconds + int(60e9)
        plan_msg, markers = scenario_inputs(scenario, start)
        peer.plan_pub.publish(plan_msg)
        assert peer.spin_until(lambda: any(s.get("plan stamp") == stamp_text(start) for s in peer.status), 60.0,
                               every=lambda: peer.obstacles_pub.publish(markers))
        for _ in range(3):  # flood, stop in the middle of it, keep flooding while the node shuts down
            end = time.monotonic() + 0.3
            while time.monotonic() < end:
                peer.obstacles_pub.publish(markers)
        proc.send_signal(sig)
        end = time.monotonic() + 1.0
        while time.monotonic() < end and proc.poll() is None:
            peer.obstacles_pub.publish(markers)
        try:  # one signal only: a second one, after rclpy gave the default handler back, would kill it
            out, _ = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
        code = proc.returncode
    finally:
        if proc.poll() is None:
            proc.kill()
        peer.close()
    assert code == 0, out
    assert "Traceback" not in out and "internal error" not in out and "context" not in out, out


@pytest.mark.parametrize("delay", [0.2, 0.6])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_while_the_node_is_still_starting_is_a_quiet_clean_exit(sig, delay):
    """Ctrl-C or a launch shutdown within the first second (the node's imports, before rclpy installs its
    handlers): exit 0 and no traceback, as later on."""
    proc = _start_node(DOMAIN_ID + 8)
    try:
        time.sleep(delay)
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0 and "Traceback" not in out, (proc.returncode, out[-800:])


# A process that signals itself at a chosen point of node.run's start: while the node is being built (rclpy's
# handlers not in yet) or at the instant they go in. The process exits 3 if run() has not returned after 20 s.
_SIGNAL_AT = """
import os, signal, sys, threading
from paci_watchdog.ros import node
sig, where = int(sys.argv[1]), sys.argv[2]
built, install = node.PaciWatchdogNode.__init__, node.install_signal_handlers
def signalled(real):
    def call(*args, **kwargs):
        os.kill(os.getpid(), sig)
        return real(*args, **kwargs)
    return call
if where == "build":
    node.PaciWatchdogNode.__init__ = signalled(built)
else:
    node.install_signal_handlers = signalled(install)
threading.Timer(20.0, lambda: os._exit(3)).start()
node.main(["--ros-args", "-p", "publish_markers:=false"])
os._exit(0)
"""


@pytest.mark.parametrize("where", ["build", "install"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_while_the_node_is_built_ends_it_unspun_without_a_word(sig, where):
    """A signal after rclpy.init but before the spin (rclpy's handlers not in yet, or going in): recorded, and the
    node is destroyed without spinning: exit 0, nothing printed of an exception (a KeyboardInterrupt raised in an
    import printed 'Exception ignored' from importlib; a context shut down mid-build, 'Failed to publish')."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID + 9), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.run([sys.executable, "-c", _SIGNAL_AT, str(int(sig)), where], env=env, capture_output=True,
                          text=True, timeout=60)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, (proc.returncode, out[-800:])  # 3: still spinning 20 s after the signal
    for word in ("Traceback", "Exception ignored", "Failed to publish", "context is invalid"):
        assert word not in out, out[-800:]
