"""The one place where ROS messages meet the core: messages in, numpy/core types out, and back.

Message classes are imported here only (and in the node); the core never sees them. Every
conversion of input raises InputError naming the problem, so the node can fail safe.
"""

from __future__ import annotations

import array
import itertools
import math
import operator
import os
import struct
from dataclasses import dataclass, field
from functools import lru_cache
from typing import NamedTuple, TypeAlias

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
from std_msgs.msg import ColorRGBA, Float64, Int32MultiArray
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from paci_watchdog.check import kernels
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.limits import MAX_LENGTH
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.obstacles import ObstaclePrediction, make_obstacle, segment_frames
from paci_watchdog.core.plan import Plan, make_plan

DIAGNOSTIC_NAME = "paci_watchdog: collision prediction"
SQRT3 = math.sqrt(3.0)
SQRT2 = math.sqrt(2.0)


@lru_cache(maxsize=1)
def jazzy_typestore():
    """rosbags' Jazzy message definitions (bag files, and the node's fast CDR reader), built once."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def stamp_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def stamp_text(ns: int) -> str:
    """Exact seconds.nanoseconds text of a stamp (a float would round away the nanoseconds)."""
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


def to_stamp(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def duration_s(d: Duration) -> float:
    return float(d.sec) + float(d.nanosec) * 1e-9


# ---------------------------------------------------------------------- plan
@dataclass(frozen=True, eq=False)
class PlanMessage:
    """A trajectory_msgs/JointTrajectory as the watchdog reads it. The per-point rows are (points, n) arrays
    when every point has the same lengths (how a message's CDR bytes are decoded, without a loop over
    points), else lists of rows (make_plan names the point that is wrong)."""

    stamp_ns: int
    frame_id: str
    joint_names: tuple[str, ...]
    times: np.ndarray  # (P,) time_from_start, s
    positions: np.ndarray | list
    velocities: np.ndarray | list
    accelerations: np.ndarray | list

    @property
    def point_count(self) -> int:
        return len(self.times)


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
    """A JointTrajectory as a core Plan (times = time_from_start), velocities and accelerations kept:
    the controller's polynomials depend on them. initial_positions (plan joint order): the measured
    state when the plan arrived, the start of the approach segment. Raises InputError on bad input."""
    record = plan_message(msg)
    if not record.point_count:
        raise InputError("plan has no points")
    return make_plan(robot, list(record.joint_names), record.times, record.positions, fixed_joints,
                     record.velocities, record.accelerations, initial_positions)


CDR_LE = b"\x00\x01\x00\x00"  # the encapsulation of little-endian CDR, as rclpy serializes and bags record
_STAMP = struct.Struct("<iI")
MAX_UNDECODED_POINTS = 1_000_000  # the most segments a plan that cannot be decoded gets flagged for (its count word)
_POINT_SEQUENCES = 4  # positions, velocities, accelerations, effort; then time_from_start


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
    if data[:2] != CDR_LE[:2]:  # not little-endian CDR: rosbags' general deserializer
        try:
            return plan_message(jazzy_typestore().deserialize_cdr(data, "trajectory_msgs/msg/JointTrajectory"))
        except Exception as exc:
            raise InputError(f"plan message could not be decoded: {exc}") from exc
    points = 0
    try:
        sec, nanosec = _STAMP.unpack_from(data, 4)
        frame, p = _cdr_string(data, 12)
        p += -p & 3
        (count,) = _U32(data, p)
        if count * 5 > len(data) - p:
            raise InputError(f"plan message is truncated: {count} joint names cannot fit in {len(data)} bytes")
        p += 4
        names = []
        for _ in range(count):
            p += -p & 3
            name, p = _cdr_string(data, p)
            names.append(name)
        p += -p & 3
        (points,) = _U32(data, p)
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


def _c_string(raw: bytes) -> bytes:
    """A CDR string's bytes (its length counts the terminating NUL) as rclpy reads them: up to the first NUL,
    or all of them when there is none (so "worldX" is not taken for "world")."""
    cut = raw.find(b"\0")
    return raw if cut < 0 else raw[:cut]


def _cdr_string(data: bytes, p: int) -> tuple[str, int]:
    """The string whose length word is at p (the length counts the terminating NUL), and the offset after it."""
    (n,) = _U32(data, p)
    if p + 4 + n > len(data):
        raise InputError(f"plan message is truncated: a string of {n} bytes at byte {p}")
    try:
        return _c_string(data[p + 4:p + 4 + n]).decode(), p + 4 + n
    except UnicodeDecodeError as exc:
        raise InputError(f"plan message has a string that is not UTF-8: {exc}") from None


def _sequence_place(p: int, n: int) -> tuple[int, int, int]:
    """A sequence of n float64 after offset p: where its length word is, where its values are (8-aligned in
    the payload, which starts at byte 4; an empty sequence is not aligned) and where it ends."""
    p += -p & 3
    values = p + 4 + ((-p & 7) if n else 0)
    return p, values, values + 8 * n


def _sequence_length(data: bytes, p: int) -> int:
    """The length word of the sequence after offset p."""
    return _U32(data, p + (-p & 3))[0]


def _point_layout(p: int, lengths: tuple[int, ...]) -> tuple[list[int], list[int], int, int]:
    """One point starting at p with these sequence lengths: where each length word and each sequence's
    doubles are, where time_from_start is, and where the point ends."""
    words, values = [], []
    for n in lengths:
        word, at, p = _sequence_place(p, n)
        words.append(word)
        values.append(at)
    p += -p & 3
    return words, values, p, p + 8


def _regular_points(data: bytes, p: int, points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """Every point's time and rows as arrays when all points have the first point's sequence lengths, else None."""
    lengths, q = [], p
    for _ in range(_POINT_SEQUENCES):  # the first point's lengths
        lengths.append(_sequence_length(data, q))
        q = _sequence_place(q, lengths[-1])[2]
    layouts = {phase: _relative_layout(phase, tuple(lengths)) for phase in (0, 4)}
    starts = _point_starts(p, points, layouts)
    ends = starts + np.where((starts - 4) & 7, layouts[4][-1], layouts[0][-1])
    if ends[-1] > len(data):
        return None  # they cannot all have these lengths
    table = np.array([layouts[0], layouts[4]], dtype=np.int64)  # per phase: fields' offsets from the start
    offsets = starts[:, None] + table[((starts - 4) & 7) >> 2]  # (points, fields)
    words = np.frombuffer(data, dtype="<u4", count=len(data) // 4)
    if not (words[offsets[:, :_POINT_SEQUENCES] >> 2] == np.array(lengths)).all():
        return None  # a point of other lengths: walk them one by one
    time_at = offsets[:, 2 * _POINT_SEQUENCES] >> 2
    times = words.view("<i4")[time_at].astype(float) + words[time_at + 1].astype(float) * 1e-9
    doubles = np.frombuffer(data, dtype="<f8", offset=4, count=(len(data) - 4) // 8)

    def rows(j: int) -> np.ndarray:
        index = ((offsets[:, _POINT_SEQUENCES + j] - 4) >> 3)[:, None] + np.arange(lengths[j])
        return doubles[index] if lengths[j] else np.empty((points, 0))

    return times, rows(0), rows(1), rows(2)


def _relative_layout(phase: int, lengths: tuple[int, ...]) -> tuple[int, ...]:
    """_point_layout of a point starting `phase` bytes past an 8-byte boundary of the payload, relative to its
    start: the length words, the values, time_from_start, and the point's size."""
    base = 4 + phase
    words, values, time_at, end = _point_layout(base, lengths)
    return (*(w - base for w in words), *(v - base for v in values), time_at - base, end - base)


