"""A live cell for replans and speed advice (issues 29 and 30): the installed `paci_watchdog` node over DDS
against a simulated controller and predictor (bench/live_scenarios_replan.py: scenarios, controller, truth).

Replan: a UR5 plan runs; mid-motion a plan whose first point lies 0.8-1.4 s ahead replaces it, and the
controller runs the approach from its moving state (as the Jazzy joint_trajectory_controller does);
/joint_states at 100 Hz carries positions and velocities; a hand is predicted from the switch on (SPHERE
snapshots every 0.1 s from the present on) where the moving approach goes, or away from it. Counted: executed
collisions for which the node's latest ~/at_risk_segments 0.3 s before contact is empty (misses), clear runs
(truth clear by more than 0.10 m) flagged at any time (false alarms), and runs where /diagnostics said ERROR
"not following the plan" while the robot followed exactly the approach the controller runs.
Closed loop: a person or a forearm crosses the arm's path when the plan at full speed would be there; with
advice the controller applies the node's ~/safe_speed_scale as a switching logic would (trajectory time
advances that factor per second; stopped at -1 or 0 and until the first advice on the plan), without it runs
at full speed; it publishes the factor applied on `speed_scaling` (std_msgs/Float64). Counted: executed
collisions with the advice applied and without it.
Truth: the simulated robot's actual motion (from the controller's recorded switch and rate changes) against
the obstacle's actual motion, exact distances with pinocchio/coal (bench/reference.py).

usage: .venv/bin/python -m bench.live_replan [--exe .venv/bin/paci_watchdog] [--parts replan advice]
           [--collide 10] [--clear 6] [--advice 6] [--seed 29] [--no-advice] [--warn 0.3] [--label latest]
           [--only NAME ...]  (a subset of the corpus by name: a miss re-run alone)
       (also `python bench/live_replan.py`; reinstall the node first:
        .venv/bin/python -m pip install -q --no-deps --force-reinstall .)
Writes bench/results/live_replan.json and live_advice.json (each run under its --label, others kept); exit 0
when the replan targets hold (0 misses, no 'not following' ERROR, false alarms <= 10 %).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a file: the repository root on the path, as `-m` has it
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import rclpy
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Int32MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from bench import live_scenarios_replan as scen
from bench import reference as ref
from bench.common import REPO, RESULTS, write

FRAME = "world"
NODE = "/paci_watchdog"
NOT_FOLLOWING = "not following the plan"
LEAD = 1.0  # s between a plan's publication and its stamp (its start)
SETTLE = 0.4  # s the robot stands at a run's start before its plan is sent
SETTLED = 0.3  # s after a run's first plan from which its verdicts count
MAX_FALSE_ALARMS = 0.10
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stamp(x: float) -> Time:
    s = int(np.floor(x))
    return Time(sec=s, nanosec=int(round((x - s) * 1e9)) % 1_000_000_000)


def duration(x: float) -> Duration:
    s = int(np.floor(x))
    return Duration(sec=s, nanosec=int(round((x - s) * 1e9)) % 1_000_000_000)


def trajectory(plan: dict, start: float) -> JointTrajectory:
    jt = JointTrajectory(joint_names=list(plan["joint_names"]))
    jt.header.stamp, jt.header.frame_id = stamp(start), FRAME
    for p in plan["points"]:
        jt.points.append(JointTrajectoryPoint(positions=[float(x) for x in p["positions"]],
                                              velocities=[float(x) for x in p.get("velocities", [])],
                                              accelerations=[float(x) for x in p.get("accelerations", [])],
                                              time_from_start=duration(p["t"])))
    return jt


def snapshot(obstacle: ref.Obstacle | None, t_now: float, t_end: float, start: float) -> MarkerArray:
    """The predictor: the obstacle from scenario time t_now to t_end every 0.1 s and at each of its own samples in
    between (None: an empty world). The samples are where the hand turns: a grid alone, linear between its
    points, cuts the turn short (r41_003: the grid 0.05 s either side of the apex put the hand 27 mm short of it,
    the executed motion clear by 23 mm of that prediction while it grazed the actual hand)."""
    out = MarkerArray()
    if obstacle is None:
        return out
    grid = np.arange(t_now, t_end + 1e-9, 0.1)
    knots = obstacle.times[(obstacle.times > t_now) & (obstacle.times < t_end)]
    knots = knots[np.abs(knots[:, None] - grid[None, :]).min(axis=1, initial=np.inf) > 1e-6]
    times = np.sort(np.concatenate([grid, knots]))
    _, centres, semi = obstacle.at(times)
    for k, (t, c, s) in enumerate(zip(times, centres, semi, strict=True)):
        m = Marker(type=Marker.SPHERE, action=Marker.ADD, ns=obstacle.id, id=k, text="growth_rate=0.0")
        m.header.stamp, m.header.frame_id = stamp(start + t), FRAME
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in c)
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = (float(2 * v) for v in s)
        m.color.a = 1.0
        out.markers.append(m)
    return out


class Cell:
    """The simulated controller's and predictor's side of the DDS domain, recording the node's outputs."""

    def __init__(self, domain: int) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("live_replan_cell", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        n = self.node
        self.plan = n.create_publisher(JointTrajectory, "/plan", QoSProfile(depth=5,
                                                                            reliability=ReliabilityPolicy.RELIABLE))
        self.obstacles = n.create_publisher(MarkerArray, "/obstacles", qos_profile_sensor_data)
        self.joint_states = n.create_publisher(JointState, "/joint_states", qos_profile_sensor_data)
        self.speed = n.create_publisher(Float64, "/speed_scaling", LATCHED)
        self.at_risk: list[tuple[float, list[int]]] = []
        self.diagnostics: list[tuple[float, int, str, dict]] = []
        self.advice: list[tuple[float, float]] = []
        n.create_subscription(Int32MultiArray, f"{NODE}/at_risk_segments",
                              lambda m: self.at_risk.append((time.time(), list(m.data))),  # type: ignore[attr-defined]
                              LATCHED)
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, RELIABLE)
        # VOLATILE: matches a latched publisher too, and a value latched by an earlier run is never taken
        n.create_subscription(Float64, f"{NODE}/safe_speed_scale",
                              lambda m: self.advice.append((time.time(), float(m.data))),  # type: ignore[attr-defined]
                              RELIABLE)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name.startswith("paci_watchdog"):
                level = s.level if isinstance(s.level, int) else ord(s.level)
                self.diagnostics.append((time.time(), level, s.message, {v.key: v.value for v in s.values}))

    def spin(self, seconds: float) -> None:
        end = time.time() + seconds
        while time.time() < end:
            self.executor.spin_once(timeout_sec=0.002)

    def publish_state(self, t_wall: float, p: np.ndarray, v: np.ndarray) -> None:
        js = JointState(name=list(scen.JOINTS), position=[float(x) for x in p], velocity=[float(x) for x in v])
        js.header.stamp = stamp(t_wall)
        self.joint_states.publish(js)

    def settle(self, q: np.ndarray, seconds: float) -> None:
        """The robot standing at q (the next run's start) in an empty world, before that run's plan is sent: the
        node sees the jump from the last run's end under the old plan, not under the new one."""
        end = time.time() + seconds
        next_js = next_obs = time.time()
        while (now := time.time()) < end:
            if now >= next_js:
                self.publish_state(now, q, np.zeros_like(q))
                next_js += 0.01
            if now >= next_obs:
                self.obstacles.publish(MarkerArray())
                next_obs += 0.1
            self.executor.spin_once(timeout_sec=0.002)

    def clear(self) -> None:
        self.obstacles.publish(MarkerArray(markers=[Marker(action=Marker.DELETEALL)]))

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def start_node(exe: str, domain: int, log: Path) -> subprocess.Popen:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    args = [exe, "--ros-args", "-p", "robot_model:=ur5", "-p", "uncertainty_growth_rate:=0.0",
            "-p", "publish_markers:=false", "-p", "speed_advice:=true"]
    return subprocess.Popen(args, env=env, stdout=log.open("w"), stderr=subprocess.STDOUT, text=True)


