"""The ROS edge's output side: records -> messages and their CDR bytes.

The node publishes `output_bytes` and the bag replay records them: one builder for both, for the outputs
the session says are due (WatchdogSession.due_outputs). The message builders (plan_to_msg,
obstacles_to_markers, path_to_msg) write the inputs scenarios, tests and benchmarks send.
"""

from __future__ import annotations

import array
import math
import struct
from functools import lru_cache

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
from std_msgs.msg import ColorRGBA, Float64, Int32MultiArray
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from paci_watchdog.core.obstacles import ObstaclePrediction
from paci_watchdog.core.plan import Plan
from paci_watchdog.ros import cdr
from paci_watchdog.ros.markers import markers_cdr
from paci_watchdog.session.judgement import Judgement
from paci_watchdog.session.session import WatchdogSession

DIAGNOSTIC_NAME = "paci_watchdog: collision prediction"


def to_stamp(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


# -------------------------------------------------------------------- inputs
def plan_msg_from_arrays(joint_names: list[str], times: np.ndarray, positions: np.ndarray, start_ns: int,
                         frame: str = "", velocities: np.ndarray | None = None,
                         accelerations: np.ndarray | None = None) -> JointTrajectory:
    """A JointTrajectory from arrays: header.stamp = the plan's start, time_from_start = times;
    velocity / acceleration rows of NaN (or None arrays) are left empty, as a planner leaves them."""
    from trajectory_msgs.msg import JointTrajectoryPoint

    def row(values: np.ndarray | None, i: int) -> list[float]:
        if values is None or np.isnan(values[i]).any():
            return []
        return [float(v) for v in values[i]]

    msg = JointTrajectory(joint_names=list(joint_names))
    msg.header.stamp, msg.header.frame_id = to_stamp(start_ns), frame
    for i, (t, pos) in enumerate(zip(times, positions, strict=True)):
        ns = int(round(float(t) * 1e9))
        msg.points.append(JointTrajectoryPoint(positions=[float(v) for v in pos], velocities=row(velocities, i),
                                               accelerations=row(accelerations, i),
                                               time_from_start=Duration(sec=ns // 1_000_000_000,
                                                                        nanosec=ns % 1_000_000_000)))
    return msg


def plan_to_msg(plan: Plan, start_ns: int, frame: str = "") -> JointTrajectory:
    """A core Plan back as the JointTrajectory it came from, stamped to start at start_ns."""
    return plan_msg_from_arrays(list(plan.joint_names), plan.times, plan.positions, start_ns, frame,
                                plan.velocities, plan.accelerations)


def obstacles_to_markers(obstacles: list[ObstaclePrediction], start_ns: int, frame: str = "") -> MarkerArray:
    """Predictions (plan clock) as the node's MarkerArray convention: growth in the text, extents per step."""
    markers = []
    for ob in obstacles:
        half = 0.5 * ob.roll
        for step, (t, p, size) in enumerate(zip(ob.times, ob.positions, ob.extents, strict=True)):
            m = Marker(ns=ob.id, id=step, type=Marker.SPHERE, action=Marker.ADD, text=f"growth_rate={ob.growth_rate!r}")
            m.header.stamp, m.header.frame_id = to_stamp(start_ns + int(round(float(t) * 1e9))), frame
            m.pose.position = Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
            m.pose.orientation.w, m.pose.orientation.x = math.cos(half), math.sin(half)  # roll about x
            m.scale.x, m.scale.y, m.scale.z = (float(v) for v in size)  # this step's depth, width, height
            m.color = ColorRGBA(r=1.0, g=0.5, b=0.0, a=0.5)
            markers.append(m)
    return MarkerArray(markers=markers)


def path_to_msg(times: np.ndarray, positions: np.ndarray, start_ns: int, frame: str = "") -> Path:
    """An obstacle's predicted centres (plan clock) as a nav_msgs/Path on a path topic: pose stamps absolute."""
    msg = Path()
    msg.header.frame_id = frame
    for t, p in zip(np.asarray(times, dtype=float), np.asarray(positions, dtype=float), strict=True):
        pose = PoseStamped()
        pose.header.stamp = to_stamp(start_ns + int(round(float(t) * 1e9)))
        pose.pose.position = Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
        msg.poses.append(pose)
    return msg


# ------------------------------------------------------------------- outputs
def output_bytes(name: str, judgement: Judgement, session: WatchdogSession, now_ns: int, hardware_id: str) -> bytes:
    """One output of a judgement, serialized (CDR, as rclpy publishes and rosbag2 records it): at_risk_segments,
    time_to_collision, min_separation, safe_speed_scale, diagnostics or markers."""
    if name == "at_risk_segments":
        return at_risk_cdr(judgement.at_risk_segments)
    if name == "time_to_collision":
        return float64_cdr(judgement.time_to_collision)
    if name == "min_separation":
        return float64_cdr(judgement.min_separation)
    if name == "safe_speed_scale":
        return float64_cdr(judgement.safe_speed_scale)
    if name == "diagnostics":
        return diagnostics_cdr(judgement, now_ns, hardware_id)
    if name == "markers":
        drawn = session.drawn(judgement)
        return markers_cdr(drawn.drawing, drawn.obstacles, drawn.frame, now_ns, drawn.window)
    raise KeyError(f"no output named '{name}'")


def outputs(judgement: Judgement, session: WatchdogSession, now_ns: int, hardware_id: str) -> dict[str, bytes]:
    """Every output due for one judgement, by name, at-risk segments first, each counted as sent once built."""
    out = {}
    for name in session.due_outputs(judgement, now_ns):
        out[name] = output_bytes(name, judgement, session, now_ns, hardware_id)
        session.output_sent(name, now_ns)
    return out


def at_risk_msg(segments: list[int]) -> Int32MultiArray:
    """~/at_risk_segments as a message object: what at_risk_cdr's bytes are (the node publishes those)."""
    msg = Int32MultiArray()
    msg.data = array.array("i", segments)  # taken as it is (a list is checked value by value)
    return msg


def float_msg(value: float) -> Float64:
    """A Float64 output as a message object: what float64_cdr's bytes are (the node publishes those)."""
    return Float64(data=float(value))



_FLOAT64 = struct.Struct("<d")
_ZEROS = bytes(4)
_EMPTY_LAYOUT = bytes(8)  # std_msgs/MultiArrayLayout: no dimensions, data_offset 0


# Hand-written encoders, kept: bench/results/outputs.json (in git history): build + publish of message objects vs
# these bytes at 29.5 vs 12.2 us (2.4x) for at_risk_segments, 18.7 vs 5.6 us (3.3x) for a Float64 and
# 75.8 vs 42.3 us (1.8x) for diagnostics of 16 values.
def at_risk_cdr(segments: list[int]) -> bytes:
    """at_risk_msg(segments), serialized: the bytes rclpy's serialize_message gives (no trailing padding).

    Published as is (rclpy takes bytes as a serialized message): building and converting the message
    object took most of the verdict's publish. OverflowError beyond int32, as at_risk_msg."""
    out = cdr.Writer()
    out.raw(_EMPTY_LAYOUT)
    out.u32(len(segments))
    try:
        out.raw(struct.pack(f"<{len(segments)}i", *segments))
    except struct.error as exc:
        raise OverflowError(f"at-risk segments do not fit int32: {exc}") from None
    return out.bytes()


def float64_cdr(value: float) -> bytes:
    """float_msg(value), serialized (std_msgs/Float64: the encapsulation, then the double)."""
    return cdr.CDR_LE + _FLOAT64.pack(float(value))  # the payload starts 8-aligned: no padding


def diagnostics_cdr(judgement: Judgement, stamp_ns: int, hardware_id: str) -> bytes:
    """A session Judgement as /diagnostics, serialized: a DiagnosticArray (header stamp, empty frame) of one
    DiagnosticStatus (level, DIAGNOSTIC_NAME, message, hardware_id, the values as KeyValue strings), the bytes
    rclpy's serialize_message gives. Building the message objects (a KeyValue per value) and converting them
    took a quarter of the node's work on a message that changed the verdict (bench/node_stages.py)."""
    values = judgement.values
    # every part after the head starts 4-aligned: each string padded to 4 but the last, which ends at its NUL as
    # serialize_message's do; parts joined once (cdr.Writer's align per field cost 2x, refactor_ab / soak.json)
    parts = [cdr.CDR_LE, _DIAGNOSTICS_HEAD.pack(*cdr.stamp_words(stamp_ns), 1, 1, judgement.level), _NAME_CDR,
             _padded(cdr.string_bytes(judgement.message)), _hardware_cdr(hardware_id), cdr.u32_bytes(len(values))]
    for key, value in values.items():
        parts += (_key_cdr(key), _padded(cdr.string_bytes(str(value))))
    last = parts[-1]
    parts[-1] = last[:4 + cdr.u32(last)[0]]  # without the padding after the last NUL (no value: a u32, whole)
    return b"".join(parts)


def _padded(string: bytes) -> bytes:
    """A CDR string (string_bytes) with the zeros up to the next 4-byte boundary: what follows it is 4-aligned."""
    return string + _ZEROS[:-len(string) & 3]


@lru_cache(maxsize=256)
def _key_cdr(key: str) -> bytes:
    """A diagnostics key as a padded CDR string: the keys are the code's few names, the same every time."""
    return _padded(cdr.string_bytes(key))


@lru_cache(maxsize=8)
def _hardware_cdr(hardware_id: str) -> bytes:
    """The node's hardware_id, padded: one per node, the same every time."""
    return _padded(cdr.string_bytes(hardware_id))


# stamp, frame_id "" (length 1, its NUL, padding), one status, its level (padded: the name's length is 4-aligned)
_DIAGNOSTICS_HEAD = struct.Struct("<IIIx3xIB3x")
_NAME_CDR = cdr.string_bytes(DIAGNOSTIC_NAME)