def _point_starts(p: int, points: int, layouts: dict[int, tuple[int, ...]]) -> np.ndarray:
    """Where each point starts if all have one set of lengths: a point's size depends only on its phase
    (0 or 4 past 8-byte alignment), so one size repeats, or two alternate, or one follows the first."""
    k = np.arange(points, dtype=np.int64)
    phase = (p - 4) & 7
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
        p += -p & 3
        sec, nanosec = _STAMP.unpack_from(data, p)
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


# ----------------------------------------------------------------- obstacles
OBSTACLE_MARKER_TYPES = (Marker.SPHERE, Marker.CUBE, Marker.CYLINDER)
MAX_MARKER_TYPE = Marker.ARROW_STRIP  # types are 0 (ARROW) .. 12 (ARROW_STRIP) in Jazzy
ROLL_TOLERANCE = 1e-6  # rad: markers whose rolls differ by less (mod pi) share one roll
SHAPE_TOLERANCE = 1e-9  # of the largest squared semi-axis: an orientation this close to the core's frame is exact


class StampLimits(NamedTuple):
    """A snapshot's extreme stamps (ns), each as (stamp, obstacle id); None without obstacles. Each obstacle's
    prediction must be current, not just one of them: the stalest newest step, and the first steps' range."""

    stalest: tuple[int, str] | None  # the obstacle whose newest step is the oldest
    earliest_start: tuple[int, str] | None  # whose first step is the oldest (a clock behind the watchdog's)
    latest_start: tuple[int, str] | None  # whose first step lies furthest ahead (a clock ahead)
    newest: tuple[int, str] | None  # the newest step of all


class Anchoring(NamedTuple):
    """What anchoring a snapshot on a plan's clock needs, found once per snapshot (ObstacleSnapshot.anchored)."""

    stamps: np.ndarray  # (R,) int64 every step's stamp, obstacle after obstacle
    follows: np.ndarray | None  # (R-1,) bool: step i+1 is the same obstacle's as step i (None: one obstacle)
    largest: list  # per obstacle [depth, width, height], the scalar size containing every step
    accepted: bool  # make_obstacle accepts every obstacle whatever the plan's start (False: ask it)
    strict: bool  # each obstacle's stamps are known to increase (validated on decoding)


@dataclass(frozen=True, eq=False)
class MarkerObstacle:
    """One obstacle of a snapshot: its steps in stamp order, times still absolute (ns)."""

    id: str
    stamps_ns: np.ndarray  # (S,) int64, strictly increasing, > 0
    positions: np.ndarray  # (S, 3) centroids
    extents: np.ndarray  # (S, 3) full depth, width, height per step, containing shapes already applied
    roll: float  # rad about the direction of motion, one per obstacle (the core's model)
    growth_rate: float | None  # from the markers' text; None: the node's parameter

    @property
    def largest_extents(self) -> np.ndarray:
        return self.extents.max(axis=0)


@dataclass
class ObstacleSnapshot:
    """Obstacle predictions from one MarkerArray, times still absolute (ns) until a plan anchors them."""

    obstacles: list[MarkerObstacle] = field(default_factory=list)
    delete_all: bool = False
    ignored_types: set[int] = field(default_factory=set)

    def stamp_limits(self) -> StampLimits:
        """The snapshot's extreme stamps, each with its obstacle's id (None without obstacles), found in one
        pass and kept: every check of this snapshot asks (age, clocks, anchoring)."""
        if self._limits is None:
            obs = self.obstacles
            if not obs:
                self._limits = StampLimits(None, None, None, None)
            else:
                firsts = [(int(o.stamps_ns[0]), o.id) for o in obs]
                lasts = [(int(o.stamps_ns[-1]), o.id) for o in obs]
                self._limits = StampLimits(min(lasts), min(firsts), max(firsts), max(lasts))
        return self._limits

    _limits: StampLimits | None = field(default=None, init=False, repr=False, compare=False)
    # what every anchoring needs (set by obstacles_from_markers, else found from the obstacles on first use)
    anchoring: Anchoring | None = field(default=None, init=False, repr=False, compare=False)

    def _anchoring(self) -> Anchoring | None:
        if self.anchoring is None:
            self.anchoring = self._find_anchoring()
        return self.anchoring

    def _find_anchoring(self) -> Anchoring | None:
        """All stamps, where an obstacle's next stamp follows, the scalar sizes (depth, width, height), and
        whether make_obstacle accepts every obstacle whatever the plan's start (None: ask it); the stamps'
        order is not known here (it is checked on anchoring)."""
        obs = self.obstacles
        if not obs or not all(o.stamps_ns.ndim == 1 and len(o.stamps_ns) and o.positions.dtype == o.extents.dtype
                              == np.float64 and o.positions.shape == o.extents.shape == (len(o.stamps_ns), 3)
                              for o in obs):
            return None
        stamps = np.concatenate([o.stamps_ns for o in obs])
        ends = np.cumsum([len(o.stamps_ns) for o in obs])
        follows = np.ones(len(stamps) - 1, dtype=bool)
        follows[ends[:-1] - 1] = False
        largest = np.array([o.extents.max(axis=0) for o in obs])
        extents = np.concatenate([o.extents for o in obs])
        accepted = bool((largest > 0).all() and (largest <= MAX_LENGTH).all()  # NaN fails both
                        and (np.abs(np.concatenate([o.positions for o in obs])) <= MAX_LENGTH).all()
                        and (extents > 0).all() and (extents <= MAX_LENGTH).all()
                        and all(math.isfinite(o.roll) for o in obs))
        return Anchoring(stamps, follows, largest.tolist(), accepted, False)

    def _times_increase(self, anchoring: Anchoring, plan_start_ns: int) -> bool:
        """Do stamps known to increase (by >= 1 ns) still increase once on the plan's clock in seconds? Surely
        when every stamp is within 2**50 ns (13 days) of the plan's start: the integers convert exactly and
        rounding (x 1e-9) moves each by at most 1/8 ns of seconds. Else the times are compared (anchored)."""
        if not anchoring.strict:
            return False
        limits = self.stamp_limits()
        if limits.earliest_start is None or limits.newest is None:
            return True
        return max(limits.newest[0] - plan_start_ns, plan_start_ns - limits.earliest_start[0]) < 2 ** 50

    def anchored(self, plan_start_ns: int, growth_rate: float) -> list[ObstaclePrediction]:
        """Predictions on the plan's clock (seconds from the plan's start), extents per step.

        What make_obstacle gives (and raises): checked for all obstacles at once, and built directly when
        they pass (the markers were validated on receipt; only the times depend on the plan)."""
        anchoring = self._anchoring()
        rates = [growth_rate if o.growth_rate is None else max(o.growth_rate, 0.0) for o in self.obstacles]
        if anchoring is not None and anchoring.accepted and all(math.isfinite(r) and r >= 0 for r in rates):
            stamps, follows, largest = anchoring.stamps, anchoring.follows, anchoring.largest
            times = (stamps - plan_start_ns) * 1e-9  # finite: from integers
            if self._times_increase(anchoring, plan_start_ns) or _steps_positive(times, follows):
                out, at = [], 0
                for o, (depth, width, height), rate in zip(self.obstacles, largest, rates, strict=True):
                    count = len(o.stamps_ns)
                    out.append(ObstaclePrediction(o.id, width, height, depth, times[at:at + count], o.positions,
                                                  float(rate), float(o.roll), o.extents))
                    at += count
                return out
        out = []
        for o, rate in zip(self.obstacles, rates, strict=True):
            depth, width, height = o.largest_extents  # the scalar size: containing every step
            out.append(make_obstacle(o.id, width, height, depth, (o.stamps_ns - plan_start_ns) * 1e-9, o.positions,
                                     rate, o.roll, extents=o.extents))
        return out