def wait_ready(cell: Cell, proc: subprocess.Popen, timeout: float) -> str:
    """Until the node hears every input and says its compiled check runs (else: why not, after timeout)."""
    end = time.time() + timeout
    while time.time() < end and proc.poll() is None:
        cell.spin(0.1)
        cell.obstacles.publish(MarkerArray())
        heard = min(p.get_subscription_count() for p in (cell.plan, cell.obstacles, cell.joint_states))
        checks = [d[3].get("check", "") for d in cell.diagnostics]
        if heard and checks and checks[-1] == "compiled":
            return "ready"
    return "node exited" if proc.poll() is not None else f"not ready after {timeout:.0f} s"


def statuses(cell: Cell, t0: float, t1: float) -> list[str]:
    """The distinct diagnostics (level: message) in wall interval [t0, t1], in order of their first arrival."""
    seen: dict[str, None] = {}
    for w, level, message, _ in cell.diagnostics:
        if t0 <= w <= t1:
            seen.setdefault(f"{('OK', 'WARN', 'ERROR', 'STALE')[min(level, 3)]}: {message[:160]}", None)
    return list(seen)


def errors_in(cell: Cell, t0: float, t1: float) -> tuple[bool, list[str], bool]:
    """In wall interval [t0, t1]: a 'not following the plan' ERROR, the other ERROR messages, a WARN."""
    window = [d for d in cell.diagnostics if t0 <= d[0] <= t1]
    following = any(d[1] == 2 and NOT_FOLLOWING in d[2] for d in window)
    others = sorted({d[2][:120] for d in window if d[1] == 2 and NOT_FOLLOWING not in d[2]})
    return following, others, any(d[1] == 1 for d in window)


