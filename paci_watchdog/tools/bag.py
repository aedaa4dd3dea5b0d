"""rosbag2 bags (sqlite3 and MCAP) with the `rosbags` library: scenario -> bag, and offline replay.

Replay runs the very session the node runs (`WatchdogSession`), fed exactly as the node feeds it
(the same calls: plans, predictions and robot_description judged on arrival, joint_states stored
only), stepping by the bag's own timestamps: deterministic, no wall clock, no ROS graph. Messages
are read with rosbags' Jazzy typestore (the session takes its message objects as they are: same
field names as rclpy's) and written through rosbags' CDR serialisation of the node's own messages.

A scenario bag is what a live cell records: a controller executing the plan as the scenario's
`execution` block says (/joint_states at 100 Hz) and a predictor sending a snapshot every 0.1 s
predicting every obstacle from that instant on.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import sqlite3
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from paci_watchdog.core.errors import InputError, cannot_write
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.obstacles import ObstaclePrediction
from paci_watchdog.ros import build
from paci_watchdog.ros.cdr import jazzy_typestore
from paci_watchdog.ros.decode import Edge, ament_package_dirs
from paci_watchdog.session.records import Undecodable
from paci_watchdog.session.session import SessionConfig, WatchdogSession, initial_robot
from paci_watchdog.tools.scenario import Execution

PLAN_TYPE = "trajectory_msgs/msg/JointTrajectory"
OBSTACLES_TYPE = "visualization_msgs/msg/MarkerArray"
DESCRIPTION_TYPE = "std_msgs/msg/String"
JOINT_STATES_TYPE = "sensor_msgs/msg/JointState"
PATH_TYPE = "nav_msgs/msg/Path"
SPEED_SCALING_TYPE = "std_msgs/msg/Float64"  # the factor the controller applies (session/advice.py)
MAX_LEAD = 3600.0  # s: scenario-to-bag's longest lead and snapshot period
MIN_SNAPSHOT_PERIOD = 1e-3  # s: a predictor at 1 kHz
MAX_BAG_MESSAGES = 5_000_000  # a scenario bag's messages: beyond it the plan or execution block is unreasonable
MAX_TIMER_TICKS = 1_000_000  # simulated re-check timer ticks per replay (14 h of bag at the default 20 Hz)
OUTPUTS = {  # output name (as WatchdogSession.outputs) -> topic at the root namespace and type
    "at_risk_segments": ("/paci_watchdog/at_risk_segments", "std_msgs/msg/Int32MultiArray"),
    "time_to_collision": ("/paci_watchdog/time_to_collision", "std_msgs/msg/Float64"),
    "min_separation": ("/paci_watchdog/min_separation", "std_msgs/msg/Float64"),
    "safe_speed_scale": ("/paci_watchdog/safe_speed_scale", "std_msgs/msg/Float64"),
    "markers": ("/paci_watchdog/markers", "visualization_msgs/msg/MarkerArray"),
    "diagnostics": ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
}
OUTPUT_TOPICS = dict(OUTPUTS.values())  # topic -> type, as `ros2 bag record` would name them
BAG_EPOCH_NS = 1_700_000_000 * 1_000_000_000  # scenario bags start here: deterministic files
# Offsets (ns after BAG_EPOCH_NS) of each stream's first message. They keep the streams' stamps apart
# (joint_states end in 2 ms, snapshots in 5 ms): the order of the messages never rests on a tie, and
# the robot's state and a snapshot are in before the plan arrives, as in a running cell.
DESCRIPTION_AT_NS, JOINT_STATES_AT_NS, OBSTACLES_AT_NS, PLAN_AT_NS = 0, 2_000_000, 5_000_000, 10_000_000
JOINT_STATES_PERIOD = 0.01  # s: 100 Hz, a joint_state_broadcaster's usual rate
PREDICTION_STEP = 0.1  # s between the predicted steps of one snapshot
SHORT_HORIZON = 1.0  # s: a prediction whose samples span less keeps its own horizon length
# the diagnostics' keys that describe the timing model of a check (WatchdogSession._timing)
TIMING_KEYS = ("timing", "progress (s)", "progress rate", "tracking error", "lag behind schedule (s)")


WRITE_ERRORS = (OSError, sqlite3.Error)  # a path the OS refuses, a full disk, a file system gone read-only


def _new_bag(path: Path, storage: str):
    """A new bag opened for writing at `path`: one that exists is refused (never overwritten), and one the OS
    refuses is bad input naming `path` and the reason, not the input the bag was to be written from."""
    from rosbags.rosbag2 import Writer

    if path.exists():
        raise InputError(f"{path} already exists: choose a new bag path")
    writer = Writer(path, version=9, storage_plugin=_storage(storage))
    try:
        writer.open()
    except WRITE_ERRORS as exc:
        raise cannot_write(path, exc) from exc
    return writer


def _storage(name: str):
    from rosbags.rosbag2 import StoragePlugin

    try:
        return {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[name]
    except KeyError:
        raise InputError(f"unknown bag storage '{name}': use mcap or sqlite3") from None


_DTYPES = {"double": "float64", "float": "float32", "int8": "int8", "uint8": "uint8", "int16": "int16",
           "uint16": "uint16", "int32": "int32", "uint32": "uint32", "int64": "int64", "uint64": "uint64",
           "octet": "uint8", "char": "uint8", "boolean": "bool"}


def to_rosbags(msg, store=None):
    """An rclpy message as the rosbags typestore's message (same fields), for rosbags' CDR writer.

    rclpy's serialize_message, as shipped in these wheels, leaves trailing bytes that rosbags' strict
    reader rejects; writing through rosbags keeps our bags readable by both.
    """
    import numpy as np

    store = store or jazzy_typestore()
    package = type(msg).__module__.split(".")[0]
    cls = store.types[f"{package}/msg/{type(msg).__name__}"]
    values: dict[str, object] = {}
    for name, kind in msg.get_fields_and_field_types().items():
        value = getattr(msg, name)
        if kind.startswith("sequence<") or kind.endswith("]"):
            inner = kind[len("sequence<"):-1] if kind.startswith("sequence<") else kind[: kind.index("[")]
            inner = inner.split("<")[0]
            if inner in _DTYPES:
                values[name] = np.asarray(value, dtype=_DTYPES[inner])
            elif inner in ("string", "wstring"):
                values[name] = list(value)
            else:
                values[name] = [to_rosbags(v, store) for v in value]
        elif "/" in kind:
            values[name] = to_rosbags(value, store)
        elif kind == "octet" and isinstance(value, (bytes, bytearray)):
            values[name] = int.from_bytes(value, "little")
        else:
            values[name] = value
    return cls(**values)


def _serialize(msg) -> bytes:
    """CDR bytes of an rclpy message, through rosbags (see to_rosbags)."""
    store = jazzy_typestore()
    package = type(msg).__module__.split(".")[0]
    return bytes(store.serialize_cdr(to_rosbags(msg, store), f"{package}/msg/{type(msg).__name__}"))


# ------------------------------------------------------------ scenario -> bag
def executed_positions(scenario, times: np.ndarray) -> np.ndarray:
    """(T, J) positions (plan joint order) of the executing robot at plan-clock wall times: q(tau(t)).

    tau from the scenario's execution block (none: on time, speed 1); before the window starts the
    robot stands at its start state (the approach's start, else point 0: positions_at holds it)."""
    plan = scenario.plan
    tau = (scenario.execution or Execution()).plan_time(times, plan.window)
    return plan.positions_at(tau)[:, [scenario.robot.idx_q[n] for n in plan.joint_names]]


def executed_end(scenario) -> float:
    """When the executed window ends (plan clock, s)."""
    return (scenario.execution or Execution()).end(scenario.plan.window)


def predicted_from(obstacles: list[ObstaclePrediction], t_now: float, t_end: float,
                   step: float = PREDICTION_STEP) -> list[ObstaclePrediction]:
    """What a live predictor sends at t_now: every obstacle predicted from t_now on, every `step` s.

    A short prediction (samples spanning < SHORT_HORIZON) keeps its own horizon length; any other runs
    to t_end. Centres and extents come from the prediction itself (held outside its samples). Growth
    already accrued by t_now is put into the extents, so the receiver, counting growth from the
    snapshot's first step, sees at least the obstacle's own size at every step."""
    out = []
    for ob in obstacles:
        span = float(ob.times[-1] - ob.times[0])
        horizon = span if span < SHORT_HORIZON else max(t_end - t_now, 0.0)
        steps = t_now + step * np.arange(int(np.floor(horizon / step + 1e-9)) + 1)
        accrued = 2.0 * ob.growth_rate * max(t_now - float(ob.times[0]), 0.0)  # on the full extents
        out.append(ObstaclePrediction(ob.id, ob.width, ob.height, ob.depth, steps, ob.centre(steps),
                                      ob.growth_rate, ob.roll, ob.extents_at(steps) + accrued))
    return out


def _joint_state(names: list[str], positions: np.ndarray, stamp: int):
    from sensor_msgs.msg import JointState

    msg = JointState(name=names, position=[float(v) for v in positions])
    msg.header.stamp = build.to_stamp(stamp)
    return msg


def scenario_to_bag(scenario, out: str, storage: str = "mcap", lead: float = 1.0, snapshot_period: float = 0.1,
                    with_robot_description: bool = True, joint_states: bool = True,
                    joint_states_topic: str = "/joint_states") -> int:
    """Write a scenario as a live cell records it; returns the number of messages.

    Plan clock 0 (the plan's header.stamp) is `lead` s after the bag starts. /robot_description first
    (optional); /joint_states every 10 ms from the bag's start (the robot standing at its start state,
    then executing per the scenario's execution block); /obstacles every `snapshot_period` s, each
    predicting from its own time on (predicted_from); /plan with its velocities and accelerations
    after the first state and snapshot. Both streams run until the executed window ends.
    """
    path = Path(out)
    if not (0.0 <= lead <= MAX_LEAD and MIN_SNAPSHOT_PERIOD <= snapshot_period <= MAX_LEAD):  # NaN fails
        raise InputError(f"scenario-to-bag needs lead in [0, {MAX_LEAD:g}] s and snapshot_period in "
                         f"[{MIN_SNAPSHOT_PERIOD:g}, {MAX_LEAD:g}] s, got {lead}, {snapshot_period}")
    span = lead + executed_end(scenario)
    count = span / JOINT_STATES_PERIOD * joint_states + span / snapshot_period
    if not count <= MAX_BAG_MESSAGES:
        raise InputError(f"scenario-to-bag would write about {count:.3g} messages over {span:.3g} s (at most "
                         f"{MAX_BAG_MESSAGES}): shorten the plan or the execution block, or lengthen snapshot_period")
    writer = _new_bag(path, storage)
    try:
        count = _write_scenario_bag(scenario, writer, lead, snapshot_period, with_robot_description, joint_states,
                                    joint_states_topic)
        writer.close()
        return count
    except BaseException as exc:
        with contextlib.suppress(Exception):
            writer.abort()
        if path.exists():  # never leave a half-written bag behind
            shutil.rmtree(path, ignore_errors=True)
        if isinstance(exc, WRITE_ERRORS):
            raise cannot_write(path, exc) from exc
        raise


def _offered_qos(reliable: bool, latched: bool = False):
    """A publisher's QoS as rosbag2 records it (metadata offered_qos_profiles): `ros2 bag play` publishes with
    it. Without one it plays every topic RELIABLE and VOLATILE, which the node's TRANSIENT_LOCAL
    robot_description subscription cannot match (the node then fails safe: a publisher it cannot hear)."""
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    default = QosTime(0, 0)  # rmw's "unspecified": infinite deadline, lifespan and lease
    return Qos(QosHistory.KEEP_LAST, 1 if latched else 10,
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE, default, default,
               QosLiveliness.AUTOMATIC, default, False)


def _write_scenario_bag(scenario, writer, lead: float, snapshot_period: float, with_robot_description: bool,
                        joint_states: bool, joint_states_topic: str) -> int:
    """scenario_to_bag's messages, into a bag just opened (the caller closes it)."""
    from std_msgs.msg import String

    store = jazzy_typestore()
    plan = scenario.plan
    start = BAG_EPOCH_NS + int(round(lead * 1e9))
    end = start + int(round(executed_end(scenario) * 1e9))

    def stamps(first: int, period: float) -> np.ndarray:  # ns, from the first until the window ends
        return np.arange(BAG_EPOCH_NS + first, end + 1, int(round(period * 1e9)), dtype=np.int64)

    def plan_time(ns: np.ndarray | int) -> np.ndarray:
        return (np.asarray(ns, dtype=np.int64) - start) * 1e-9

    messages: list[tuple[int, Any, bytes]] = []  # (stamp, connection, data), written in time order
    if with_robot_description and scenario.robot.urdf_xml:  # latched, as robot_state_publisher offers it
        conn = writer.add_connection("/robot_description", DESCRIPTION_TYPE, typestore=store,
                                     offered_qos_profiles=[_offered_qos(reliable=True, latched=True)])
        messages.append((BAG_EPOCH_NS + DESCRIPTION_AT_NS, conn, _serialize(String(data=scenario.robot.urdf_xml))))
    conn = writer.add_connection("/plan", PLAN_TYPE, typestore=store,
                                 offered_qos_profiles=[_offered_qos(reliable=True)])
    messages.append((BAG_EPOCH_NS + PLAN_AT_NS, conn, _serialize(build.plan_to_msg(plan, start))))
    if joint_states:
        conn = writer.add_connection(joint_states_topic, JOINT_STATES_TYPE, typestore=store,
                                 offered_qos_profiles=[_offered_qos(reliable=True)])
        times = stamps(JOINT_STATES_AT_NS, JOINT_STATES_PERIOD)
        names = list(plan.joint_names)
        for stamp, q in zip(times, executed_positions(scenario, plan_time(times)), strict=True):
            messages.append((int(stamp), conn, _serialize(_joint_state(names, q, int(stamp)))))
    conn = writer.add_connection("/obstacles", OBSTACLES_TYPE, typestore=store,
                                 offered_qos_profiles=[_offered_qos(reliable=False)])
    t_end = executed_end(scenario)
    for stamp in stamps(OBSTACLES_AT_NS, snapshot_period):
        snapshot = predicted_from(scenario.obstacles, float(plan_time(stamp)), t_end)
        messages.append((int(stamp), conn, _serialize(build.obstacles_to_markers(snapshot, start))))
    messages.sort(key=lambda m: m[0])
    for stamp, conn, data in messages:
        writer.write(conn, stamp, data)
    return len(messages)


# --------------------------------------------------------------------- replay
@dataclass
class ReplayVerdict:
    stamp_ns: int
    plan_index: int
    level: int
    message: str
    at_risk_segments: list[int]
    time_to_collision: float
    min_separation: float
    obstacles: list[dict] = field(default_factory=list)
    judged: tuple = ()  # (robot, plan, predictions) behind the verdict, for pictures; not in the JSON
    values: dict[str, str] = field(default_factory=dict)  # the diagnostics' key-values of the verdict
    trigger: str = ""  # what the node judged on: plan, obstacles, path TOPIC, robot_description, joint_states,
    # speed_scaling, timer
    checked: bool = False  # the plan was checked against the predictions (not: waiting, finished, failed safe)

    @property
    def timing(self) -> dict[str, str]:
        """The timing model behind the verdict, as the diagnostics say it (nominal or measured, progress)."""
        return {k: self.values[k] for k in TIMING_KEYS if k in self.values}

    def to_json(self) -> dict:
        def num(v: float) -> float | None:
            return None if v is None or not math.isfinite(v) else round(float(v), 6)

        return {"stamp_ns": self.stamp_ns, "plan_index": self.plan_index, "trigger": self.trigger,
                "status": {0: "OK", 1: "WARN", 2: "ERROR"}[self.level], "message": self.message,
                "at_risk_segments": self.at_risk_segments, "time_to_collision": num(self.time_to_collision),
                "min_separation": num(self.min_separation), "timing": self.timing, "obstacles": self.obstacles}


def played_topic(name: str) -> str:
    """A bag's topic as `ros2 bag play` publishes it, so as the node hears it: `ros2 bag record` stores resolved
    names, and a relative one (`joint_states`, from a hand-written bag) resolves in the player's root namespace."""
    return name if name.startswith("/") else "/" + name


def _open(path: str):
    from rosbags.rosbag2 import Reader

    if not Path(path).exists():
        raise InputError(f"bag not found: {path}")
    if Path(path).is_dir() and not (Path(path) / "metadata.yaml").is_file():  # rosbags: "Expected metadata file"
        raise InputError(f"bag {path}: the folder has no metadata.yaml, which a rosbag2 bag folder holds "
                         "(`ros2 bag reindex` rebuilds it from the bag's files)")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # rosbags raises several types for broken bags
        raise InputError(f"cannot open bag {path}: {exc}") from exc
    try:
        for file in [Path(path)] if Path(path).is_file() else sorted(Path(path).glob("*.db3")):
            _check_sqlite_size(file)
    except InputError:
        reader.close()
        raise
    return reader


SQLITE_MAGIC = b"SQLite format 3\x00"


def _check_sqlite_size(file: Path) -> None:
    """An SQLite file shorter than its header says is cut short: sqlite still reads it as long as the
    pages a query needs are there, so the cut would go unnoticed (pages: bytes 16-17, 1 meaning 65536;
    their count: bytes 28-31, valid when bytes 24-27 match 92-95)."""
    with open(file, "rb") as handle:
        header = handle.read(100)
    if len(header) < 100 or not header.startswith(SQLITE_MAGIC) or header[24:28] != header[92:96]:
        return
    page = int.from_bytes(header[16:18], "big")
    expected = (65536 if page == 1 else page) * int.from_bytes(header[28:32], "big")
    size = Path(file).stat().st_size
    if size < expected:
        raise InputError(f"bag file {file} is truncated: {size} bytes of the {expected} its header gives")


def replay(path: str, robot: RobotModel | None, config: SessionConfig, plan_topic: str = "/plan",
           obstacles_topic: str = "/obstacles", description_topic: str = "/robot_description",
           out: str | None = None, storage: str = "mcap",
           joint_states_topic: str = "/joint_states", timer: bool = True,
           resolve: Callable[[str], str] = lambda topic: topic,
           on_unused_joint_states: Callable[[list[str]], None] = lambda topics: None,
           speed_scaling_topic: str = "/speed_scaling") -> Iterator[ReplayVerdict]:
    """Yield a verdict wherever the node judges, on the bag's clock.

    After every plan, obstacle snapshot, configured path (config.path_topics) and robot_description
    message; after the joint_states that bring the start state a plan's approach waited for (others are
    stored, not judged); after a speed_scaling factor (the speed scale the controller applied, when the bag
    holds it) that changed, taken as the node takes it (session.applied_speed); with `timer`, at every tick of
    the node's re-check timer (check_rate from the bag's first message; a tick within half a period of a
    judgement is skipped, as the node skips it), so predictions that stop fail safe here too. robot: None
    starts from config's robot_model/urdf_path.
    resolve: a configured path topic's name in the bag (the node resolves relative names in its namespace).
    The bag's own topic names are read as `ros2 bag play` publishes them (played_topic). on_unused_joint_states:
    called once, before the first verdict, with the bag's JointState topics other than joint_states_topic
    (sorted), which the replay leaves out: the caller can say so, else it silently times the plan nominally.
    Obstacle messages that cannot be decoded fail safe as in the node, and once the bag is done raise
    InputError: a bag holding them is malformed, whatever the verdicts said."""
    reader = _open(path)
    try:
        sizes = np.asarray(config.path_sizes, dtype=float)  # three per topic (SessionConfig refuses others)
        path_sizes = {resolve(t): sizes[3 * i:3 * i + 3] for i, t in enumerate(config.path_topic_names)}
        path_names = {resolve(t): t for t in config.path_topic_names}  # the session knows them as configured
        kinds = {plan_topic: PLAN_TYPE, obstacles_topic: OBSTACLES_TYPE, description_topic: DESCRIPTION_TYPE,
                 joint_states_topic: JOINT_STATES_TYPE, speed_scaling_topic: SPEED_SCALING_TYPE,
                 **dict.fromkeys(path_sizes, PATH_TYPE)}
        topics = (plan_topic, obstacles_topic, description_topic, joint_states_topic, speed_scaling_topic, *path_sizes)
        if len(kinds) < len(topics):
            raise InputError(f"the plan, obstacles, robot_description, joint_states, speed_scaling and path topics "
                             f"must differ: {topics}")
        connections = [c for c in reader.connections if played_topic(c.topic) in kinds]
        for c in connections:
            if c.msgtype != kinds[played_topic(c.topic)]:
                raise InputError(f"bag {path}: topic {c.topic} has type {c.msgtype}, expected "
                                 f"{kinds[played_topic(c.topic)]}")
        if not any(played_topic(c.topic) == plan_topic for c in connections):  # else every verdict: "waiting"
            found = ", ".join(f"{c.topic} ({c.msgtype})" for c in reader.connections) or "none"
            raise InputError(f"bag {path} has no plan on {plan_topic} ({PLAN_TYPE}), nothing to judge; it has: {found}")
        ticks = reader.duration * 1e-9 * config.check_rate if timer else 0.0
        if ticks > MAX_TIMER_TICKS:
            raise InputError(f"bag {path} spans {reader.duration * 1e-9:.0f} s: {ticks:.0f} re-check timer ticks at "
                             f"check_rate {config.check_rate} Hz (at most {MAX_TIMER_TICKS}); replay without the "
                             "timer or at a lower check_rate")
        unused = sorted({played_topic(c.topic) for c in reader.connections
                         if c.msgtype == JOINT_STATES_TYPE and played_topic(c.topic) != joint_states_topic})
        if unused:
            on_unused_joint_states(unused)
        session = WatchdogSession(robot or initial_robot(config, ament_package_dirs()), config)
        names = _Topics(plan_topic, obstacles_topic, description_topic, joint_states_topic, path_sizes, path_names,
                        speed_scaling_topic)
        writer = _OutputWriter(out, storage) if out else None
        yield from _judged_messages(reader, connections, path, session, names, writer, timer)
    finally:
        reader.close()


@dataclass(frozen=True)
class _Topics:
    plan: str
    obstacles: str
    description: str
    joint_states: str
    paths: dict[str, np.ndarray]  # topic -> width, height, depth
    path_names: dict[str, str]  # topic -> its name in path_topics
    speed_scaling: str = "/speed_scaling"


def _judged_messages(reader, connections, path: str, session: WatchdogSession, topics: _Topics,
                     writer: _OutputWriter | None, timer: bool) -> Iterator[ReplayVerdict]:
    """The replay's loop: each message fed to the session as the node feeds it, judged where the node judges."""
    store = jazzy_typestore()
    edge = Edge(session)  # the node's edge: the same decoders, the same MarkerArray layout cache
    plan_index = -1
    triggers = {topics.obstacles: "obstacles", topics.plan: "plan", topics.joint_states: "joint_states",
                topics.description: "robot_description", topics.speed_scaling: "speed_scaling"}
    undecodable: list[str] = []  # plans and obstacle messages the CDR reader refused: the bag is malformed
    period_ns = max(int(round(1e9 / session.config.check_rate)), 1)
    next_tick: int | None = None

    def judged(trigger: str, stamp: int) -> ReplayVerdict:
        judgement = session.judge(stamp)
        if writer is not None:
            writer.outputs(judgement, stamp, session)
        verdict = judgement.verdict
        state = session.plan_state
        return ReplayVerdict(stamp, plan_index, judgement.level, judgement.message, judgement.at_risk_segments,
                             judgement.time_to_collision, judgement.min_separation,
                             [] if verdict is None else [o.to_json() for o in verdict.obstacles],
                             (session.robot, state.plan, judgement.obstacles) if state and state.plan else (),
                             judgement.values, trigger, verdict is not None)

    read_through = False  # every message replayed: the output bag is whole (else it is removed)
    try:
        for conn, stamp, data in _messages(reader, connections, path):
            if timer:  # the node's timer fires between messages, from the bag's start
                next_tick = stamp + period_ns if next_tick is None else next_tick
                while next_tick < stamp:
                    if session.timer_due(next_tick):
                        yield judged("timer", next_tick)
                    next_tick += period_ns
            if writer is not None:
                writer.copy(conn, stamp, data)
            topic = played_topic(conn.topic)
            record: Any
            if topic == topics.obstacles:  # decoded as the node decodes it, through the same layout cache
                record = edge.obstacles(data)
            elif topic == topics.plan:  # its CDR bytes, without a loop over points
                record = edge.plan(data)
            else:
                try:
                    msg = store.deserialize_cdr(data, conn.msgtype)
                except Exception as exc:
                    raise InputError(f"bag {path}: message on {topic} at {stamp} cannot be decoded: {exc}") from exc
                if topic == topics.speed_scaling:  # as the node's _on_speed_scaling: judged when it changed
                    if session.applied_speed.take(msg.data, stamp, session.config):
                        yield judged("speed_scaling", stamp)
                    continue
                if topic == topics.joint_states:
                    record = edge.joint_states(msg)
                elif topic == topics.description:
                    record = edge.robot_description(msg.data)
                else:
                    record = edge.path(topics.path_names[topic], topics.paths[topic], msg)
            if isinstance(record, Undecodable) and record.malformed:
                # as in the node: it fails safe; a bag holding one is malformed, and is reported
                undecodable.append(f"on {topic} at {stamp}: {record.reason}")
            judge = session.feed(record, stamp)  # the node's rule: judged on arrival, joint_states when due
            if topic == topics.plan:
                plan_index += 1
            if judge:
                yield judged(triggers.get(topic) or f"path {topic}", stamp)
        read_through = True
        if undecodable:  # the output bag is whole: it shows the watchdog failing safe on them
            raise InputError(f"bag {path}: {len(undecodable)} plan or obstacle message(s) cannot be decoded (the "
                             f"watchdog failed safe on them); first {undecodable[0]}")
    except Exception as exc:
        if writer is None or read_through:
            raise
        # stopped part way (a bag cut short, say): an output bag that ends there would pass for a whole one
        removed = writer.discard()
        writer = None
        what = str(exc) if isinstance(exc, InputError) else f"bag {path}: cannot be replayed: {exc!r}"
        raise InputError(f"{what} ({removed} removed: the replay stopped part way)") from exc
    except BaseException:  # an interrupt, or the consumer stopped: the same
        if writer is not None and not read_through:
            writer.discard()
            writer = None
        raise
    finally:
        if writer is not None:
            writer.close()


def _messages(reader, connections, path: str):
    """The bag's messages in time order; a truncated or corrupt file is an InputError, not a traceback.

    Fewer messages than the bag's metadata lists is a truncated bag too: sqlite reads a database cut
    short without an error as long as the pages it needs are there."""
    read: Counter[int] = Counter()
    try:
        for conn, stamp, data in reader.messages(connections=connections):
            read[conn.id] += 1
            yield conn, stamp, data
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"bag {path} is truncated or corrupt: {exc}") from exc
    short = [f"{c.topic} {read[c.id]} of {c.msgcount}" for c in connections if read[c.id] < c.msgcount]
    if short:
        raise InputError(f"bag {path} is truncated: fewer messages than its metadata lists ({', '.join(short)})")