def _steps_positive(times: np.ndarray, follows: np.ndarray | None) -> bool:
    """Does each obstacle's next time follow its last (times strictly increasing, unless the plan is so far
    away that they round to the same)?"""
    steps = np.diff(times)
    if follows is not None:
        steps = steps[follows]
    return not len(steps) or bool(steps.min() > 0)


@dataclass(frozen=True, eq=False)
class MarkerColumns:
    """A MarkerArray as columns, one row per marker in message order: all that obstacle ingest reads.

    Decoded straight from CDR bytes (read_marker_array_cdr) or gathered from message objects
    (marker_columns), so validating and grouping a snapshot is array work, not a loop per marker.
    """

    stamps: np.ndarray  # (M,) int64 header.stamp (ns)
    frames: np.ndarray  # (M,) object: header.frame_id
    ns: np.ndarray  # (M,) object
    ids: np.ndarray  # (M,) int64
    types: np.ndarray  # (M,) int64
    actions: np.ndarray  # (M,) int64
    poses: np.ndarray  # (M, 7) position x, y, z, orientation x, y, z, w
    scales: np.ndarray  # (M, 3)
    texts: np.ndarray  # (M,) object

    def __len__(self) -> int:
        return len(self.stamps)


_MARKER_NUMBERS = operator.attrgetter(
    "header.stamp.sec", "header.stamp.nanosec", "id", "type", "action", "pose.position.x", "pose.position.y",
    "pose.position.z", "pose.orientation.x", "pose.orientation.y", "pose.orientation.z", "pose.orientation.w",
    "scale.x", "scale.y", "scale.z")
_MARKER_STRINGS = operator.attrgetter("header.frame_id", "ns", "text")


def _factorize(values: np.ndarray) -> tuple[np.ndarray, list]:
    """Codes (M,) and the distinct values in order of first appearance: hashing, cheaper than sorting strings."""
    items = values.tolist()
    distinct = list(dict.fromkeys(items))
    code = {v: i for i, v in enumerate(distinct)}
    return np.fromiter(map(code.__getitem__, items), dtype=np.int64, count=len(items)), distinct


def _object_array(values: list) -> np.ndarray:
    out = np.empty(len(values), dtype=object)
    out[:] = values
    return out


def marker_columns(msg) -> MarkerColumns:
    """Columns gathered from a MarkerArray object (rclpy's or rosbags': same field names)."""
    markers = msg.markers
    numbers = np.array(list(map(_MARKER_NUMBERS, markers)), dtype=float).reshape(-1, 15)
    strings = list(map(_MARKER_STRINGS, markers))
    stamps = numbers[:, 0].astype(np.int64) * 1_000_000_000 + numbers[:, 1].astype(np.int64)
    ints = numbers[:, 2:5].astype(np.int64)
    return MarkerColumns(stamps, _object_array([s[0] for s in strings]), _object_array([s[1] for s in strings]),
                         ints[:, 0], ints[:, 1], ints[:, 2], numbers[:, 5:12], numbers[:, 12:15],
                         _object_array([s[2] for s in strings]))


_U32 = struct.Struct("<I").unpack_from
# After a marker's frame_locked, when it has no points, colors, texture or uv coordinates: their counts
# and empty strings (length 1: the NUL) in one read, then the text's length; then the empty mesh fields.
_PLAIN_TAIL = struct.Struct("<3I12xI4xI4x3I")
_PLAIN_TAIL_VALUES = (0, 0, 1, 1, 1, 0, 0)
_PLAIN_MESH = struct.Struct("<I4xI4xI")
_PLAIN_MESH_VALUES = (1, 1, 0)


def _walk_tail(data: bytes, p: int, add_text) -> int:
    """Skip a marker's points .. mesh fields from p (after frame_locked); the text is kept. Returns the end."""
    u32 = _U32
    n = u32(data, p)[0]  # points
    p += 4
    if n:
        p += (4 - p) & 7
        p += 24 * n
    n = u32(data, p)[0]  # colors
    p += 4 + 16 * n
    n = u32(data, p)[0]  # texture_resource
    p += 4 + n
    p += -p & 3
    n = u32(data, p + 8)[0]  # texture.header: stamp, frame_id
    p += 12 + n
    p += -p & 3
    n = u32(data, p)[0]  # texture.format
    p += 4 + n
    p += -p & 3
    n = u32(data, p)[0]  # texture.data
    p += 4 + n
    p += -p & 3
    n = u32(data, p)[0]  # uv_coordinates
    p += 4 + 8 * n
    n = u32(data, p)[0]  # text
    add_text(data[p + 4:p + 4 + n])
    p += 4 + n
    p += -p & 3
    return _walk_mesh(data, p)


def _walk_mesh(data: bytes, p: int) -> int:
    """Skip mesh_resource, mesh_file and mesh_use_embedded_materials from p (aligned). Returns the end."""
    u32 = _U32
    n = u32(data, p)[0]  # mesh_resource
    p += 4 + n
    p += -p & 3
    n = u32(data, p)[0]  # mesh_file.filename
    p += 4 + n
    p += -p & 3
    n = u32(data, p)[0]  # mesh_file.data, then mesh_use_embedded_materials
    return p + 5 + n
_MIN_MARKER_BYTES = 160  # below any Marker in CDR (221 bytes with empty strings and sequences)
_INT_WORDS, _FLOAT_WORDS = np.arange(3), np.arange(10)
# A plain marker's fields read by the walker, as word offsets past its tail and its mesh fields (see _PLAIN_TAIL,
# _PLAIN_MESH), and the values they have in every plain marker.
_TAIL_WORDS, _MESH_WORDS = np.array([0, 1, 2, 6, 8, 10, 11]), np.array([0, 2, 4])
_RUN_MIN = 8  # markers left before a run is tried; after a run shorter than this, walk _RUN_BACKOFF first
_RUN_BACKOFF = 32


@dataclass(frozen=True)
class _Plain:
    """Where a plain marker's fields are, relative to its start (bytes), and its string lengths (with NUL)."""

    ns_at: int
    int_at: int
    tail_at: int
    mesh_at: int
    frame_n: int
    ns_n: int
    text_n: int


def _run_length(words: np.ndarray, base: int, m: _Plain, stride: int, repeats: int) -> int:
    """How many markers from byte `base`, `stride` apart, have the layout of m: the same string lengths and
    empty sequences where the walk reads them (stride is a multiple of 8: the same alignment too)."""
    offsets = [8, m.ns_at, *(m.tail_at + 4 * _TAIL_WORDS), m.tail_at + 48, *(m.mesh_at + 4 * _MESH_WORDS)]
    expected = [m.frame_n, m.ns_n, *_PLAIN_TAIL_VALUES, m.text_n, *_PLAIN_MESH_VALUES]
    at = (base + stride * np.arange(repeats))[:, None] + np.array(offsets)
    same = np.all(words[at >> 2] == np.array(expected, dtype=np.uint32), axis=1)
    return repeats if same.all() else int(np.argmin(same))


