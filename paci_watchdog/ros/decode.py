"""The ROS edge's input side: messages and their CDR bytes -> the session's records, decoded once.

The node's callbacks and the bag replay both go through `Edge` (the same decoders, the same MarkerArray
layout cache), then `WatchdogSession.feed`, which says whether to judge now. Every decoder raises
InputError naming the problem; the edge turns it into an Undecodable record (or a path's error) so the
session fails safe on it exactly as on the input it stands for.
"""

from __future__ import annotations

import operator
import os
import struct
from typing import TypeAlias

import numpy as np
from builtin_interfaces.msg import Duration, Time
from trajectory_msgs.msg import JointTrajectory

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.plan import Plan
from paci_watchdog.ros import cdr
from paci_watchdog.ros.marker_decode import MarkerArrayReader, obstacles_from_markers
from paci_watchdog.session.records import (
    JointStates,
    PathSamples,
    PlanMessage,
    RobotDescription,
    Undecodable,
    plan_from_record,
)
from paci_watchdog.session.session import WatchdogSession
from paci_watchdog.session.snapshot import ObstacleSnapshot


def stamp_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def duration_s(d: Duration) -> float:
    return float(d.sec) + float(d.nanosec) * 1e-9


# ---------------------------------------------------------------------- plan
PlanInput: TypeAlias = "JointTrajectory | PlanMessage | bytes | bytearray | memoryview"


def plan_message(msg: PlanInput) -> PlanMessage:
    """A plan from a message object (rclpy's or rosbags'), its CDR bytes (the node's raw subscription and
    the bag replay: the same decoder) or a PlanMessage. InputError when bytes cannot be decoded."""
    if isinstance(msg, PlanMessage):
        return msg
    if isinstance(msg, (bytes, bytearray, memoryview)):
        return read_joint_trajectory_cdr(bytes(msg))
    points = msg.points
    return PlanMessage(stamp_ns(msg.header.stamp), str(msg.header.frame_id), tuple(msg.joint_names),
                       np.array([duration_s(p.time_from_start) for p in points], dtype=float).reshape(-1),
                       [list(p.positions) for p in points], [list(p.velocities) for p in points],
                       [list(p.accelerations) for p in points])


def plan_from_msg(msg: PlanInput, robot: RobotModel, fixed_joints: dict[str, float] | None = None,
                  initial_positions: np.ndarray | None = None) -> Plan:
    """plan_from_record of a message, its bytes or a PlanMessage (benchmarks and tests: bytes -> Plan)."""
    return plan_from_record(plan_message(msg), robot, fixed_joints, initial_positions)


MAX_UNDECODED_POINTS = 1_000_000  # the most segments a plan that cannot be decoded gets flagged for (its count word)
_POINT_SEQUENCES = 4  # positions, velocities, accelerations, effort; then time_from_start
_PLAN = "plan message"


# Hand-written decoder, kept: bench/results/plan_ingest.json (in git history): bytes -> PlanMessage vs rclpy's
# deserialize_message + objects at 1.03 vs 0.27 ms (3.8x) for 100 points, 8.58 vs 0.98 ms (8.8x) for 1000.
def read_joint_trajectory_cdr(data: bytes) -> PlanMessage:
    """A JointTrajectory's CDR bytes (little-endian, as the middleware and bags carry it) as a PlanMessage.

    The header and joint names are read field by field. Points whose sequences all have the first point's
    lengths are read as arrays: their offsets follow from those lengths (CDR aligns doubles to 8 bytes of
    the payload, so at most two layouts alternate), and every length word on that walk is checked, which
    proves the walk is the message's. Points of differing lengths are walked one by one. The InputError
    for bytes that cannot be decoded carries `point_count`: the points the message says it has, when that
    much could be read (0 otherwise), so that the watchdog can flag their segments."""
    if len(data) < 8:
        raise InputError(f"plan message is not a JointTrajectory: {len(data)} bytes")
    if not cdr.is_little_endian(data):  # rosbags' general deserializer
        try:
            return plan_message(cdr.jazzy_typestore().deserialize_cdr(data, "trajectory_msgs/msg/JointTrajectory"))
        except Exception as exc:
            raise InputError(f"plan message could not be decoded: {exc}") from exc
    points = 0
    try:
        sec, nanosec = cdr.STAMP.unpack_from(data, cdr.PAYLOAD)
        frame, p = cdr.read_string(data, 12, _PLAN)
        p = cdr.align(p, 4)
        (count,) = cdr.u32(data, p)
        if count * 5 > len(data) - p:
            raise InputError(f"plan message is truncated: {count} joint names cannot fit in {len(data)} bytes")
        p += 4
        names = []
        for _ in range(count):
            name, p = cdr.read_string(data, cdr.align(p, 4), _PLAN)
            names.append(name)
        p = cdr.align(p, 4)
        (points,) = cdr.u32(data, p)
        p += 4
        if points * 4 * (_POINT_SEQUENCES + 2) > len(data) - p:
            raise InputError(f"plan message is truncated: {points} points cannot fit in {len(data)} bytes")
        rows: tuple[np.ndarray, np.ndarray | list, np.ndarray | list, np.ndarray | list] | None = (
            _regular_points(data, p, points) if points else None)
        if rows is None:
            rows = _walked_points(data, p, points)
    except (InputError, struct.error) as exc:
        error = exc if isinstance(exc, InputError) else InputError(f"plan message is truncated: {exc}")
        error.point_count = min(points, MAX_UNDECODED_POINTS)  # type: ignore[attr-defined]  # what to flag
        raise error from None
    times, positions, velocities, accelerations = rows
    return PlanMessage(int(sec) * 1_000_000_000 + int(nanosec), frame, tuple(names), times, positions, velocities,
                       accelerations)



