"""The one place where ROS messages meet the core: messages in, numpy/core types out, and back.

Message classes are imported here only (and in the node); the core never sees them. Every
conversion of input raises InputError naming the problem, so the node can fail safe.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA, Float64, Int32MultiArray
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from .errors import InputError
from .model import RobotModel
from .obstacles import ObstaclePrediction, make_obstacle
from .plan import Plan, make_plan
from .watchdog import Verdict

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
def plan_from_msg(msg: JointTrajectory, robot: RobotModel, fixed_joints: dict[str, float] | None = None) -> Plan:
    """A JointTrajectory as a core Plan (times = time_from_start). Raises InputError on bad input."""
    if not msg.points:
        raise InputError("plan has no points")
    times = [duration_s(p.time_from_start) for p in msg.points]
    positions = []
    for i, point in enumerate(msg.points):
        if len(point.positions) != len(msg.joint_names):
            raise InputError(f"plan point {i} has {len(point.positions)} positions for "
                             f"{len(msg.joint_names)} joint names")
        positions.append(list(point.positions))
    return make_plan(robot, list(msg.joint_names), times, positions, fixed_joints)


# ----------------------------------------------------------------- obstacles
@dataclass
class ObstacleSnapshot:
    """Obstacle predictions from one MarkerArray, times still absolute (ns) until a plan anchors them."""

    obstacles: list[tuple[str, np.ndarray, np.ndarray, np.ndarray, float, float | None]] = field(default_factory=list)
    # (id, stamps_ns (S,), positions (S, 3), full extents (3,) depth/width/height, roll, growth rate or None)
    delete_all: bool = False
    ignored_types: set[int] = field(default_factory=set)

    @property
    def newest_ns(self) -> int | None:
        return max((int(s[-1]) for _, s, *_ in self.obstacles), default=None)

    @property
    def oldest_ns(self) -> int | None:
        return min((int(s[0]) for _, s, *_ in self.obstacles), default=None)

    def anchored(self, plan_start_ns: int, growth_rate: float) -> list[ObstaclePrediction]:
        """Predictions on the plan's clock (seconds from the plan's start)."""
        out = []
        for oid, stamps, positions, extents, roll, own_growth in self.obstacles:
            t = (stamps - plan_start_ns) * 1e-9
            depth, width, height = extents
            rate = growth_rate if own_growth is None else max(own_growth, 0.0)
            out.append(make_obstacle(oid, width, height, depth, t, positions, rate, roll))
        return out


def _growth_of(text: str, where: str) -> float | None:
    """Optional per-obstacle growth in the marker text, `growth_rate=0.05` (m/s); else the node's parameter."""
    text = text.strip()
    if not text.startswith("growth_rate="):
        return None
    try:
        value = float(text.split("=", 1)[1])
    except ValueError as exc:
        raise InputError(f"{where}: cannot read '{text}' as growth_rate=<m/s>") from exc
    if not math.isfinite(value) or value < 0:
        raise InputError(f"{where}: growth_rate must be finite and >= 0, got {value}")
    return value


def _roll_of(q) -> float:
    """Roll (rotation about x) of a quaternion."""
    return math.atan2(2.0 * (q.w * q.x + q.y * q.z), 1.0 - 2.0 * (q.x * q.x + q.y * q.y))