def _run_strings(data: bytes, first: int, stride: int, n: int, out: np.ndarray, rows: slice) -> None:
    """out[rows] = the strings of n bytes (with the NUL) at byte first, stride apart: one decode per stretch of
    equal strings (a run's markers mostly repeat theirs)."""
    if n == 0:
        out[rows] = ""
        return
    count = rows.stop - rows.start
    chars = np.ndarray((count, n), dtype=np.uint8, buffer=data, offset=first, strides=(stride, 1))
    if count == 1 or not (chars != chars[0]).any():
        out[rows] = _c_string(chars[0].tobytes()).decode()
        return
    edges = np.flatnonzero((chars[1:] != chars[:-1]).any(axis=1)) + 1
    for a, b in itertools.pairwise([0, *edges.tolist(), count]):
        out[rows.start + a:rows.start + b] = _c_string(chars[a].tobytes()).decode()


def read_marker_array_cdr(data: bytes, max_markers: int = 100_000) -> MarkerColumns:
    """Columns of a serialized visualization_msgs/MarkerArray (little-endian CDR, as DDS delivers it).

    Only the variable-length fields are walked in Python (to find where each marker starts), and not
    even those where markers repeat one layout: after a plain marker (no points, colors, texture, uv
    or mesh), the following markers are checked at once for the same string lengths and empty
    sequences at the same alignment (every field the walk would read), and all that match are taken
    as a run. The numbers are gathered for all markers at once with numpy. Raises InputError on
    bytes that are not a whole MarkerArray, and before walking when the marker count is over max_markers.
    """
    return _read_cdr(data, max_markers)[0]


@dataclass(frozen=True, eq=False)
class _Places:
    """Where the fields of a message's markers are (byte offsets), all plain markers (read_marker_array_cdr)."""

    heads: np.ndarray  # (M,) header.stamp
    ints: np.ndarray  # (M,) id, type, action
    plain: np.ndarray  # (M, 6) ns length, tail, mesh fields; frame, ns and text lengths (with the NUL)