def _sequence_place(p: int, n: int) -> tuple[int, int, int]:
    """A sequence of n float64 after offset p: where its length word is, where its values are (8-aligned in
    the payload; an empty sequence is not aligned) and where it ends."""
    p = cdr.align(p, 4)
    values = cdr.align(p + 4, 8) if n else p + 4
    return p, values, values + 8 * n


def _sequence_length(data: bytes, p: int) -> int:
    """The length word of the sequence after offset p."""
    return cdr.u32(data, cdr.align(p, 4))[0]


def _point_layout(p: int, lengths: tuple[int, ...]) -> tuple[list[int], list[int], int, int]:
    """One point starting at p with these sequence lengths: where each length word and each sequence's
    doubles are, where time_from_start is, and where the point ends."""
    words, values = [], []
    for n in lengths:
        word, at, p = _sequence_place(p, n)
        words.append(word)
        values.append(at)
    p = cdr.align(p, 4)
    return words, values, p, p + 8


def _regular_points(data: bytes, p: int, points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """Every point's time and rows as arrays when all points have the first point's sequence lengths, else None."""
    lengths, q = [], p
    for _ in range(_POINT_SEQUENCES):  # the first point's lengths
        lengths.append(_sequence_length(data, q))
        q = _sequence_place(q, lengths[-1])[2]
    layouts = {phase: _relative_layout(phase, tuple(lengths)) for phase in (0, 4)}
    starts = _point_starts(p, points, layouts)
    ends = starts + np.where(cdr.phase(starts), layouts[4][-1], layouts[0][-1])
    if ends[-1] > len(data):
        return None  # they cannot all have these lengths
    table = np.array([layouts[0], layouts[4]], dtype=np.int64)  # per phase: fields' offsets from the start
    offsets = starts[:, None] + table[cdr.phase(starts) >> 2]  # (points, fields)
    words = cdr.words(data)
    if not (words[offsets[:, :_POINT_SEQUENCES] >> 2] == np.array(lengths)).all():
        return None  # a point of other lengths: walk them one by one
    time_at = offsets[:, 2 * _POINT_SEQUENCES] >> 2
    times = words.view("<i4")[time_at].astype(float) + words[time_at + 1].astype(float) * 1e-9
    doubles = cdr.doubles(data)

    def rows(j: int) -> np.ndarray:
        index = cdr.double_index(offsets[:, _POINT_SEQUENCES + j])[:, None] + np.arange(lengths[j])
        return doubles[index] if lengths[j] else np.empty((points, 0))

    return times, rows(0), rows(1), rows(2)


def _relative_layout(phase: int, lengths: tuple[int, ...]) -> tuple[int, ...]:
    """_point_layout of a point starting `phase` bytes past an 8-byte boundary of the payload, relative to its
    start: the length words, the values, time_from_start, and the point's size."""
    base = cdr.PAYLOAD + phase
    words, values, time_at, end = _point_layout(base, lengths)
    return (*(w - base for w in words), *(v - base for v in values), time_at - base, end - base)


def _point_starts(p: int, points: int, layouts: dict[int, tuple[int, ...]]) -> np.ndarray:
    """Where each point starts if all have one set of lengths: a point's size depends only on its phase
    (0 or 4 past 8-byte alignment), so one size repeats, or two alternate, or one follows the first."""
    k = np.arange(points, dtype=np.int64)
    phase = cdr.phase(p)
    size = layouts[phase][-1]
    if size % 8 == 0:
        return p + k * size
    other = layouts[4 - phase][-1]
    if other % 8 == 0:  # the second point starts at the other phase, and every later one too
        return np.where(k == 0, p, p + size + (k - 1) * other)
    return p + (k // 2) * (size + other) + (k % 2) * size


def _walked_points(data: bytes, p: int, points: int) -> tuple[np.ndarray, list, list, list]:
    """Points of differing lengths, one by one (a plan whose points differ is rare: usually an invalid one)."""
    times: list[float] = []
    rows: tuple[list, list, list] = ([], [], [])
    for _ in range(points):
        values = []
        for _ in range(_POINT_SEQUENCES):
            n = _sequence_length(data, p)
            _, at, p = _sequence_place(p, n)
            if p > len(data):
                raise InputError(f"plan message is truncated: a sequence of {n} numbers at byte {at}")
            values.append(list(struct.unpack_from(f"<{n}d", data, at)))
        p = cdr.align(p, 4)
        sec, nanosec = cdr.STAMP.unpack_from(data, p)
        p += 8
        times.append(float(sec) + float(nanosec) * 1e-9)
        for row, value in zip(rows, values, strict=False):
            row.append(value)
    return np.array(times, dtype=float), *rows




# -------------------------------------------------------------- joint state
def joint_state_arrays(msg) -> tuple[tuple[str, ...], np.ndarray]:
    """A sensor_msgs/JointState's names and positions; InputError when they do not pair up or are not finite."""
    names = tuple(msg.name)
    positions = np.asarray(msg.position, dtype=float).reshape(-1)
    if len(names) != len(positions):
        raise InputError(f"joint_states have {len(names)} names but {len(positions)} positions")
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise InputError(f"joint_states name the joints {twice} more than once")
    bad = np.flatnonzero(~np.isfinite(positions))
    if len(bad):
        raise InputError(f"joint_states position of '{names[bad[0]]}' is not finite")
    return names, positions


def joint_state_velocities(msg, count: int) -> np.ndarray | None:
    """A sensor_msgs/JointState's velocities paired with its `count` names (NaN where not finite); None when it
    carries none or not one per name (the approach then starts at rest, as without them)."""
    velocities = np.asarray(msg.velocity, dtype=float).reshape(-1)
    if len(velocities) != count or not count:
        return None
    return np.where(np.isfinite(velocities), velocities, np.nan)


_POSE_NUMBERS = operator.attrgetter("header.stamp.sec", "header.stamp.nanosec", "pose.position.x", "pose.position.y",
                                    "pose.position.z")
_POSE_FRAME = operator.attrgetter("header.frame_id")


def path_from_msg(msg, planning_frame: str, where: str) -> tuple[np.ndarray, np.ndarray]:
    """A nav_msgs/Path's pose stamps (ns, (S,)) and positions ((S, 3)), checked as obstacle markers are.

    The path's frame and every pose's frame must be the planning frame (empty: the path's, then the
    planning frame); positions finite; every pose stamped, strictly increasing. Raises InputError
    starting with `where`.
    """
    planning = planning_frame.lstrip("/")
    path_frame = msg.header.frame_id
    if path_frame.lstrip("/") not in ("", planning):
        raise InputError(f"{where} is in frame '{path_frame}', not the planning frame '{planning_frame}' "
                         "(no tf2 here: publish predictions in the planning frame)")
    poses = msg.poses
    numbers = np.array(list(map(_POSE_NUMBERS, poses)), dtype=float).reshape(-1, 5)
    frames = np.array([f.lstrip("/") for f in map(_POSE_FRAME, poses)], dtype=object)
    bad = np.flatnonzero((frames != "") & (frames != planning))
    if len(bad):
        i = int(bad[0])
        raise InputError(f"{where} pose {i} is in frame '{poses[i].header.frame_id}', not the planning frame "
                         f"'{planning_frame}' (no tf2 here: publish predictions in the planning frame)")
    positions = numbers[:, 2:5]
    bad = np.flatnonzero(~np.all(np.isfinite(positions), axis=1))
    if len(bad):
        raise InputError(f"{where} pose {int(bad[0])} has a NaN or infinite position")
    stamps = numbers[:, 0].astype(np.int64) * 1_000_000_000 + numbers[:, 1].astype(np.int64)
    bad = np.flatnonzero(stamps <= 0)
    if len(bad):
        raise InputError(f"{where} pose {int(bad[0])} has a zero or negative stamp: every pose needs its absolute time")
    bad = np.flatnonzero(np.diff(stamps) <= 0)
    if len(bad):
        raise InputError(f"{where} pose stamps must increase strictly (pose {int(bad[0]) + 1})")
    return stamps, positions



def ament_package_dirs() -> list[str]:
    """Directories that resolve package:// URIs: every ament prefix's share/, where there is one."""
    dirs = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        share = os.path.join(prefix, "share")
        if prefix and os.path.isdir(share):
            dirs.append(share)
    try:
        import example_robot_data

        robots = example_robot_data.getModelPath("ur_description/urdf/ur5_robot.urdf")  # .../share/<pkg>/robots
        dirs.append(os.path.dirname(os.path.dirname(os.path.normpath(robots))))
    except Exception:  # example-robot-data missing or laid out differently: nothing to add
        pass
    return dirs


# ------------------------------------------------------------------ the edge
class Edge:
    """The ROS edge of one session: every input message decoded once into a record, then fed to the session
    (WatchdogSession.feed, which says whether to judge now). The node's callbacks and the bag replay both
    feed through one of these, so both decode the same way and both use the MarkerArray layout cache.

    The decoding methods (plan, obstacles, ...) give the record; the on_* methods decode and feed, and return
    feed's answer: judge now?"""

    def __init__(self, session: WatchdogSession, compiled: bool = True) -> None:
        self.session = session
        self.markers = MarkerArrayReader(compiled)  # a message laid out as the last is read faster

    # ------------------------------------------------------------- decoding
    @staticmethod
    def plan(msg: PlanInput) -> PlanMessage | Undecodable:
        """A JointTrajectory (object, CDR bytes or PlanMessage); bytes that cannot be decoded: Undecodable with
        the points they announce (their segments are flagged)."""
        try:
            return plan_message(msg)
        except InputError as exc:
            return Undecodable("plan", str(exc), getattr(exc, "point_count", 0), malformed=True)

    def obstacles(self, msg) -> ObstacleSnapshot | Undecodable:
        """A MarkerArray (object, or its CDR bytes: decoded into arrays without per-field Python work, through
        the layout cache), checked against the session's planning frame; Undecodable naming what is wrong."""
        session = self.session
        try:
            if isinstance(msg, (bytes, bytearray, memoryview)):
                return self.markers.read(msg, session.planning_frame, session.config.use_marker_orientation)
            return obstacles_from_markers(msg, session.planning_frame, session.config.use_marker_orientation)
        except InputError as exc:
            return Undecodable("obstacles", str(exc), malformed=getattr(exc, "malformed", False))

    @staticmethod
    def joint_states(msg) -> JointStates | Undecodable:
        """A sensor_msgs/JointState's names, positions, velocities and stamp; Undecodable when names and
        positions do not pair up."""
        try:
            names, positions = joint_state_arrays(msg)
        except InputError as exc:
            return Undecodable("joint_states", str(exc))
        return JointStates(names, positions, stamp_ns(msg.header.stamp), joint_state_velocities(msg, len(names)))

    def path(self, topic: str, size: np.ndarray, msg) -> PathSamples:
        """A nav_msgs/Path on the path topic configured as `topic`, checked against the planning frame."""
        size = np.asarray(size, dtype=float)
        try:
            stamps, positions = path_from_msg(msg, self.session.planning_frame, f"path '{topic}'")
        except InputError as exc:
            return PathSamples(topic, size, np.empty(0, dtype=np.int64), np.empty((0, 3)), str(exc))
        return PathSamples(topic, size, stamps, positions)

    @staticmethod
    def robot_description(urdf_xml: str) -> RobotDescription:
        """A robot_description's URDF, with the ament package directories its package:// URIs resolve in."""
        return RobotDescription(urdf_xml, tuple(ament_package_dirs()))

    # ------------------------------------------------------ decoding, feeding
    def on_plan(self, msg: PlanInput, now_ns: int) -> bool:
        return self.session.feed(self.plan(msg), now_ns)

    def on_obstacles(self, msg, now_ns: int) -> bool:
        return self.session.feed(self.obstacles(msg), now_ns)

    def on_joint_states(self, msg, now_ns: int) -> bool:
        return self.session.feed(self.joint_states(msg), now_ns)

    def on_path(self, topic: str, size: np.ndarray, msg, now_ns: int) -> bool:
        return self.session.feed(self.path(topic, size, msg), now_ns)

    def on_robot_description(self, urdf_xml: str, now_ns: int) -> bool:
        return self.session.feed(self.robot_description(urdf_xml), now_ns)