def _quat_matrix(q) -> np.ndarray:
    w, x, y, z = q.w, q.x, q.y, q.z
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(norm) or norm < 1e-9:
        raise InputError("marker orientation is not a valid quaternion")
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def obstacles_from_markers(msg: MarkerArray, planning_frame: str, use_marker_orientation: bool = False,
                           max_markers: int = 100_000) -> ObstacleSnapshot:
    """Read the node's MarkerArray convention: one marker per (obstacle = ns, step = id).

    SPHERE scale is the ellipsoid's full extents (x depth, y width, z height); CUBE and CYLINDER are
    replaced by an ellipsoid that contains them. A size that varies between steps takes its largest
    value (never smaller than what was sent). With use_marker_orientation, an obstacle whose marker
    orientation differs from the frame of motion becomes a sphere of its largest semi-axis: always
    containing it, whatever it turns to between samples.
    """
    snapshot = ObstacleSnapshot()
    if len(msg.markers) > max_markers:
        raise InputError(f"obstacle message has {len(msg.markers)} markers; the limit is {max_markers}")
    groups: dict[str, list[tuple[int, np.ndarray, np.ndarray, object]]] = {}
    for index, marker in enumerate(msg.markers):
        if marker.action == Marker.DELETEALL:
            snapshot.delete_all = True
            groups.clear()
            continue
        if marker.action != Marker.ADD:  # DELETE of one marker: a snapshot replaces everything anyway
            continue
        if marker.type not in (Marker.SPHERE, Marker.CUBE, Marker.CYLINDER):
            snapshot.ignored_types.add(int(marker.type))
            continue
        where = f"obstacle marker {index} (ns '{marker.ns}', id {marker.id})"
        frame = marker.header.frame_id.lstrip("/")
        if frame and frame != planning_frame.lstrip("/"):
            raise InputError(f"{where} is in frame '{marker.header.frame_id}', not the planning frame "
                             f"'{planning_frame}' (no tf2 here: publish predictions in the planning frame)")
        p, sc = marker.pose.position, marker.scale
        position = (float(p.x), float(p.y), float(p.z))
        scale = (float(sc.x), float(sc.y), float(sc.z))
        # plain floats, not numpy, per marker: this runs for every marker of every snapshot
        if not all(map(math.isfinite, position)):
            raise InputError(f"{where} has a NaN or infinite position")
        if not all(math.isfinite(v) and v > 0 for v in scale):
            raise InputError(f"{where} has a non-positive or non-finite scale {list(scale)}")
        if marker.type == Marker.CUBE:
            scale = tuple(v * SQRT3 for v in scale)  # ellipsoid through the box's corners
        elif marker.type == Marker.CYLINDER:
            scale = tuple(v * SQRT2 for v in scale)  # ellipsoid containing the elliptic cylinder
        groups.setdefault(marker.ns or "obstacle", []).append(
            (stamp_ns(marker.header.stamp), position, scale, marker.pose.orientation, _growth_of(marker.text, where)))
    for oid, items in groups.items():
        items.sort(key=lambda item: item[0])
        stamps = np.fromiter((item[0] for item in items), dtype=np.int64, count=len(items))
        if np.any(np.diff(stamps) <= 0):
            raise InputError(f"obstacle '{oid}' has two predicted steps with the same stamp")
        if stamps[0] <= 0:
            raise InputError(f"obstacle '{oid}' has a zero or negative stamp: every step needs its absolute time")
        positions = np.array([item[1] for item in items], dtype=float)
        extents = np.max(np.array([item[2] for item in items], dtype=float), axis=0)
        roll = _roll_of(items[0][3])
        if use_marker_orientation:
            mats = [_quat_matrix(item[3]) for item in items]
            if any(not np.allclose(m, mats[0], atol=1e-6) for m in mats) or not np.allclose(mats[0], np.eye(3)):
                extents = np.full(3, extents.max())
                roll = 0.0
        rates = [item[4] for item in items if item[4] is not None]
        snapshot.obstacles.append((oid, stamps, positions, extents, roll, max(rates) if rates else None))
    return snapshot


def plan_msg_from_arrays(joint_names: list[str], times: np.ndarray, positions: np.ndarray, start_ns: int,
                         frame: str = "") -> JointTrajectory:
    """A JointTrajectory from arrays: header.stamp = the plan's start, time_from_start = times."""
    from trajectory_msgs.msg import JointTrajectoryPoint

    msg = JointTrajectory(joint_names=list(joint_names))
    msg.header.stamp, msg.header.frame_id = to_stamp(start_ns), frame
    for t, row in zip(times, positions, strict=True):
        ns = int(round(float(t) * 1e9))
        msg.points.append(JointTrajectoryPoint(positions=[float(v) for v in row],
                                               time_from_start=Duration(sec=ns // 1_000_000_000,
                                                                        nanosec=ns % 1_000_000_000)))
    return msg


def plan_to_msg(plan: Plan, start_ns: int, frame: str = "") -> JointTrajectory:
    """A core Plan back as the JointTrajectory it came from, stamped to start at start_ns."""
    return plan_msg_from_arrays(list(plan.joint_names), plan.times, plan.positions, start_ns, frame)


def obstacles_to_markers(obstacles: list[ObstaclePrediction], start_ns: int, frame: str = "") -> MarkerArray:
    """Predictions (plan clock) as the node's MarkerArray convention, growth carried in the text."""
    markers = []
    for ob in obstacles:
        half = 0.5 * ob.roll
        for step, (t, p) in enumerate(zip(ob.times, ob.positions, strict=True)):
            m = Marker(ns=ob.id, id=step, type=Marker.SPHERE, action=Marker.ADD, text=f"growth_rate={ob.growth_rate!r}")
            m.header.stamp, m.header.frame_id = to_stamp(start_ns + int(round(float(t) * 1e9))), frame
            m.pose.position = Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
            m.pose.orientation.w, m.pose.orientation.x = math.cos(half), math.sin(half)  # roll about x
            m.scale.x, m.scale.y, m.scale.z = ob.depth, ob.width, ob.height
            m.color = _color(1.0, 0.5, 0.0, 0.5)
            markers.append(m)
    return MarkerArray(markers=markers)