def run_replan(cell: Cell, robot: ref.Robot, scn: dict, warn: float) -> dict:
    """One replan run; its row: the truth of what was executed and what the node said."""
    ctl = scen.Controller(scen.spline_of(scn["plan_a"]["points"]))
    hand = ref.obstacle_of(scn["obstacles"][0])
    ts, t_end = scn["switch_time"], scn["end_time"]
    cell.settle(ctl.state(-1.0)[0], SETTLE)
    cell.at_risk.clear()
    cell.diagnostics.clear()
    start = time.time() + LEAD
    cell.plan.publish(trajectory(scn["plan_a"], start))
    judged_from = start - LEAD + SETTLED  # the node has taken the plan (and left the last run's)
    received = None
    next_js = next_obs = time.time()
    while (now := time.time()) - start <= t_end:
        t = now - start
        if received is None and t >= ts:
            ctl.replace(t, scn["plan_b"]["points"], ts)
            cell.plan.publish(trajectory(scn["plan_b"], start + ts))
            received, next_obs = t, now
        if now >= next_js:
            p, v, _ = ctl.state(t)
            cell.publish_state(now, p, v)
            next_js += 0.01
        if now >= next_obs:
            cell.obstacles.publish(snapshot(hand if received is not None else None, t, t_end, start))
            next_obs += 0.1
        cell.executor.spin_once(timeout_sec=0.002)
    cell.spin(0.1)
    truth = scen.replan_truth(robot, scn, received)
    following, others, warned = errors_in(cell, start + (received or ts), start + t_end + 0.1)
    row = {"name": scn["name"], "quintic": scn["quintic"], "switch_s": round(received or ts, 4),
           "approach_deviation_rad": scn["approach_deviation_rad"], "truth": truth,
           "collides_if_at_rest": scn["truth_if_at_rest"]["collision"], "not_following_error": following,
           "other_errors": others, "warn_seen": warned,
           "diagnostics": statuses(cell, start - LEAD, start + t_end + 0.1)}
    if truth["collision"]:
        at = start + truth["first_collision_time"] - warn
        before = [d for w, d in cell.at_risk if w <= at]
        row["verdict_at_warn_time"] = before[-1] if before else None
        row["missed"] = not before or not before[-1]
        flagged = [w for w, d in cell.at_risk if d and w >= start + (received or ts)]
        row["warning_lead_s"] = round(start + truth["first_collision_time"] - flagged[0], 3) if flagged else None
    elif truth["min_distance"] > scen.CLEAR_MARGIN:
        row["false_alarm"] = any(d for w, d in cell.at_risk if w >= judged_from)
        row["flagged_before_switch"] = any(d for w, d in cell.at_risk if judged_from <= w < start + ts)
    row["errors_before_switch"] = errors_in(cell, judged_from, start + ts)[1]
    cell.clear()
    return row