class _OutputWriter:
    """A new bag: the input topics as they were, plus the node's outputs as it would publish them."""

    def __init__(self, out: str, storage: str) -> None:
        self.path = Path(out)
        self.writer = _new_bag(self.path, storage)
        self.store = store = jazzy_typestore()
        self.inputs: dict[int, Any] = {}
        self.out = {name: self.writer.add_connection(topic, kind, typestore=store)
                    for name, (topic, kind) in OUTPUTS.items()}

    def copy(self, conn, stamp: int, data: bytes) -> None:
        if conn.id not in self.inputs:
            self.inputs[conn.id] = self.writer.add_connection(conn.topic, conn.msgtype, typestore=self.store)
        self._write(self.inputs[conn.id], stamp, data)

    def outputs(self, judgement, stamp: int, session: WatchdogSession) -> None:
        """The outputs due, built as the node builds them (build.outputs)."""
        for name, data in build.outputs(judgement, session, stamp, "/paci_watchdog").items():
            self._write(self.out[name], stamp, data)

    def _write(self, conn, stamp: int, data: bytes) -> None:
        """One message; the OS refusing it (a full disk) is bad input naming this bag, not the one replayed."""
        try:
            self.writer.write(conn, stamp, data)
        except WRITE_ERRORS as exc:
            raise cannot_write(self.path, exc) from exc

    def close(self) -> None:
        try:
            self.writer.close()
        except WRITE_ERRORS as exc:
            raise cannot_write(self.path, exc) from exc

    def discard(self) -> Path:
        """The replay stopped part way: the bag is closed and removed (this writer made its folder); its path."""
        with contextlib.suppress(Exception):  # removed either way; the replay's own error is the one to tell
            self.writer.close()
        shutil.rmtree(self.path, ignore_errors=True)
        return self.path