# ------------------------------------------------------------------- outputs
def at_risk_msg(segments: list[int]) -> Int32MultiArray:
    return Int32MultiArray(data=[int(s) for s in segments])


def float_msg(value: float) -> Float64:
    return Float64(data=float(value))


def diagnostics_msg(judgement, stamp: Time, hardware_id: str) -> DiagnosticArray:
    """A session Judgement as /diagnostics (one status, key-values as strings)."""
    status = DiagnosticStatus(level=bytes([judgement.level]), name=DIAGNOSTIC_NAME, message=judgement.message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=str(v)) for k, v in judgement.values.items()])
    out = DiagnosticArray(status=[status])
    out.header.stamp = stamp
    return out


def _color(r: float, g: float, b: float, a: float = 0.8) -> ColorRGBA:
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


def _time_color(fraction: float) -> ColorRGBA:
    """Blue (now) to yellow (end of plan), as the paper's figures colour time."""
    f = float(np.clip(fraction, 0.0, 1.0))
    return _color(f, 0.3 + 0.6 * f, 1.0 - f)


def _points(xyz: np.ndarray) -> list[Point]:
    return [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in np.asarray(xyz).reshape(-1, 3)]


def _thin(count: int, limit: int) -> slice:
    """Every k-th item so that at most `limit` remain: markers are for eyes, not for checking."""
    return slice(None, None, max(1, int(np.ceil(count / max(limit, 1)))))


def markers_msg(verdict: Verdict | None, sweep, obstacles: list[ObstaclePrediction], frame: str, stamp: Time,
                plan_duration: float, max_points: int = 4000) -> MarkerArray:
    """RViz markers: robot sweep coloured by time, obstacle sweeps, predicted collisions in red."""
    from . import conservative, paper

    def base(ns: str, mid: int, kind: int, size: float) -> Marker:
        m = Marker(ns=ns, id=mid, type=kind, action=Marker.ADD)
        m.header.frame_id, m.header.stamp = frame, stamp
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = float(size)
        return m

    duration = max(plan_duration, 1e-9)
    markers = [Marker(action=Marker.DELETEALL)]
    hits = base("collisions", 0, Marker.SPHERE_LIST, 0.05)
    hits.color = _color(1.0, 0.0, 0.0, 1.0)
    if isinstance(sweep, conservative.ConservativeSweep):
        robot = base("robot_sweep", 0, Marker.LINE_LIST, 0.01)
        rows = _thin(sweep.a.shape[0] * sweep.a.shape[1] * 2, max_points)
        k = np.arange(sweep.a.shape[0])[rows]
        ends = np.stack([sweep.a[k], sweep.b[k]], axis=2)  # (k, C, 2, 3): one line per capsule axis
        robot.points = _points(ends)
        colours = [_time_color((t - sweep.boundaries[0]) / duration) for t in sweep.slab_start[k]]
        robot.colors = [c for c in colours for _ in range(2 * sweep.a.shape[1])]
        markers.append(robot)
        for o in verdict.obstacles if verdict else []:
            detail = o.detail
            if isinstance(detail, conservative.ConservativeVerdict) and len(detail.colliding_slabs):
                slab = np.searchsorted(sweep.boundaries, detail.colliding_slabs.mean(axis=1), "right") - 1
                slab = np.clip(slab, 0, len(sweep.slab_start) - 1)
                caps = detail.colliding_capsules
                hits.points += _points(0.5 * (sweep.a[slab, caps] + sweep.b[slab, caps]))
    elif isinstance(sweep, paper.PaperSweep):
        robot = base("robot_sweep", 0, Marker.POINTS, 0.01)
        pts = sweep.points[_thin(len(sweep.points), max_points)]
        robot.points = _points(pts[:, :3])
        robot.colors = [_time_color((t - sweep.pose_times[0]) / duration) for t in pts[:, 3]]
        markers.append(robot)
        for o in verdict.obstacles if verdict else []:
            if isinstance(o.detail, paper.PaperVerdict):
                pts = o.detail.colliding_points
                hits.points += _points(pts[_thin(len(pts), 500), :3])
    for i, ob in enumerate(obstacles):
        m = base("obstacle_sweeps", i, Marker.SPHERE_LIST, float(min(ob.width, ob.height)))
        rows = _thin(len(ob.times), 200)
        m.points = _points(ob.positions[rows])
        m.colors = [_time_color(float(t) / duration) for t in ob.times[rows]]
        markers.append(m)
    markers.append(hits)
    return MarkerArray(markers=markers)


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