def advice_value(cell: Cell, since: float) -> float | None:
    fresh = [a for w, a in cell.advice if w >= since]
    return fresh[-1] if fresh else None


def run_advice(cell: Cell, robot: ref.Robot, scn: dict, apply: bool) -> dict:
    """One closed-loop run (apply: the controller follows ~/safe_speed_scale; else full speed)."""
    spline = scen.spline_of(scn["plan"]["points"])
    ctl = scen.Controller(spline, rate=0.0 if apply else 1.0)  # with advice: stopped until the first advice
    crosser = ref.obstacle_of(scn["obstacles"][0])
    w1 = float(spline.ends[-1])
    t_cap = min(w1 / 0.25, 2 * w1 + 2.0)
    cell.settle(ctl.state(-1.0)[0], SETTLE)
    cell.at_risk.clear()
    cell.diagnostics.clear()
    start = time.time() + LEAD
    cell.plan.publish(trajectory(scn["plan"], start))
    since = time.time() + 0.05  # advice from this plan on (the node re-checks within 50 ms of it)
    seen: list[float] = []
    next_js = next_obs = next_speed = time.time()
    while (now := time.time()) - start <= t_cap and not ctl.done(now - start):
        t = now - start
        value = advice_value(cell, since)
        if value is not None and (not seen or seen[-1] != value):
            seen.append(value)
        if apply and value is not None and min(max(value, 0.0), 1.0) != ctl.rate:
            ctl.set_rate(t, min(max(value, 0.0), 1.0))
            next_speed = now  # the factor applied goes out at once, then every 0.1 s
        if now >= next_js:
            p, v, _ = ctl.state(t)
            cell.publish_state(now, p, v)
            next_js += 0.01
        if now >= next_speed:
            cell.speed.publish(Float64(data=float(ctl.rate)))
            next_speed += 0.1
        if now >= next_obs:
            shown = crosser if t >= scn["appears_at"] else None
            cell.obstacles.publish(snapshot(shown, t, t_cap + 1.0, start))
            next_obs += 0.1
        cell.executor.spin_once(timeout_sec=0.002)
    t_stop = time.time() - start
    wall = scen.steps(scn["appears_at"], min(t_stop, t_cap))
    truth = scen.executed(robot, spline.positions(ctl.taus(wall)), wall, scn["obstacles"][0])
    rates = [round(r, 3) for _, _, r in ctl.changes]
    following, others, _ = errors_in(cell, start - LEAD, start + t_stop)
    cell.clear()
    cell.speed.publish(Float64(data=1.0))
    return {"name": scn["name"], "applied": apply, "truth": truth, "completed": ctl.done(t_stop),
            "run_s": round(t_stop, 2), "advice_seen": seen, "rates_applied": rates,
            "offline_safe_speed_scale": scn["safe_speed_scale"], "not_following_error": following,
            "other_errors": others, "diagnostics": statuses(cell, start - LEAD, start + t_stop)}


def revision() -> dict:
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True).stdout.strip()

    changed = [line[3:] for line in git("status", "--porcelain", "--", "paci_watchdog").splitlines() if line]
    return {"commit": git("rev-parse", "HEAD"), "package_files_uncommitted": changed,
            "note": "the node installed from the working tree" + (" (with uncommitted changes to the package)"
                                                                  if changed else "")}


def plain(value: object) -> object:
    """JSON-ready: numpy scalars as Python numbers, through dicts and lists."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    return value.item() if isinstance(value, np.generic) else value


def save(name: str, label: str, run: dict) -> Path:
    """bench/results/NAME.json with this run under `label`; the other labels' runs kept."""
    path = RESULTS / f"{name}.json"
    runs = json.loads(path.read_text()).get("runs", {}) if path.exists() else {}
    runs[label] = plain(run)
    return write(name, {"runs": runs})


