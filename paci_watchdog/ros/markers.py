"""RViz markers of one judgement: the robot's sweep coloured by time, obstacle sweeps, possible
contacts in red. Rendering only: the methods say what to draw (`watchdog.SweepDrawing`).

`markers_cdr` writes the serialized MarkerArray directly from the arrays (what the node publishes:
a few thousand points as Point and ColorRGBA objects took about 10 ms to build and convert, holding
up the next snapshot); `markers_msg` builds the same markers as message objects.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from paci_watchdog.check.watchdog import SweepDrawing, thin
from paci_watchdog.core.obstacles import ObstaclePrediction
from paci_watchdog.ros import cdr


def _color(r: float, g: float, b: float, a: float = 0.8) -> ColorRGBA:
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


def _time_rgba(fractions: np.ndarray) -> np.ndarray:
    """(n, 4) r, g, b, a: blue (now) to yellow (end of plan), as the paper's figures colour time."""
    f = np.clip(np.asarray(fractions, dtype=float), 0.0, 1.0)
    return np.column_stack([f, 0.3 + 0.6 * f, 1.0 - f, np.full(len(f), 0.8)])


def points(xyz: np.ndarray) -> list[Point]:
    return [Point(x=x, y=y, z=z) for x, y, z in np.asarray(xyz, dtype=float).reshape(-1, 3).tolist()]


@dataclass(frozen=True)
class _Spec:
    """One marker to draw: everything else is the message's default."""

    ns: str
    id: int
    type: int
    size: float  # scale x, y and z
    color: tuple[float, float, float, float]  # the marker's colour (r, g, b, a)
    points: np.ndarray  # (n, 3)
    colors: np.ndarray | None  # (n, 4) per point, or None


_RED = (1.0, 0.0, 0.0, 1.0)
_NONE = (0.0, 0.0, 0.0, 0.0)


def _specs(drawing: SweepDrawing | None, obstacles: list[ObstaclePrediction],
           window: tuple[float, float]) -> list[_Spec]:
    """The markers of one judgement after the DELETEALL: robot sweep, obstacle sweeps, collisions."""
    t0, duration = window[0], max(window[1] - window[0], 1e-9)
    out = []
    hits = np.empty((0, 3))
    if drawing is not None:
        out.append(_Spec("robot_sweep", 0, Marker.LINE_LIST if drawing.robot_lines else Marker.POINTS, 0.01, _NONE,
                         np.asarray(drawing.robot_points, dtype=float).reshape(-1, 3),
                         _time_rgba((drawing.robot_times - t0) / duration)))
        hits = np.asarray(drawing.collision_points, dtype=float).reshape(-1, 3)
    for i, ob in enumerate(obstacles):
        rows = thin(len(ob.times), 200)
        out.append(_Spec("obstacle_sweeps", i, Marker.SPHERE_LIST, float(ob.extents[:, 1:].min()), _NONE,
                         np.asarray(ob.positions[rows], dtype=float).reshape(-1, 3),
                         _time_rgba((ob.times[rows] - t0) / duration)))
    out.append(_Spec("collisions", 0, Marker.SPHERE_LIST, 0.05, _RED, hits, None))
    return out


def _marker(ns: str, mid: int, kind: int, size: float, frame: str, stamp: Time) -> Marker:
    m = Marker(ns=ns, id=mid, type=kind, action=Marker.ADD)
    m.header.frame_id, m.header.stamp = frame, stamp
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = float(size)
    return m


def markers_msg(drawing: SweepDrawing | None, obstacles: list[ObstaclePrediction], frame: str, stamp: Time,
                window: tuple[float, float]) -> MarkerArray:
    """The markers of one judgement (a DELETEALL first: each message replaces the last)."""
    markers = [Marker(action=Marker.DELETEALL)]
    for spec in _specs(drawing, obstacles, window):
        m = _marker(spec.ns, spec.id, spec.type, spec.size, frame, stamp)
        if spec.color != _NONE:
            m.color = _color(*spec.color)
        m.points = points(spec.points)
        if spec.colors is not None:
            m.colors = [ColorRGBA(r=r, g=g, b=b, a=a) for r, g, b, a in spec.colors.tolist()]
        markers.append(m)
    return MarkerArray(markers=markers)


_POSE_AND_SCALE = struct.Struct("<10d")
_COLOR_LIFETIME_LOCKED = struct.Struct("<4fiI?")
_IDS = struct.Struct("<iii")
_STAMP = struct.Struct("<II")
_EMPTY_TEXTURE = struct.Struct("<iI")


def _marker_cdr(out: cdr.Writer, stamp: tuple[int, int], frame: str, ns: str, mid: int, kind: int, action: int,
                size: float, color: tuple[float, float, float, float], xyz: np.ndarray,
                rgba: np.ndarray | None) -> None:
    """One visualization_msgs/Marker of identity pose and cubic scale, field after field."""
    out.pack(4, _STAMP, *stamp)  # header (cdr.stamp_words)
    out.string(frame)
    out.string(ns)
    out.pack(4, _IDS, mid, kind, action)
    out.pack(8, _POSE_AND_SCALE, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, size, size, size)  # pose (identity), scale
    out.pack(4, _COLOR_LIFETIME_LOCKED, *color, 0, 0, False)  # color, lifetime, frame_locked
    out.u32(len(xyz))  # points
    if len(xyz):
        out.raw(np.ascontiguousarray(xyz, dtype="<f8").tobytes(), 8)
    count = 0 if rgba is None else len(rgba)
    out.u32(count)  # colors
    if count:
        out.raw(np.ascontiguousarray(rgba, dtype="<f4").tobytes())
    out.string("")  # texture_resource
    out.pack(4, _EMPTY_TEXTURE, 0, 0)  # texture: header.stamp, header.frame_id, format, data
    out.string("")
    out.string("")
    out.u32(0)
    out.u32(0)  # uv_coordinates
    out.string("")  # text
    out.string("")  # mesh_resource
    out.string("")  # mesh_file: filename, data
    out.u32(0)
    out.raw(b"\x00")  # mesh_use_embedded_materials


def markers_cdr(drawing: SweepDrawing | None, obstacles: list[ObstaclePrediction], frame: str, stamp_ns: int,
                window: tuple[float, float]) -> bytes:
    """markers_msg's MarkerArray, serialized (CDR, as rclpy publishes and rosbag2 records it)."""
    specs = _specs(drawing, obstacles, window)
    stamp = cdr.stamp_words(stamp_ns)
    out = cdr.Writer()
    out.u32(len(specs) + 1)
    _marker_cdr(out, (0, 0), "", "", 0, Marker.ARROW, Marker.DELETEALL, 0.0, _NONE, np.empty((0, 3)), None)
    for s in specs:
        _marker_cdr(out, stamp, frame, s.ns, s.id, s.type, Marker.ADD, s.size, s.color, s.points, s.colors)
    return out.bytes()