def _read_cdr(data: bytes, max_markers: int) -> tuple[MarkerColumns, _Places | None]:
    """read_marker_array_cdr, and where each marker's fields are when every marker is plain (else None)."""
    data = bytes(data)
    if len(data) < 8:
        raise InputError(f"obstacle message is not a MarkerArray: {len(data)} bytes")
    if data[:2] != CDR_LE[:2]:  # not little-endian CDR: rosbags' general deserializer
        try:
            msg = jazzy_typestore().deserialize_cdr(data, "visualization_msgs/msg/MarkerArray")
        except Exception as exc:
            raise InputError(f"obstacle message could not be decoded: {exc}") from exc
        if len(msg.markers) > max_markers:
            raise InputError(f"obstacle message has {len(msg.markers)} markers; the limit is {max_markers}")
        return marker_columns(msg), None
    (count,) = _U32(data, 4)
    if count > max_markers:
        raise InputError(f"obstacle message has {count} markers; the limit is {max_markers}")
    if count * _MIN_MARKER_BYTES > len(data) - 8:
        raise InputError(f"obstacle message is truncated: {count} markers cannot fit in {len(data)} bytes")
    u32, plain_tail, plain_mesh, size = _U32, _PLAIN_TAIL.unpack_from, _PLAIN_MESH.unpack_from, len(data)
    words = np.frombuffer(data, dtype="<u4", count=size // 4)
    heads = np.empty(count, dtype=np.int64)
    ints = np.empty(count, dtype=np.int64)
    places = np.empty((count, 6), dtype=np.int64)  # plain markers: ns_at, tail_at, mesh_at and the string lengths
    all_plain = True
    frames = np.empty(count, dtype=object)
    names = np.empty(count, dtype=object)
    texts = np.empty(count, dtype=object)
    walked_texts: list[bytes] = []  # _walk_tail reports the text of the marker it walks here
    i, p, try_from = 0, 8, 0  # p: buffer offset; CDR aligns relative to the payload (after 4 bytes)
    try:
        while i < count:
            p += -p & 3
            start = p
            heads[i] = p  # header.stamp
            n = u32(data, p + 8)[0]
            frame_n = n
            frame = data[p + 12:p + 12 + n]  # string lengths count the terminating NUL
            p += 12 + n
            p += -p & 3
            ns_at, n = p, u32(data, p)[0]
            ns_n = n
            name = data[p + 4:p + 4 + n]
            p += 4 + n
            p += -p & 3
            ints[i] = p  # id, type, action
            int_at = p
            p += 12
            p += ((4 - p) & 7) + 108  # pose, scale (float64), color, lifetime, frame_locked: 105 bytes
            plain = None
            tail = plain_tail(data, p) if p + _PLAIN_TAIL.size <= size else None
            if tail is not None and tail[:7] == _PLAIN_TAIL_VALUES:  # no points, colors, texture, uv: only the text
                tail_at, n = p, tail[7]
                text = data[p + 52:p + 52 + n]
                p += 52 + n
                p += -p & 3
                if p + _PLAIN_MESH.size <= size and plain_mesh(data, p) == _PLAIN_MESH_VALUES:
                    plain = (tail_at, n, p)
                    p += 21  # no mesh; mesh_use_embedded_materials
                else:
                    p = _walk_mesh(data, p)
            else:
                p = _walk_tail(data, p, walked_texts.append)
                text = walked_texts.pop()
            try:
                frames[i], names[i], texts[i] = (_c_string(frame).decode(), _c_string(name).decode(),
                                                 _c_string(text).decode())
            except UnicodeDecodeError as exc:
                raise InputError(f"obstacle message has a string that is not UTF-8: {exc}") from None
            if plain is None:
                all_plain = False
                i += 1
                continue
            tail_at, text_n, mesh_at = plain
            places[i] = ns_at, tail_at, mesh_at, frame_n, ns_n, text_n
            i += 1
            if count - i < _RUN_MIN or i < try_from:
                continue
            length = p + (-p & 3) - start  # to the next marker's start
            if length % 8:  # the next marker, 4 bytes off the 8-byte alignment, pads differently: it is the template
                continue
            template = _Plain(ns_at - start, int_at - start, tail_at - start, mesh_at - start, frame_n, ns_n, text_n)
            base = start + length
            repeats = min(count - i, (size - base) // length)
            found = _run_length(words, base, template, length, repeats) if repeats > 0 else 0
            if found < _RUN_MIN:
                try_from = i + _RUN_BACKOFF
            if not found:
                continue
            rows = slice(i, i + found)
            starts = base + length * np.arange(found)
            heads[rows] = starts
            ints[rows] = starts + template.int_at
            places[rows] = np.array([template.ns_at, template.tail_at, template.mesh_at, 0, 0, 0]) + np.column_stack(
                [starts, starts, starts, np.full((found, 3), (frame_n, ns_n, text_n))])
            try:
                _run_strings(data, base + 12, length, frame_n, frames, rows)
                _run_strings(data, base + template.ns_at + 4, length, ns_n, names, rows)
                _run_strings(data, base + template.tail_at + 52, length, text_n, texts, rows)
            except UnicodeDecodeError as exc:
                raise InputError(f"obstacle message has a string that is not UTF-8: {exc}") from None
            i += found
            p = base + length * found
    except struct.error:
        raise InputError(f"obstacle message is truncated or malformed: marker {i} of {count} runs "
                         f"past its {size} bytes") from None
    if p > size:
        raise InputError(f"obstacle message is truncated: {count} markers need {p} bytes, got {size}")
    signed = words.view("<i4")  # every field gathered here is aligned in the payload, so in the buffer too
    head = heads >> 2
    stamps = signed[head].astype(np.int64) * 1_000_000_000 + words[head + 1].astype(np.int64)
    at = ints >> 2
    numbers = signed[at[:, None] + _INT_WORDS].astype(np.int64)
    doubles = np.frombuffer(data, dtype="<f8", offset=4, count=(size - 4) // 8)  # aligned to 8 in the payload
    floats = doubles[((ints + 12 + ((-8 - ints) & 7) - 4) >> 3)[:, None] + _FLOAT_WORDS]  # pose, scale
    columns = MarkerColumns(stamps, frames, names, numbers[:, 0], numbers[:, 1], numbers[:, 2], floats[:, :7],
                            floats[:, 7:10], texts)
    return columns, _Places(heads, ints, places) if all_plain else None


def _growth_of(text: str, where: str) -> float | None:
    """Optional per-obstacle growth in the marker text, `growth_rate=0.05` (m/s); else the node's parameter."""
    text = text.strip()
    if not text.startswith("growth_rate="):
        return None
    try:
        value = float(text.split("=", 1)[1])
    except ValueError as exc:
        raise InputError(f"{where}: cannot read '{text}' as growth_rate=<m/s>") from exc
    if not math.isfinite(value) or value < 0 or value > MAX_LENGTH:
        raise InputError(f"{where}: growth_rate must be finite, >= 0 and at most {MAX_LENGTH:g} m/s, got {value}")
    return value


def _quat_matrices(q: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations of quaternions (n, 4) as x, y, z, w (normalised here; callers reject zero)."""
    x, y, z, w = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                     np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                     np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], 1)


def _validate_markers(cols: MarkerColumns, rows: np.ndarray, planning_frame: str, use_marker_orientation: bool,
                      largest_scale: np.ndarray) -> np.ndarray:
    """Check the obstacle markers `rows` at once; the first bad one (in message order) raises, naming it.

    largest_scale (rows, 1): each one's largest scale, its containing ellipsoid within MAX_LENGTH. Returns each
    row's growth rate from its text (NaN: none given)."""
    frame_of, frames_u = _factorize(cols.frames[rows])
    planning = planning_frame.lstrip("/")
    frame_ok = np.array([f.lstrip("/") in ("", planning) for f in frames_u], dtype=bool)
    text_of, texts_u = _factorize(cols.texts[rows])
    growth_u = np.full(len(texts_u), np.nan)
    text_ok = np.ones(len(texts_u), dtype=bool)
    for k, text in enumerate(texts_u):
        try:
            value = _growth_of(text, "")
        except InputError:
            text_ok[k] = False
        else:
            growth_u[k] = np.nan if value is None else value
    position, quat, scale = cols.poses[rows, :3], cols.poses[rows, 3:], cols.scales[rows]
    norm = np.linalg.norm(quat, axis=1)
    if (frame_ok.all() and text_ok.all() and (np.abs(position) <= MAX_LENGTH).all()
            and ((scale > 0) & (scale <= largest_scale)).all() and np.isfinite(norm).all()
            and not (use_marker_orientation and (norm < 1e-9).any())):
        return growth_u[text_of]  # all good (the usual case); else find the first bad marker below
    problems = np.column_stack([
        ~frame_ok[frame_of],
        ~np.all(np.abs(position) <= MAX_LENGTH, axis=1),  # NaN fails this too
        ~np.all((scale > 0) & (scale <= largest_scale), axis=1),
        ~np.isfinite(norm) | (use_marker_orientation & (norm < 1e-9)),
        ~text_ok[text_of]])
    bad = np.flatnonzero(problems.any(axis=1))
    if len(bad):
        j = int(bad[0])
        index = int(rows[j])
        where = f"obstacle marker {index} (ns '{cols.ns[index]}', id {int(cols.ids[index])})"
        kind = int(np.argmax(problems[j]))
        if kind == 0:
            raise InputError(f"{where} is in frame '{cols.frames[index]}', not the planning frame "
                             f"'{planning_frame}' (no tf2 here: publish predictions in the planning frame)")
        if kind == 1:
            raise InputError(f"{where} has a NaN, infinite or far-off position {position[j].tolist()} (the limit "
                             f"is {MAX_LENGTH:g} m from the origin)")
        if kind == 2:
            raise InputError(f"{where} has a non-positive, non-finite or huge scale {scale[j].tolist()} (the limit "
                             f"is {float(largest_scale[j, 0]):g} m, {MAX_LENGTH:g} m for its containing ellipsoid)")
        if kind == 3:
            raise InputError(f"{where}: marker orientation is not a valid quaternion {quat[j].tolist()}")
        _growth_of(cols.texts[index], where)  # raises with the marker named
    return growth_u[text_of]


def _orientation_roll(rotations: np.ndarray, extents: np.ndarray, positions: np.ndarray) -> float | None:
    """The roll under which the core's frame (frame of motion + one roll) places every step's ellipsoid
    exactly where its marker orientation does (up to the ellipsoid's symmetries); None when none does."""
    steps = len(rotations)
    unrolled = segment_frames(positions, 0.0)
    last = len(unrolled) - 1
    # a step is seen in the frames of both segments it bounds (one at the ends, where it is also held)
    step = np.concatenate([np.arange(steps), np.arange(steps)])
    segment = np.concatenate([np.clip(np.arange(steps) - 1, 0, last), np.clip(np.arange(steps), 0, last)])
    semi2 = (0.5 * extents[step]) ** 2
    wanted = np.einsum("nij,nj,nkj->nik", rotations[step], semi2, rotations[step])
    tolerance = SHAPE_TOLERANCE * semi2.max(axis=1)
    normal, binormal = unrolled[0][:, 1], unrolled[0][:, 2]
    y_axis, z_axis = rotations[0][:, 1], rotations[0][:, 2]  # width and height axes of the first marker
    for roll in (math.atan2(y_axis @ binormal, y_axis @ normal), math.atan2(-(z_axis @ normal), z_axis @ binormal)):
        frames = segment_frames(positions, roll)[segment]
        shape = np.einsum("nij,nj,nkj->nik", frames, semi2, frames)
        if np.all(np.abs(shape - wanted).max(axis=(1, 2)) <= tolerance):
            return roll
    return None


def obstacles_from_markers(msg, planning_frame: str, use_marker_orientation: bool = False,
                           max_markers: int = 100_000) -> ObstacleSnapshot:
    """Read the node's MarkerArray convention: one marker per (obstacle = ns, step = id).

    msg: a MarkerArray object, or its MarkerColumns (read_marker_array_cdr). Each marker is one step:
    its stamp, centre and its own full extents (scale x depth, y width, z height; CUBE and CYLINDER
    replaced by the ellipsoid containing them), so sizes change per step as the predictor sent them.
    The core has one roll per obstacle (frame of motion + roll); where the markers ask for more, the
    step is replaced by a shape containing it, never smaller than what was sent:

    - default: a marker's roll is its orientation's rotation about x. When the rolls of an
      obstacle's markers differ (mod pi, by more than ROLL_TOLERANCE), every step keeps its depth
      along the motion and gets a circular cross-section of its larger of width and height (roll
      0): it contains the step's ellipse at any roll, and so any roll between two steps.
    - use_marker_orientation: the marker's orientation is the ellipsoid's (x = depth, y = width,
      z = height, in the planning frame, identity included). When every step's ellipsoid is what
      the frame of motion with one roll gives, that roll is used; otherwise every step becomes a
      sphere of its largest semi-axis, which contains it whatever it turns to between steps.
    """
    if isinstance(msg, MarkerColumns):
        cols = msg
    else:
        if len(msg.markers) > max_markers:
            raise InputError(f"obstacle message has {len(msg.markers)} markers; the limit is {max_markers}")
        cols = marker_columns(msg)
    if len(cols) > max_markers:
        raise InputError(f"obstacle message has {len(cols)} markers; the limit is {max_markers}")
    grouping = _group(cols, planning_frame, use_marker_orientation)
    rows = grouping.rows
    return _assemble(grouping, cols.stamps[rows], cols.poses[rows, :3], cols.poses[rows, 3:], cols.scales[rows],
                     use_marker_orientation)


@dataclass(frozen=True, eq=False)
class _Grouping:
    """A snapshot's obstacles as everything but the markers' numbers decides them (types, actions, names,
    frames, texts), and the order of their steps; the markers' numbers are valid."""

    checked: np.ndarray  # the obstacle markers, validated (also those a later DELETEALL clears)
    rows: np.ndarray  # the markers kept, by obstacle in order of appearance, each obstacle's in stamp order
    ids: list  # obstacle names
    starts: np.ndarray  # each obstacle's first position in rows
    ends: np.ndarray
    follows: np.ndarray  # (len(rows) - 1,): the next row is the same obstacle's
    factor: np.ndarray  # (rows, 1): the containing ellipsoid's scale factor (CUBE, CYLINDER), else 1
    rates: list[float]  # per obstacle: growth rate from the markers' texts, NaN: none given
    ignored_types: set[int]
    delete_all: bool
    scale_limit: np.ndarray  # (checked, 1): the largest scale of each, its containing ellipsoid within MAX_LENGTH


def _containing_factor(types: np.ndarray) -> np.ndarray:
    """(rows, 1): the scale factor of the ellipsoid that contains each shape (CUBE: through the box's corners,
    CYLINDER: containing it, SPHERE: itself)."""
    return np.where(types == Marker.CUBE, SQRT3, np.where(types == Marker.CYLINDER, SQRT2, 1.0))[:, None]


def _not_cleared(ns: np.ndarray, rows: np.ndarray, clears: np.ndarray) -> np.ndarray:
    """Which marker rows no later DELETEALL clears: one with an empty ns clears every marker before it, one
    with a ns only that namespace's (rviz2 since Humble, visualization_msgs/Marker.msg)."""
    scopes = ns[clears]
    everything = clears[scopes == ""]
    last = np.full(len(rows), everything[-1] if len(everything) else -1)
    for scope in set(scopes.tolist()) - {""}:  # one pass per namespace a DELETEALL names (a few at most)
        mine = ns[rows] == scope
        last[mine] = np.maximum(last[mine], clears[scopes == scope][-1])
    return rows > last


def _group(cols: MarkerColumns, planning_frame: str, use_marker_orientation: bool) -> _Grouping:
    """Validate a snapshot's markers and group them into obstacles; InputError naming the first bad one."""
    actions, types = cols.actions, cols.types
    add = actions == Marker.ADD  # DELETE of one marker: a snapshot replaces everything anyway
    valid = (add & (types >= 0) & (types <= MAX_MARKER_TYPE)) | (actions == Marker.DELETE) | (
        actions == Marker.DELETEALL)
    if not valid.all():  # a marker that is not one: malformed, not "nothing to see"
        index = int(np.argmin(valid))
        where = f"marker {index} (ns '{cols.ns[index]}', id {int(cols.ids[index])})"
        if not add[index]:
            raise InputError(f"{where} has action {int(actions[index])}: not ADD (0), DELETE (2) or DELETEALL (3)")
        raise InputError(f"{where} has type {int(types[index])}: not a visualization_msgs/Marker type "
                         f"(0..{MAX_MARKER_TYPE})")
    shaped = (types == OBSTACLE_MARKER_TYPES[0]) | (types == OBSTACLE_MARKER_TYPES[1]) | (
        types == OBSTACLE_MARKER_TYPES[2])
    ignored = add & ~shaped
    ignored_types = set(types[ignored].tolist()) if ignored.any() else set()
    clears = np.flatnonzero(cols.actions == Marker.DELETEALL)
    checked = rows = np.flatnonzero(add & shaped)
    # the containing ellipsoid of a CUBE (x sqrt 3) or CYLINDER (x sqrt 2) must stay within MAX_LENGTH too
    scale_limit = MAX_LENGTH / _containing_factor(types[checked])
    growth = _validate_markers(cols, rows, planning_frame, use_marker_orientation, scale_limit)  # also if cleared later
    if len(clears):
        kept = _not_cleared(cols.ns, rows, clears)
        rows, growth = rows[kept], growth[kept]
    if not len(rows):
        nothing = np.empty(0, dtype=np.int64)
        return _Grouping(checked, nothing, [], nothing, nothing, np.empty(0, dtype=bool), np.empty((0, 1)), [],
                         ignored_types, bool(len(clears)), scale_limit)
    group, ids = _factorize(cols.ns[rows])  # obstacle index, in order of first appearance; by the ns as sent
    if "" in ids:  # named for people, and never the name of another obstacle
        ids[ids.index("")] = next(name for name in itertools.chain(["obstacle", "(no ns)"], (
            f"(no ns {k})" for k in itertools.count(2))) if name not in ids)
    stamps = cols.stamps[rows]
    order = np.lexsort((stamps, group))
    rows, group, stamps, growth = rows[order], group[order], stamps[order], growth[order]
    follows = group[1:] == group[:-1]
    starts = np.flatnonzero(np.concatenate(([True], ~follows)))
    ends = np.append(starts[1:], len(rows))
    same = follows & (stamps[1:] == stamps[:-1])
    duplicated = set(group[1:][same].tolist())
    unstamped = set(group[starts][stamps[starts] <= 0].tolist())
    if duplicated or unstamped:
        g = min(duplicated | unstamped)
        if g in duplicated:
            raise InputError(f"obstacle '{ids[g]}' has two predicted steps with the same stamp")
        raise InputError(f"obstacle '{ids[g]}' has a zero or negative stamp: every step needs its absolute time")
    types = types[rows]
    factor = _containing_factor(types)
    rates = np.fmax.reduceat(growth, starts).tolist()  # NaN only when no marker of the obstacle gave one
    return _Grouping(checked, rows, ids, starts, ends, follows, factor, rates, ignored_types, bool(len(clears)),
                     scale_limit)


def _assemble(grouping: _Grouping, stamps: np.ndarray, positions: np.ndarray, quat: np.ndarray, scales: np.ndarray,
              use_marker_orientation: bool) -> ObstacleSnapshot:
    """The snapshot of grouped markers from their numbers (grouping.rows' stamps, positions, quaternions x, y,
    z, w and scales), containing shapes applied (obstacles_from_markers)."""
    if not len(stamps):
        return ObstacleSnapshot(delete_all=grouping.delete_all, ignored_types=set(grouping.ignored_types))
    extents = scales * grouping.factor  # CUBE: through the box's corners; CYLINDER: containing it
    return _snapshot(grouping, stamps, positions, quat, extents, np.maximum.reduceat(extents, grouping.starts, axis=0),
                     float(extents.max(initial=0.0)), use_marker_orientation)


def _snapshot(grouping: _Grouping, stamps: np.ndarray, positions: np.ndarray, quat: np.ndarray, extents: np.ndarray,
              largest_extents: np.ndarray, overall: float, use_marker_orientation: bool) -> ObstacleSnapshot:
    """_assemble's snapshot from the rows' extents (containing shapes applied), each obstacle's largest extents
    and the largest of all (0 without rows), however they were computed (numpy, or the compiled re-read)."""
    snapshot = ObstacleSnapshot(delete_all=grouping.delete_all, ignored_types=set(grouping.ignored_types))
    if not len(stamps):
        return snapshot
    starts, ends = grouping.starts, grouping.ends
    raw = quat.tobytes()
    if raw == raw[:32] * len(quat):  # one orientation (bit for bit) for all markers: one roll
        x, y, z, w = quat[0].tolist()  # the same arithmetic as below, on one marker's floats
        first_rolls = [float(np.arctan2(2.0 * (w * x + y * z), w * w - x * x - y * y + z * z))] * len(starts)
        rolls_differ = [False] * len(starts)
    else:
        x, y, z, w = quat.T
        rolls = np.arctan2(2.0 * (w * x + y * z), w * w - x * x - y * y + z * z)  # about x, any quaternion norm
        rolled_apart = np.abs((rolls - np.repeat(rolls[starts], ends - starts) + 0.5 * np.pi) % np.pi - 0.5 * np.pi)
        first_rolls = rolls[starts].tolist()
        rolls_differ = (np.maximum.reduceat(rolled_apart, starts) > ROLL_TOLERANCE).tolist()
    rotations = _quat_matrices(quat) if use_marker_orientation else None
    largest = largest_extents.tolist()  # per obstacle: the scalar size
    add_obstacle = snapshot.obstacles.append
    for g, (name, start, end, first_roll, differ, rate) in enumerate(zip(
            grouping.ids, starts.tolist(), ends.tolist(), first_rolls, rolls_differ, grouping.rates, strict=True)):
        steps = slice(start, end)
        sizes, roll = extents[steps], first_roll
        if rotations is not None:  # use_marker_orientation
            found = _orientation_roll(rotations[steps], sizes, positions[steps])
            if found is None:
                sizes, roll = np.repeat(sizes.max(axis=1, keepdims=True), 3, axis=1), 0.0
                largest[g] = sizes.max(axis=0).tolist()
            else:
                roll = found
        elif differ:
            cross = sizes[:, 1:].max(axis=1, keepdims=True)
            sizes, roll = np.column_stack([sizes[:, :1], cross, cross]), 0.0
            largest[g] = sizes.max(axis=0).tolist()
        add_obstacle(MarkerObstacle(str(name), stamps[steps], positions[steps], sizes, roll,
                                    None if math.isnan(rate) else rate))
    # validated: positions within MAX_LENGTH, finite rolls and rates, stamps strictly increasing per obstacle;
    # the sizes are within MAX_LENGTH unless a containing shape (x sqrt 3, x sqrt 2) went beyond it
    follows = None if len(starts) == 1 else grouping.follows  # None: one obstacle, every step follows
    snapshot.anchoring = Anchoring(stamps, follows, largest, overall <= MAX_LENGTH, True)
    return snapshot


class MarkerArrayReader:
    """Obstacle snapshots from CDR bytes, as read_marker_array_cdr and obstacles_from_markers give them (and
    raise), for a stream of messages: a message laid out as the previous one, byte for byte but for the
    markers' stamps, poses and scales (a predictor sending the same people and steps again), is not walked,
    validated and grouped again; only its numbers are read, checked and assembled."""

    def __init__(self, compiled: bool = True) -> None:
        self._layout: _Layout | None = None
        self.compiled = compiled  # re-read in one compiled call once the kernels are loaded (False: numpy only)

    def read(self, data: bytes | bytearray | memoryview, planning_frame: str,
             use_marker_orientation: bool = False) -> ObstacleSnapshot:
        data = bytes(data)
        layout = self._layout
        if layout is not None and layout.options == (planning_frame, use_marker_orientation):
            snapshot = layout.reread(data, self.compiled)
            if snapshot is not None:
                return snapshot
        self._layout = None
        cols, places = _read_cdr(data, 100_000)
        grouping = _group(cols, planning_frame, use_marker_orientation)
        rows = grouping.rows
        snapshot = _assemble(grouping, cols.stamps[rows], cols.poses[rows, :3], cols.poses[rows, 3:],
                             cols.scales[rows], use_marker_orientation)
        if places is not None:
            self._layout = _Layout(data, places, grouping, (planning_frame, use_marker_orientation))
        return snapshot


class _Layout:
    """Where a decoded message's numbers are, and what everything else in it decided (MarkerArrayReader).

    "Laid out the same" compares exactly the bytes the decoder reads apart from the numbers: the marker
    count, the string lengths and contents (frame, ns, text), id, type and action, and the counts and
    lengths that make a marker plain. Padding (which serializers leave uninitialized), colours, lifetimes
    and the other fields the decoder skips may differ."""

    def __init__(self, data: bytes, places: _Places, grouping: _Grouping, options: tuple[str, bool]) -> None:
        self.options, self.grouping, self.size = options, grouping, len(data)
        heads, ints, plain = places.heads, places.ints, places.plain
        ns_at, tail_at, mesh_at = plain[:, 0], plain[:, 1], plain[:, 2]
        words = [heads + 8, ns_at, ints, ints + 4, ints + 8, *(tail_at[:, None] + 4 * _TAIL_WORDS).T,
                 tail_at + 48, *(mesh_at[:, None] + 4 * _MESH_WORDS).T]
        self.word_at = np.concatenate([np.array([4]), np.stack(words, axis=1).ravel()]) >> 2  # with the count
        strings = [(heads + 12, plain[:, 3]), (ns_at + 4, plain[:, 4]), (tail_at + 52, plain[:, 5])]
        starts = np.concatenate([at for at, _ in strings])
        lengths = np.concatenate([n for _, n in strings])  # every byte, the NUL too: "worldX" is not "world"
        offsets = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
        self.byte_at = np.concatenate([np.array([0, 1]), np.repeat(starts, lengths) + offsets])  # with the encoding
        self.word_values = np.frombuffer(data, dtype="<u4", count=self.size // 4)[self.word_at]
        self.byte_values = np.frombuffer(data, dtype=np.uint8)[self.byte_at]
        floats_at = ints + 12 + ((-8 - ints) & 7)  # each marker's pose and scale (float64, aligned in the payload)
        doubles_at = ((floats_at - 4) >> 3)[:, None] + np.arange(10)  # in the float64 view from byte 4
        self.checked_floats = doubles_at[grouping.checked]
        # each marker's numbers as reread checks them: positions within MAX_LENGTH, quaternions below 1e150 (so
        # their norms are finite too), scales positive and their containing ellipsoids within MAX_LENGTH
        below_1e150 = np.nextafter(1e150, 0.0)
        self.float_high = np.column_stack([np.full((len(grouping.checked), 3), MAX_LENGTH),
                                           np.full((len(grouping.checked), 4), below_1e150),
                                           np.repeat(grouping.scale_limit, 3, axis=1)])
        self.float_low = np.column_stack([-self.float_high[:, :7],
                                          np.full((len(grouping.checked), 3), np.nextafter(0.0, 1.0))])
        self.rows_in_checked = np.searchsorted(grouping.checked, grouping.rows)  # rows: some of checked, reordered
        self.kept_in_order = bool(np.array_equal(self.rows_in_checked, np.arange(len(grouping.checked))))
        self.position_at = doubles_at[grouping.rows][:, :3]
        self.stamp_words = heads[grouping.rows] >> 2
        self.nanosec_words = self.stamp_words + 1
        self.follows = None if grouping.follows.all() else grouping.follows  # None: one obstacle
        # the same checks and gathers as one compiled call (kernels.reread_numbers), for the usual options
        rows, checked = len(grouping.rows), len(grouping.checked)
        index = np.concatenate([[len(self.word_at), len(self.byte_at), checked, rows, len(grouping.starts)],
                                self.word_at, self.byte_at, self.checked_floats[:, 0], self.rows_in_checked,
                                self.stamp_words, grouping.follows, grouping.starts, [rows]]).astype(np.int64)
        expected = np.concatenate([self.word_values, self.byte_values]).astype(np.int64)
        limits = np.concatenate([self.float_low.ravel(), self.float_high.ravel()])
        factor = np.ascontiguousarray(grouping.factor[:, 0], dtype=np.float64)
        for a in (index, expected, limits, factor):
            a.setflags(write=False)
        self.kernel_inputs = None if options[1] else (index, expected, limits, factor, rows, len(grouping.starts))

    def reread(self, data: bytes, compiled: bool = True) -> ObstacleSnapshot | None:
        """The snapshot of data if it is laid out as this message and all its numbers are valid, else None
        (as few array calls as can be: this runs for every snapshot, its caches mostly cold). compiled: in one
        compiled call once the kernels are loaded (not with use_marker_orientation), else with numpy."""
        size = self.size
        if len(data) != size:
            return None
        if compiled and self.kernel_inputs is not None:
            index, expected, limits, factor, rows, obstacles = self.kernel_inputs
            found = kernels.reread_numbers(data, index, expected, limits, factor, rows, obstacles)
            if found is False:
                return None
            if found is not True:
                stamps, numbers = found
                positions, quat = numbers[:3 * rows].reshape(rows, 3), numbers[3 * rows:7 * rows].reshape(rows, 4)
                extents = numbers[7 * rows:10 * rows].reshape(rows, 3)
                largest = numbers[10 * rows:10 * rows + 3 * obstacles].reshape(obstacles, 3)
                return _snapshot(self.grouping, stamps, positions, quat, extents, largest, float(numbers[-1]), False)
        words = np.frombuffer(data, dtype="<u4", count=size // 4)
        if not ((words[self.word_at] == self.word_values).all()
                and (np.frombuffer(data, dtype=np.uint8)[self.byte_at] == self.byte_values).all()):
            return None
        doubles = np.frombuffer(data, dtype="<f8", offset=4, count=(size - 4) // 8)
        floats = doubles[self.checked_floats]
        if len(floats):
            # every number within its bounds (NaN is within none); else read again in full: it says which
            # marker is bad
            if not ((floats >= self.float_low) & (floats <= self.float_high)).all():
                return None
            quat = floats[:, 3:7]
            if self.options[1] and (np.sqrt(np.add.reduce(quat * quat, axis=1)) < 1e-9).any():
                return None
        grouping = self.grouping
        stamps = words.view("<i4")[self.stamp_words].astype(np.int64) * 1_000_000_000 + words[self.nanosec_words]
        if len(stamps) > 1:  # steps in another order, repeated or unstamped: grouped again in full
            steps = np.diff(stamps)
            if self.follows is not None:
                steps = steps[self.follows]
            if (len(steps) and steps.min() <= 0) or stamps.min() <= 0:
                return None
        elif len(stamps) and stamps[0] <= 0:
            return None
        kept = floats if self.kept_in_order else floats[self.rows_in_checked]
        return _assemble(grouping, stamps, doubles[self.position_at], kept[:, 3:7], kept[:, 7:], self.options[1])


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
def at_risk_msg(segments: list[int]) -> Int32MultiArray:
    """~/at_risk_segments as a message object: what at_risk_cdr's bytes are (the node publishes those)."""
    msg = Int32MultiArray()
    msg.data = array.array("i", segments)  # taken as it is (a list is checked value by value)
    return msg


def float_msg(value: float) -> Float64:
    """A Float64 output as a message object: what float64_cdr's bytes are (the node publishes those)."""
    return Float64(data=float(value))


# CDR_LE encapsulation, then an empty MultiArrayLayout (no dimensions, data_offset 0).
_AT_RISK_HEAD = CDR_LE + bytes(8)
_FLOAT64 = struct.Struct("<d")


def at_risk_cdr(segments: list[int]) -> bytes:
    """at_risk_msg(segments), serialized: the bytes rclpy's serialize_message gives (no trailing padding).

    Published as is (rclpy takes bytes as a serialized message): building and converting the message
    object took most of the verdict's publish. OverflowError beyond int32, as at_risk_msg."""
    try:
        return _AT_RISK_HEAD + struct.pack(f"<I{len(segments)}i", len(segments), *segments)
    except struct.error as exc:
        raise OverflowError(f"at-risk segments do not fit int32: {exc}") from None


def float64_cdr(value: float) -> bytes:
    """float_msg(value), serialized (std_msgs/Float64: the encapsulation, then the double)."""
    return CDR_LE + _FLOAT64.pack(float(value))


def cdr_stamp(stamp_ns: int) -> tuple[int, int]:
    """A builtin_interfaces/Time's (sec, nanosec) as CDR words: the int32 seconds wrapped to 32 bits, as rclpy
    writes a Time's (a clock set wrong, sim time), never an error; pack both "<II"."""
    return (stamp_ns // 1_000_000_000) & 0xFFFFFFFF, stamp_ns % 1_000_000_000


def cdr_string(text: str, padded: bool = False) -> bytes:
    """A CDR string as rclpy writes a str: the length (counting the terminating NUL), the UTF-8 bytes up to a
    NUL the text may hold, the NUL; padded: and zeros up to the next 4-byte boundary (for a string that starts
    on one and is followed by a string or a length)."""
    data = text.encode()
    if b"\x00" in data:
        data = data[:data.index(b"\x00")]
    return _U32_PACK(len(data) + 1) + data + (_NUL_AND_PADDING[len(data) & 3] if padded else b"\x00")


def diagnostics_cdr(judgement, stamp_ns: int, hardware_id: str) -> bytes:
    """A session Judgement as /diagnostics, serialized: a DiagnosticArray (header stamp, empty frame) of one
    DiagnosticStatus (level, DIAGNOSTIC_NAME, message, hardware_id, the values as KeyValue strings), the bytes
    rclpy's serialize_message gives. Building the message objects (a KeyValue per value) and converting them
    took a quarter of the node's work on a message that changed the verdict (bench/node_stages.py)."""
    values = judgement.values
    parts = [CDR_LE + _DIAGNOSTICS_HEAD.pack(*cdr_stamp(stamp_ns), 1, 1, judgement.level), _NAME_CDR,
             cdr_string(judgement.message, True), cdr_string(hardware_id, True), _U32_PACK(len(values))]
    for key, value in values.items():
        parts += (_key_cdr(key), cdr_string(str(value), True))
    if values:  # the message's last string: serialize_message ends at its NUL, without padding
        parts[-1] = cdr_string(str(value))
    return b"".join(parts)


@lru_cache(maxsize=256)
def _key_cdr(key: str) -> bytes:
    """A diagnostics key as a padded CDR string: the keys are the code's few names, the same every time."""
    return cdr_string(key, True)


# stamp, frame_id "" (length 1, its NUL, padding), one status, its level (padded: the name's length is 4-aligned)
_DIAGNOSTICS_HEAD = struct.Struct("<IIIx3xIB3x")
_U32_PACK = struct.Struct("<I").pack
_NUL_AND_PADDING = (b"\x00" * 4, b"\x00" * 3, b"\x00" * 2, b"\x00")  # after n bytes of text, by n mod 4
_NAME_CDR = cdr_string(DIAGNOSTIC_NAME, True)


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