def replan_summary(rows: list[dict]) -> dict:
    col = [r for r in rows if r["truth"]["collision"]]
    clear = [r for r in rows if "false_alarm" in r]
    fa = sum(r["false_alarm"] for r in clear)
    summary = {"runs": len(rows), "collisions": len(col), "misses": sum(r["missed"] for r in col),
               "clear": len(clear), "false_alarms": fa, "false_alarm_rate": fa / len(clear) if clear else None,
               "not_following_errors": sum(r["not_following_error"] for r in rows),
               "not_following_errors_in_collision_runs": sum(r["not_following_error"] for r in col),
               "not_following_errors_in_clear_runs": sum(r["not_following_error"] for r in clear),
               "runs_with_other_errors": sum(bool(r["other_errors"]) for r in rows),
               "collisions_warned_only_by_not_following_error": sum(
                   (not r["missed"]) and r["not_following_error"] and not r["warn_seen"] for r in col)}
    summary["targets_met"] = (summary["misses"] == 0 and summary["not_following_errors"] == 0
                              and (summary["false_alarm_rate"] or 0.0) <= MAX_FALSE_ALARMS)
    return summary


def print_replan(rows: list[dict], summary: dict) -> None:
    print(f"{'scenario':<34} {'dev(rad)':>8} {'truth':>16} {'node':>22} {'ERROR not following':>19}")
    for r in rows:
        truth = (f"hit at {r['truth']['first_collision_time']:.2f}" if r["truth"]["collision"]
                 else f"clear {r['truth']['min_distance']:.2f} m")
        node = ("MISSED" if r.get("missed") else f"warned {r['warning_lead_s']} s ahead") if "missed" in r else (
            "FALSE ALARM" if r.get("false_alarm") else "clear" if "false_alarm" in r else "(near miss)")
        print(f"{r['name']:<34} {r['approach_deviation_rad']:>8.3f} {truth:>16} {node:>22} "
              f"{'yes' if r['not_following_error'] else 'no':>19}")
    s = summary
    print(f"replan: misses {s['misses']}/{s['collisions']} (target 0), false alarms {s['false_alarms']}/{s['clear']} "
          f"(target <= 10 %), 'not following the plan' ERROR in {s['not_following_errors']}/{s['runs']} runs "
          f"(target 0); collisions warned only by that ERROR: {s['collisions_warned_only_by_not_following_error']}")


def advice_summary(rows: list[dict]) -> dict:
    out = {}
    for applied in (True, False):
        group = [r for r in rows if r["applied"] == applied]
        if group:
            some_clear = [r for r in group if r["offline_safe_speed_scale"] >= 0.0]
            out["with_advice" if applied else "without_advice"] = {
                "runs": len(group), "executed_collisions": sum(r["truth"]["collision"] for r in group),
                "executed_collisions_where_some_scale_was_clear": sum(r["truth"]["collision"] for r in some_clear),
                "completed": sum(r["completed"] for r in group),
                "not_following_errors": sum(r["not_following_error"] for r in group)}
    return out


def print_advice(rows: list[dict], summary: dict) -> None:
    print(f"{'scenario':<28} {'advice':>7} {'offline safe':>12} {'truth':>18} {'done':>5} {'advice seen':<30}")
    for r in rows:
        truth = (f"hit at {r['truth']['first_collision_time']:.2f}" if r["truth"]["collision"]
                 else f"clear {r['truth']['min_distance']:.2f} m")
        print(f"{r['name']:<28} {'on' if r['applied'] else 'off':>7} {r['offline_safe_speed_scale']:>12} "
              f"{truth:>18} {'yes' if r['completed'] else 'no':>5} {r['advice_seen'][:8]!s:<30}")
    for key, s in summary.items():
        print(f"closed loop {key.replace('_', ' ')}: executed collisions {s['executed_collisions']}/{s['runs']}, "
              f"completed {s['completed']}/{s['runs']}")


def corpus(args: argparse.Namespace) -> dict[str, list[dict]]:
    """The generated scenarios, cached in out/live_replan by seed, counts and the generator's source."""
    source = hashlib.sha1(Path(scen.__file__).read_bytes()).hexdigest()[:8]
    key = f"seed{args.seed}_c{args.collide}_k{args.clear}_a{args.advice}_{source}"
    path = REPO / "out" / "live_replan" / f"{key}.json"
    if path.exists():
        return json.loads(path.read_text())
    began = time.time()
    made = scen.corpus(args.collide, args.clear, args.advice, args.seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(made))
    print(f"generated {len(made['replan'])} replan and {len(made['advice'])} advice scenarios "
          f"({time.time() - began:.0f} s) -> {path}")
    return made


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--exe", default=str(REPO / ".venv" / "bin" / "paci_watchdog"))
    ap.add_argument("--parts", nargs="+", choices=["replan", "advice"], default=["replan", "advice"])
    ap.add_argument("--collide", type=int, default=10)
    ap.add_argument("--clear", type=int, default=6)
    ap.add_argument("--advice", type=int, default=6)
    ap.add_argument("--seed", type=int, default=29)
    ap.add_argument("--warn", type=float, default=0.3)
    ap.add_argument("--no-advice", action="store_true", help="closed loop without the advice applied only")
    ap.add_argument("--label", default="latest", help="the run's key in the results files (e.g. before, after)")
    ap.add_argument("--budget", type=float, default=240.0, help="s: no new run starts after this")
    ap.add_argument("--only", nargs="+", default=None, metavar="NAME",
                    help="run only these scenarios of the corpus (by name), e.g. to re-run a miss")
    args = ap.parse_args()
    made = corpus(args)
    if args.only:
        made = {part: [s for s in made[part] if s["name"] in args.only] for part in made}
        if not any(made.values()):
            sys.exit(f"no scenario named {' '.join(args.only)} in the corpus")
    robot = ref.load_robot("ur5")
    domain = random.Random().randint(201, 230)  # apart from bench.common (150-200) and the tests
    log = Path(tempfile.gettempdir()) / f"live_replan_node_{domain}.log"
    began = time.time()
    proc = start_node(args.exe, domain, log)
    cell = Cell(domain)
    code = 0
    try:
        state = wait_ready(cell, proc, 90.0)
        if state != "ready":
            print(f"the node is {state} (log: {log})")
            sys.exit(1)
        meta = {**revision(), "when": time.strftime("%Y-%m-%dT%H:%M:%S"), "command": " ".join(sys.argv),
                "exe": args.exe, "seed": args.seed, "warn_s": args.warn,
                "node_parameters": ["robot_model:=ur5", "uncertainty_growth_rate:=0.0", "publish_markers:=false",
                                    "speed_advice:=true"]}
        rows: list[dict] = []
        if "replan" in args.parts:
            for scn in made["replan"]:
                if time.time() - began > args.budget:
                    print(f"budget of {args.budget:.0f} s spent: {len(made['replan']) - len(rows)} replans not run")
                    break
                rows.append(run_replan(cell, robot, scn, args.warn))
            summary = replan_summary(rows)
            print_replan(rows, summary)
            path = save("live_replan", args.label, {**meta, "summary": summary, "scenarios": rows})
            print(f"written {path}")
            code = 0 if summary["targets_met"] else 1
        if "advice" in args.parts:
            cell.spin(0.5)
            advising = bool(cell.advice) or cell.node.count_publishers(f"{NODE}/safe_speed_scale") > 0
            modes = [False] if args.no_advice else [True, False]
            skipped = None
            if True in modes and not advising:
                skipped = (f"the node publishes no {NODE}/safe_speed_scale (no publisher, no message): the closed "
                           "loop with advice is skipped, the runs without advice only")
                print(skipped)
                modes = [False]
            rows = []
            for scn in made["advice"]:
                for apply in modes:
                    if time.time() - began > args.budget:
                        break
                    rows.append(run_advice(cell, robot, scn, apply))
            summary = advice_summary(rows)
            print_advice(rows, summary)
            path = save("live_advice", args.label, {**meta, "advice_skipped": skipped, "summary": summary,
                                                    "scenarios": rows})
            print(f"written {path}")
    finally:
        cell.close()
        alive = proc.poll() is None
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
        print(f"node alive at the end: {alive}; {time.time() - began:.0f} s; node log {log}")
    sys.exit(code)


if __name__ == "__main__":
    main()
