"""Obstacle ingest: MarkerArray (objects or CDR bytes) -> snapshot -> predictions on the plan's clock.

Geometry is checked against shapes built here by hand (the marker's own axes and sizes), never
against the code under test: whatever the conversion does, the ellipsoid the core judges must
contain the one that was sent.
"""

from __future__ import annotations

import copy
import itertools
import math
import operator

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from visualization_msgs.msg import Marker, MarkerArray, UVCoordinate

from paci_watchdog.check import kernels
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.limits import MAX_LENGTH
from paci_watchdog.ros import marker_decode
from paci_watchdog.ros.build import obstacles_to_markers, plan_msg_from_arrays, to_stamp
from paci_watchdog.ros.cdr import jazzy_typestore
from paci_watchdog.ros.decode import plan_message
from paci_watchdog.ros.marker_cdr import _read_cdr, marker_columns, read_marker_array_cdr
from paci_watchdog.ros.marker_decode import MarkerArrayReader, obstacles_from_markers
from paci_watchdog.session.session import ERROR, OK, SessionConfig, WatchdogSession
from paci_watchdog.session.snapshot import MarkerObstacle, ObstacleSnapshot
from test.feeding import edge

T0 = 1_800_000_000 * 1_000_000_000
STEP_NS = 100_000_000


def _marker(ns: str, step: int, position, scale, quat=(0.0, 0.0, 0.0, 1.0), kind: int = Marker.SPHERE,
            text: str = "", frame: str = "world", stamp: int | None = None) -> Marker:
    m = Marker(ns=ns, id=step, type=kind, action=Marker.ADD, text=text)
    m.header.stamp = to_stamp(T0 + step * STEP_NS if stamp is None else stamp)
    m.header.frame_id = frame
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in position)
    m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = (float(v) for v in quat)
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in scale)
    return m


def _roll_quat(roll: float) -> tuple[float, float, float, float]:
    return (math.sin(0.5 * roll), 0.0, 0.0, math.cos(0.5 * roll))


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)


def _sphere_directions(count: int = 1500) -> np.ndarray:
    k = np.arange(count) + 0.5
    polar = np.arccos(1 - 2 * k / count)
    azimuth = np.pi * (1 + 5 ** 0.5) * k
    return np.column_stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)])


def _contains(ob, t: float, centre, axes: np.ndarray, semi) -> bool:
    """Does the prediction's ellipsoid at t hold the ellipsoid (centre, axes as columns, semi-axes)?"""
    points = np.asarray(centre) + (_sphere_directions() * np.asarray(semi)) @ axes.T
    frame = ob.frames[ob.segment_index(np.array([t]))][0]
    core_semi = 0.5 * ob.extents_at(np.array([t]))[0] + ob.growth(np.array([t]))[0]
    local = (points - ob.centre(np.array([t]))[0]) @ frame
    return bool(np.all(np.sum((local / core_semi) ** 2, axis=1) <= 1 + 1e-9))


def _predictions(markers: list[Marker], **options) -> list:
    snapshot = obstacles_from_markers(MarkerArray(markers=markers), "world", **options)
    return snapshot.anchored(T0, 0.0)


# ------------------------------------------------------- 1. per-step extents
def test_each_marker_scale_is_that_steps_extents_cube_and_cylinder_contained():
    scales = [(0.2, 0.3, 0.4), (0.5, 0.6, 0.7), (0.3, 0.2, 0.1)]
    kinds = [Marker.SPHERE, Marker.CUBE, Marker.CYLINDER]
    markers = [_marker("p", k, (k * 0.1, 0.0, 1.0), s, kind=kind) for k, (s, kind) in enumerate(zip(scales, kinds,
                                                                                                      strict=True))]
    (ob,) = _predictions(markers)
    factor = [1.0, math.sqrt(3.0), math.sqrt(2.0)]  # through a box's corners; around an elliptic cylinder
    expected = np.array(scales) * np.array(factor)[:, None]
    np.testing.assert_allclose(ob.extents_at(ob.times), expected, rtol=1e-12)
    np.testing.assert_allclose(ob.extents_at(np.array([0.05]))[0], 0.5 * (expected[0] + expected[1]))
    assert (ob.depth, ob.width, ob.height) == pytest.approx(expected.max(axis=0))  # scalar size: the largest
    # a box's corners lie in its ellipsoid (full extents = scale * sqrt 3)
    corners = 0.5 * np.array(scales[1]) * np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                                                   for sz in (-1, 1)])
    assert np.all(np.sum((corners / (0.5 * expected[1])) ** 2, axis=1) <= 1 + 1e-12)


def test_a_single_marker_is_a_standing_obstacle():
    (ob,) = _predictions([_marker("post", 0, (1.0, 2.0, 0.5), (0.3, 0.4, 1.8))])
    times = np.array([-5.0, 0.0, 7.0])
    np.testing.assert_allclose(ob.centre(times), [[1.0, 2.0, 0.5]] * 3)
    np.testing.assert_allclose(ob.extents_at(times), [[0.3, 0.4, 1.8]] * 3)


def test_per_step_extents_round_trip_through_markers():
    from paci_watchdog.core.obstacles import make_obstacle

    sizes = np.array([[0.3, 0.45, 1.7], [0.4, 0.55, 1.8], [0.5, 0.65, 1.9]])
    sent = make_obstacle("p", 0.65, 1.9, 0.5, [0.0, 0.1, 0.2], [[0, 0, 1], [0.1, 0, 1], [0.2, 0, 1]], 0.05,
                         extents=sizes)
    (back,) = obstacles_from_markers(obstacles_to_markers([sent], T0), "world").anchored(T0, 0.0)
    np.testing.assert_allclose(back.extents, sizes)
    assert back.growth_rate == 0.05


def _made(snapshot, plan_start_ns: int, growth_rate: float) -> list:
    """The predictions make_obstacle makes of a snapshot (what anchored() must give, or raise)."""
    from paci_watchdog.core.obstacles import make_obstacle

    out = []
    for o in snapshot.obstacles:
        depth, width, height = o.largest_extents
        rate = growth_rate if o.growth_rate is None else max(o.growth_rate, 0.0)
        out.append(make_obstacle(o.id, width, height, depth, (o.stamps_ns - plan_start_ns) * 1e-9, o.positions,
                                 rate, o.roll, extents=o.extents))
    return out


@pytest.mark.parametrize("orientation", [False, True])
def test_anchored_predictions_are_what_make_obstacle_makes(orientation):
    rng = np.random.default_rng(3)
    markers = []
    for i in range(6):  # rolls equal, differing, or turning (with use_marker_orientation), growth given or not
        roll = [0.0, 0.3, None][i % 3]
        for k in range(int(rng.integers(1, 9))):
            quat = _roll_quat(roll if roll is not None else 0.4 * k)
            markers.append(_marker(f"o{i}", k, rng.normal(size=3), rng.uniform(0.1, 1.0, 3), quat,
                                   kind=[Marker.SPHERE, Marker.CUBE, Marker.CYLINDER][k % 3],
                                   text="growth_rate=0.2" if i % 2 else ""))
    for raw in (False, True):
        msg = MarkerArray(markers=markers)
        snapshot = obstacles_from_markers(read_marker_array_cdr(serialize_message(msg)) if raw else msg,
                                               "world", orientation)
        for start in (T0, T0 + 123_456_789, T0 - 10**12):
            got, want = snapshot.anchored(start, 0.05), _made(snapshot, start, 0.05)
            assert len(got) == len(want) == 6
            for g, w in zip(got, want, strict=True):
                assert (g.id, g.width, g.height, g.depth, g.growth_rate, g.roll) == (
                    w.id, w.width, w.height, w.depth, w.growth_rate, w.roll)
                assert all(type(v) is float for v in (g.width, g.height, g.depth, g.growth_rate, g.roll))
                for name in ("times", "positions", "extents"):
                    np.testing.assert_array_equal(getattr(g, name), getattr(w, name))


def test_anchoring_refuses_what_make_obstacle_refuses():
    # the markers refuse a box whose containing ellipsoid (x sqrt 3) is beyond MAX_LENGTH; a snapshot made
    # otherwise is refused when anchored, as make_obstacle refuses it
    with pytest.raises(InputError, match="huge scale"):
        obstacles_from_markers(MarkerArray(markers=[_marker("box", 0, (0, 0, 1), (9e4, 0.3, 0.3),
                                                                 kind=Marker.CUBE)]), "world")
    huge = ObstacleSnapshot([MarkerObstacle("box", np.array([T0]), np.array([[0.0, 0.0, 1.0]]),
                                                      np.array([[9e4 * 3 ** 0.5, 0.3, 0.3]]), 0.0, None)])
    with pytest.raises(InputError, match="depth must be a positive length"):
        _made(huge, T0, 0.0)
    with pytest.raises(InputError, match="depth must be a positive length"):
        huge.anchored(T0, 0.0)
    close = obstacles_from_markers(MarkerArray(markers=[_marker("p", k, (k, 0, 1), (0.3, 0.3, 0.3),
                                                                     stamp=T0 + k) for k in range(2)]), "world")
    far = -10**18  # seen from a plan starting this far away, stamps 1 ns apart are one float
    with pytest.raises(InputError, match="sample times must increase strictly"):
        _made(close, far, 0.0)
    with pytest.raises(InputError, match="sample times must increase strictly"):
        close.anchored(far, 0.0)
    assert len(close.anchored(T0, 0.0)[0].times) == 2


def test_stamps_within_2_50_ns_of_the_plan_start_keep_their_order_in_seconds():
    """anchored() does not compare the times of a decoded snapshot whose stamps all lie within 2**50 ns (13
    days) of the plan's start: steps of 1 ns cannot round together there. The claim, checked on the floats
    themselves (and shown to fail where the stamps are further away), and anchored() at both edges."""
    rng = np.random.default_rng(5)
    offsets = np.concatenate([rng.integers(-(2**50) + 1, 2**50 - 1, 200_000), 2**50 - 2 - np.arange(1000),
                              -(2**50) + 1 + np.arange(1000)])
    assert (((offsets + 1) * 1e-9) > (offsets * 1e-9)).all()
    far = 2**54 + rng.integers(0, 2**40, 10_000)
    assert not (((far + 1) * 1e-9) > (far * 1e-9)).all()  # beyond the bound the order is lost
    for start in (T0 - (2**50 - 100), T0 + 2**50 - 100):
        close = obstacles_from_markers(MarkerArray(markers=[_marker("p", k, (k, 0, 1), (0.3, 0.3, 0.3),
                                                                         stamp=T0 + k) for k in range(50)]), "world")
        (got,), (want,) = close.anchored(start, 0.0), _made(close, start, 0.0)
        np.testing.assert_array_equal(got.times, want.times)
        assert (np.diff(got.times) > 0).all()
    with pytest.raises(InputError, match="sample times must increase strictly"):  # 2**54 ns away: compared
        close.anchored(T0 - 2**54, 0.0)


# ------------------------------------------------------------- 2. roll per marker
def test_equal_rolls_are_kept_exactly():
    markers = [_marker("p", k, (0.1 * k, 0, 1), (0.3, 0.8, 0.2), _roll_quat(0.4)) for k in range(3)]
    (ob,) = _predictions(markers)
    assert ob.roll == pytest.approx(0.4)
    np.testing.assert_allclose(ob.extents, [[0.3, 0.8, 0.2]] * 3)


def test_rolls_that_differ_per_marker_give_a_shape_containing_every_step():
    rolls = [0.0, 0.5 * math.pi, 1.0]
    scale = (0.3, 0.9, 0.2)  # flat: width 0.9, height 0.2
    markers = [_marker("p", k, (0.1 * k, 0, 1), scale, _roll_quat(r)) for k, r in enumerate(rolls)]
    (ob,) = _predictions(markers)
    for k, roll in enumerate(rolls):
        # moving along +x: T = x, N = z x T = y, B = z; the marker's roll turns N and B about x
        axes = _rot_x(roll)
        assert _contains(ob, 0.1 * k, (0.1 * k, 0, 1), axes, 0.5 * np.array(scale)), k
        if k + 1 < len(rolls):  # between two steps, at either step's roll
            for r in (roll, rolls[k + 1]):
                assert _contains(ob, 0.1 * k + 0.05, (0.1 * k + 0.05, 0, 1), _rot_x(r), 0.5 * np.array(scale))
    np.testing.assert_allclose(ob.extents[:, 0], 0.3)  # depth along the motion is not inflated


# --------------------------------------------------- 3. use_marker_orientation
def test_identity_orientation_keeps_the_long_axis_along_world_x_while_moving_along_y():
    scale = np.array([1.2, 0.2, 0.3])  # depth 1.2 along the marker's x = world x
    markers = [_marker("p", k, (0.0, 0.2 * k, 1.0), scale) for k in range(4)]
    (ob,) = _predictions(markers, use_marker_orientation=True)
    for k in range(4):
        assert _contains(ob, 0.1 * k, (0.0, 0.2 * k, 1.0), np.eye(3), 0.5 * scale), k
    assert np.all(0.5 * ob.extents >= 0.5 * scale.max() - 1e-12)  # never smaller than what was sent


def test_the_session_judges_the_containing_shape_with_use_marker_orientation(ur5):
    scale = np.array([1.2, 0.2, 0.3])
    session = WatchdogSession(ur5, SessionConfig(use_marker_orientation=True, prediction_timeout=30.0))
    edge(session).on_plan(plan_msg_from_arrays(list(ur5.joint_names), np.array([0.0, 1.0]), np.zeros((2, 6)), T0),
                    T0)
    markers = MarkerArray(markers=[_marker("p", k, (3.0, 0.2 * k, 1.0), scale) for k in range(4)])
    edge(session).on_obstacles(serialize_message(markers), T0)  # the node's raw path
    judgement = session.judge(T0)
    assert judgement.level == OK
    (ob,) = judgement.obstacles
    for k in range(4):
        assert _contains(ob, 0.1 * k, (3.0, 0.2 * k, 1.0), np.eye(3), 0.5 * scale), k


def test_marker_orientation_equal_to_the_motion_frame_is_exact():
    # moving along +y, the frame of motion is T = y, N = z x y = -x, B = z: with roll 0.3 about T
    axes = np.column_stack([[0, 1, 0], [-1, 0, 0], [0, 0, 1]]) @ _rot_x(0.3)
    w = math.sqrt(max(0.0, 1 + np.trace(axes))) / 2
    quat = ((axes[2, 1] - axes[1, 2]) / (4 * w), (axes[0, 2] - axes[2, 0]) / (4 * w),
            (axes[1, 0] - axes[0, 1]) / (4 * w), w)
    scale = np.array([0.6, 0.3, 0.2])
    markers = [_marker("p", k, (0.0, 0.1 * k, 1.0), scale, quat) for k in range(3)]
    (ob,) = _predictions(markers, use_marker_orientation=True)
    np.testing.assert_allclose(ob.extents, [scale] * 3)  # expressed as it was sent: no sphere
    for k in range(3):
        assert _contains(ob, 0.1 * k, (0.0, 0.1 * k, 1.0), axes, 0.5 * scale)
    # identity on a standing obstacle is the default frame: exact too
    (standing,) = _predictions([_marker("s", 0, (1, 1, 1), scale)], use_marker_orientation=True)
    np.testing.assert_allclose(standing.extents, [scale])


# ------------------------------------------------------------- 4. CDR decode
def _busy_markers() -> MarkerArray:
    """Markers using every variable-length field, so the CDR walk has to skip each one."""
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA

    markers = []
    for k in range(7):
        m = _marker(f"ob{k % 3}", k, (k, -k, 0.5 * k), (0.1 + k, 0.2, 0.3), _roll_quat(0.1 * k),
                    kind=[Marker.SPHERE, Marker.CUBE, Marker.CYLINDER, Marker.ARROW][k % 4],
                    text=["", "growth_rate=0.1", "héllo ✓", "x" * 13][k % 4], frame=["world", "", "/world"][k % 3])
        if k == 1:
            m.points = [Point(x=1.0, y=2.0, z=3.0)] * 3
        if k == 2:
            m.colors = [ColorRGBA(r=1.0)] * 2
            m.texture_resource = "package://tex"
            m.texture.header.frame_id = "cam"
            m.texture.format = "png"
            m.texture.data = list(range(11))
        if k == 3:
            m.uv_coordinates = [UVCoordinate(u=0.5, v=0.25)] * 5
            m.mesh_resource = "package://mesh.dae"
            m.mesh_file.filename = "m.stl"
            m.mesh_file.data = list(range(9))
            m.mesh_use_embedded_materials = True
        if k == 4:
            m.action = Marker.DELETE
        markers.append(m)
    markers[5].header.stamp.sec = -3
    return MarkerArray(markers=markers)


def test_cdr_bytes_decode_to_the_message_fields():
    msg = _busy_markers()
    columns = read_marker_array_cdr(serialize_message(msg))
    m = msg.markers
    assert columns.stamps.tolist() == [x.header.stamp.sec * 10**9 + x.header.stamp.nanosec for x in m]
    assert columns.frames.tolist() == [x.header.frame_id for x in m]
    assert columns.ns.tolist() == [x.ns for x in m] and columns.texts.tolist() == [x.text for x in m]
    assert columns.ids.tolist() == [x.id for x in m] and columns.types.tolist() == [x.type for x in m]
    assert columns.actions.tolist() == [x.action for x in m]
    np.testing.assert_array_equal(columns.poses, [[x.pose.position.x, x.pose.position.y, x.pose.position.z,
                                                   x.pose.orientation.x, x.pose.orientation.y, x.pose.orientation.z,
                                                   x.pose.orientation.w] for x in m])
    np.testing.assert_array_equal(columns.scales, [[x.scale.x, x.scale.y, x.scale.z] for x in m])
    _columns_equal(columns, marker_columns(msg))


def _columns_equal(got, want) -> None:
    for name in ("stamps", "frames", "ns", "ids", "types", "actions", "poses", "scales", "texts"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_markers_repeating_one_layout_decode_as_each_one_does(data):
    """Runs of markers with one layout (taken at once, not walked) among odd ones: strings of other
    lengths or contents, markers whose length is not a multiple of 8 (layouts alternate), busy ones."""
    busy = _busy_markers().markers
    markers = []
    for _ in range(data.draw(st.integers(1, 6))):
        ns = data.draw(st.sampled_from(["p", "p0", "p1", "pp", "person", "", "é"]))
        frame = data.draw(st.sampled_from(["world", "", "/world", "wor"]))
        text = data.draw(st.sampled_from(["", "growth_rate=0.05", "growth_rate=0.10", "xyz"]))
        vary = data.draw(st.sampled_from(["none", "ns", "text"]))
        for k in range(data.draw(st.integers(1, 40))):
            m = _marker(ns if vary != "ns" else f"{ns}{k % 3}", k, (k, 0.5, 1.0), (0.3, 0.4, 0.5 + k), frame=frame,
                        text=text if vary != "text" else f"{text}{k % 2}")
            markers.append(m)
        if data.draw(st.booleans()):
            markers.append(busy[data.draw(st.integers(0, len(busy) - 1))])
    msg = MarkerArray(markers=markers)
    raw = serialize_message(msg)
    _columns_equal(read_marker_array_cdr(raw), marker_columns(msg))
    cut = data.draw(st.integers(0, len(raw) - 1))
    with pytest.raises(InputError):
        read_marker_array_cdr(raw[:cut])


def _snapshot_or_reason(decode):
    try:
        snapshot = decode()
    except InputError as exc:
        return str(exc)
    obstacles = [(o.id, o.stamps_ns.tolist(), o.positions.tolist(), o.extents.tolist(), o.roll, o.growth_rate)
                 for o in snapshot.obstacles]
    anchored = [(p.width, p.height, p.depth, p.times.tolist()) for p in snapshot.anchored(T0, 0.05)]
    return obstacles, anchored, snapshot.ignored_types, snapshot.delete_all


def _reader(compiled: bool) -> MarkerArrayReader:
    """A reader whose re-read of a known layout is the compiled one (the kernels loaded first: the node's
    usual path) or the numpy one (the node's until they load, and with use_marker_orientation)."""
    if compiled:
        assert kernels.ready(), kernels.compile_error
    return MarkerArrayReader(compiled=compiled)


NUMBER_CHANGES = {
    "moved": lambda m, rng: setattr(m.pose.position, "x", float(rng.normal())),
    "resized": lambda m, rng: setattr(m.scale, "y", float(rng.uniform(0.1, 2.0))),
    "turned": lambda m, rng: setattr(m.pose.orientation, "x", float(rng.normal())),
    "restamped": lambda m, rng: setattr(m.header, "stamp", to_stamp(T0 + int(rng.integers(-5, 5)) * STEP_NS)),
    "later": lambda m, rng: setattr(m.header.stamp, "sec", m.header.stamp.sec + 1),
    "nan": lambda m, rng: setattr(m.pose.position, "z", math.nan),
    "flat": lambda m, rng: setattr(m.scale, "z", 0.0),
    "huge quaternion": lambda m, rng: setattr(m.pose.orientation, "w", 1e200),
    "no quaternion": lambda m, rng: [setattr(m.pose.orientation, a, 0.0) for a in "xyzw"],
    "unstamped": lambda m, rng: setattr(m.header, "stamp", to_stamp(0)),
    "renamed": lambda m, rng: setattr(m, "ns", m.ns + "x"),
    "retyped": lambda m, rng: setattr(m, "type", Marker.CUBE if m.type != Marker.CUBE else Marker.ARROW),
    "cleared": lambda m, rng: setattr(m, "action", Marker.DELETEALL),
    "other frame": lambda m, rng: setattr(m.header, "frame_id", "camera"),
    "far": lambda m, rng: setattr(m.pose.position, "y", 2e5),
    "huge": lambda m, rng: setattr(m.scale, "x", 2e5),
    "huge for a cube": lambda m, rng: setattr(m.scale, "x", 7e4),  # within MAX_LENGTH, not times sqrt 3
    "recoloured": lambda m, rng: setattr(m.color, "g", 0.5),
}


@pytest.mark.filterwarnings("ignore:overflow encountered")  # the huge quaternion
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_a_stream_of_snapshots_decodes_as_each_message_alone(compiled, data):
    """MarkerArrayReader reuses the layout of the last message for the next one laid out the same: every
    message of a stream must give what decoding it alone gives, its snapshot or its reason."""
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    orientation = data.draw(st.booleans())  # True: the numpy re-read either way
    markers = [_marker(f"p{i}", k, rng.normal(size=3), rng.uniform(0.1, 1.0, 3), _roll_quat(0.1 * i),
                       kind=[Marker.SPHERE, Marker.CUBE, Marker.CYLINDER][(i + k) % 3],
                       text="growth_rate=0.1" if i == 1 else "")
               for i in range(data.draw(st.integers(1, 4))) for k in range(data.draw(st.integers(1, 12)))]
    if data.draw(st.booleans()):  # steps out of stamp order, obstacles interleaved
        markers = markers[::-1] if data.draw(st.booleans()) else markers[::2] + markers[1::2]
    if data.draw(st.booleans()):  # what comes before a DELETEALL is checked, not kept
        markers.insert(data.draw(st.integers(0, len(markers))), Marker(action=Marker.DELETEALL))
    reader = _reader(compiled)
    for _ in range(8):  # the people move on (numbers only); now and then one message is odd
        for _ in range(data.draw(st.integers(0, 3))):
            change = data.draw(st.sampled_from(["moved", "resized", "turned", "later"]))
            marker = markers[data.draw(st.integers(0, len(markers) - 1))]
            if marker.action == Marker.ADD:
                NUMBER_CHANGES[change](marker, rng)
        sent = markers
        if data.draw(st.integers(0, 3)) == 0:
            sent = [copy.deepcopy(m) for m in markers]
            change = data.draw(st.sampled_from(sorted(NUMBER_CHANGES)))
            NUMBER_CHANGES[change](sent[data.draw(st.integers(0, len(sent) - 1))], rng)
        raw = serialize_message(MarkerArray(markers=sent))
        if data.draw(st.integers(0, 9)) == 0:
            raw = raw[:data.draw(st.integers(0, len(raw) - 1))]
        alone = _snapshot_or_reason(lambda raw=raw: obstacles_from_markers(read_marker_array_cdr(raw),
                                                                                 "world", orientation))
        assert _snapshot_or_reason(lambda raw=raw: reader.read(raw, "world", orientation)) == alone


_JUST_BELOW_1E150 = math.nextafter(1e150, 0.0)
_LIMIT = {"sphere": MAX_LENGTH, "cube": MAX_LENGTH / math.sqrt(3.0),  # the containing ellipsoid's
          "cylinder": MAX_LENGTH / math.sqrt(2.0)}                        # semi-axes within MAX_LENGTH
# the obstacle's steps (mixed shapes and sizes) among markers the re-read does not check: index in the message
_STEP_AT = {"sphere": 0, "cube": 2, "cylinder": 4, "last": 6}


def _mixed_markers() -> list[Marker]:
    kinds = [Marker.SPHERE, Marker.CUBE, Marker.CYLINDER, Marker.SPHERE]
    steps = [_marker("p", k, (0.1 * k, 0.2, 1.0), (0.3 + 0.1 * k, 0.4, 0.5 + 0.2 * k), kind=kind)
             for k, kind in enumerate(kinds)]
    arrow = _marker("arrow", 0, (0.0, 0.0, 0.0), (1.0, 0.1, 0.1), kind=Marker.ARROW)  # not an obstacle
    gone = Marker(ns="gone", id=3, action=Marker.DELETE)
    last = _marker("p", 4, (0.5, 0.2, 1.0), (0.7, 0.4, 0.9), kind=Marker.CUBE)
    return [steps[0], arrow, steps[1], gone, steps[2], steps[3], last]


@pytest.mark.filterwarnings("ignore:overflow encountered")  # quaternions near 1e150
@pytest.mark.parametrize("step, field, value", [
    ("cube", "pose.position.x", MAX_LENGTH),
    ("cube", "pose.position.x", math.nextafter(MAX_LENGTH, math.inf)),
    ("cylinder", "pose.position.y", -MAX_LENGTH),
    ("cylinder", "pose.position.y", math.nextafter(-MAX_LENGTH, -math.inf)),
    ("last", "pose.position.z", math.nan), ("sphere", "pose.position.z", math.inf),
    ("cube", "pose.orientation.w", _JUST_BELOW_1E150), ("cube", "pose.orientation.w", 1e150),
    ("last", "pose.orientation.x", -1e150), ("sphere", "pose.orientation.w", 1e200),
    ("cylinder", "pose.orientation.z", -1e300), ("cube", "pose.orientation.x", math.inf),
    ("last", "pose.orientation.y", math.nan), ("sphere", "scale.x", 0.0), ("cube", "scale.x", -0.0),
    ("cylinder", "scale.y", 5e-324), ("last", "scale.y", -5e-324), ("last", "scale.z", math.nan),
    *((step, "scale.z", value) for step in ("sphere", "cube", "cylinder")
      for value in (_LIMIT[step], math.nextafter(_LIMIT[step], math.inf), _LIMIT["sphere"]))])
@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_a_reread_never_accepts_a_number_that_decoding_alone_refuses(monkeypatch, compiled, step, field, value):
    """The re-read of a known layout checks the numbers itself, against bounds per marker and column
    (positions, quaternions, scales up to the limit of that step's shape): at each bound and just past it, in
    one step of an obstacle of mixed shapes among markers it does not check, the reader gives what decoding
    the message alone gives, the snapshot or the reason; what it accepts, it accepts without a walk."""
    markers = _mixed_markers()
    reader = _reader(compiled)
    reader.read(serialize_message(MarkerArray(markers=markers)), "world")  # the layout to re-read
    owner, name = field.rsplit(".", 1)
    setattr(operator.attrgetter(owner)(markers[_STEP_AT[step]]), name, value)
    raw = serialize_message(MarkerArray(markers=markers))
    alone = _snapshot_or_reason(lambda: obstacles_from_markers(read_marker_array_cdr(raw), "world"))
    walks = _count_walks(monkeypatch)
    assert _snapshot_or_reason(lambda: reader.read(raw, "world")) == alone
    # a valid number is re-read, never walked again; but for quaternions from 1e150 on (which decoding alone
    # takes when their norm is finite: the re-read's bound is tighter, it then walks)
    assert len(walks) == (isinstance(alone, str) or (name in "xyzw" and abs(value) >= 1e150))


def _count_walks(monkeypatch) -> list:
    """One item per message decoded in full (walked) from now on."""
    walks: list = []
    read_cdr = _read_cdr
    monkeypatch.setattr(marker_decode, "_read_cdr", lambda *args: walks.append(1) or read_cdr(*args))
    return walks


@pytest.mark.filterwarnings("ignore:overflow encountered")
@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_every_byte_changed_alone_reads_as_decoding_the_message_alone(compiled):
    """Each byte of a message changed on its own (its lowest bit, then its highest), the message before it
    known: the re-read gives what decoding the changed message alone gives, the snapshot or the reason. So
    no byte the decoder reads (string contents, lengths, counts, types, actions, numbers) escapes the re-read's
    comparison or checks, whichever byte it is; padding, colours and lifetimes may change freely."""
    markers = _mixed_markers()
    markers[0].text = "growth_rate=0.2"
    good = serialize_message(MarkerArray(markers=markers))
    reader = _reader(compiled)
    unchanged = _snapshot_or_reason(lambda: obstacles_from_markers(read_marker_array_cdr(good), "world"))
    differ = 0
    for at in range(len(good)):
        for bit in (0x01, 0x80):
            changed = bytearray(good)
            changed[at] ^= bit
            raw = bytes(changed)
            reader.read(good, "world")  # the layout to re-read
            alone = _snapshot_or_reason(lambda raw=raw: obstacles_from_markers(read_marker_array_cdr(raw),
                                                                                     "world"))
            assert _snapshot_or_reason(lambda raw=raw: reader.read(raw, "world")) == alone, (at, bit)
            differ += alone != unchanged
    assert differ > len(good) // 2  # many changes matter: not a comparison of messages that all read the same


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
@pytest.mark.parametrize("sec, nanosec", [(0, 0), (0, 1), (-1, 999_999_999), (2**31 - 1, 0), (-2**31, 0)])
@pytest.mark.parametrize("step", [0, 1, 3])
def test_a_reread_orders_and_refuses_stamps_as_decoding_alone(monkeypatch, compiled, step, sec, nanosec):
    """A step restamped (unstamped, negative, at the int32 limits, or to its neighbour's time: a repeated
    step, steps out of order): the re-read gives what decoding the message alone gives, the snapshot or the
    reason. The neighbours' stamps too: each step's stamp made equal to the one before and after it."""
    markers = _mixed_markers()
    reader = _reader(compiled)
    reader.read(serialize_message(MarkerArray(markers=markers)), "world")
    steps = [m for m in markers if m.ns == "p"]
    neighbours = (steps[step - 1], steps[step + 1])
    cases = [(sec, nanosec), *((n.header.stamp.sec, n.header.stamp.nanosec) for n in neighbours)]
    for case in cases:
        sent = copy.deepcopy(markers)
        mine = [m for m in sent if m.ns == "p"][step]
        mine.header.stamp.sec, mine.header.stamp.nanosec = case
        raw = serialize_message(MarkerArray(markers=sent))
        alone = _snapshot_or_reason(lambda raw=raw: obstacles_from_markers(read_marker_array_cdr(raw),
                                                                                 "world"))
        reader.read(serialize_message(MarkerArray(markers=markers)), "world")
        walks = _count_walks(monkeypatch)
        assert _snapshot_or_reason(lambda raw=raw: reader.read(raw, "world")) == alone, case
        ns = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in sent if m.ns == "p"]
        in_order = ns[0] > 0 and all(b > a for a, b in itertools.pairwise(ns))
        assert len(walks) == (not in_order)  # steps in order: re-read; else walked (grouped again, or the reason)
        monkeypatch.undo()


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
def test_a_message_laid_out_as_the_last_is_not_walked_again(monkeypatch, compiled):
    markers = [_marker(f"p{i}", k, (k, i, 1.0), (0.3, 0.4, 0.5), text="growth_rate=0.1") for i in range(3)
               for k in range(20)]
    walks = []
    read_cdr = _read_cdr
    monkeypatch.setattr(marker_decode, "_read_cdr", lambda *args: walks.append(1) or read_cdr(*args))
    rereads = []
    numbers = marker_decode.reread_numbers
    monkeypatch.setattr(marker_decode, "reread_numbers", lambda *args: rereads.append(1) or numbers(*args))
    reader = _reader(compiled)
    first = reader.read(serialize_message(MarkerArray(markers=markers)), "world")
    for m in markers:  # everybody moved and was predicted again: other numbers, the same layout
        m.pose.position.x += 0.5
        m.header.stamp.sec += 1
    again = reader.read(serialize_message(MarkerArray(markers=markers)), "world")
    assert len(walks) == 1
    np.testing.assert_array_equal(again.obstacles[2].positions[:, 0], first.obstacles[2].positions[:, 0] + 0.5)
    assert again.obstacles[0].stamps_ns[0] == first.obstacles[0].stamps_ns[0] + 10**9
    markers[5].ns = "q0"  # another name: walked again
    reader.read(serialize_message(MarkerArray(markers=markers)), "world")
    assert len(walks) == 2
    assert len(rereads) == (2 if compiled else 0)  # the compiled re-read ran (and refused the new name)


def test_big_endian_cdr_is_decoded_too():
    from paci_watchdog.tools.bag import to_rosbags

    store = jazzy_typestore()
    msg = MarkerArray(markers=[_marker("p", k, (k, 0, 1), (0.3, 0.4, 0.5)) for k in range(3)])
    data = store.serialize_cdr(to_rosbags(msg, store), "visualization_msgs/msg/MarkerArray", little_endian=False)
    columns = read_marker_array_cdr(bytes(data))
    np.testing.assert_array_equal(columns.poses[:, 0], [0, 1, 2])


def test_every_truncation_is_rejected_and_the_marker_limit_is_checked_before_decoding():
    data = serialize_message(_busy_markers())
    for cut in range(len(data)):
        with pytest.raises(InputError):
            read_marker_array_cdr(data[:cut])
    huge = data[:4] + (2**31).to_bytes(4, "little") + data[8:]
    with pytest.raises(InputError, match="limit is 100000"):
        read_marker_array_cdr(huge)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_corrupted_cdr_raises_input_error_only(data):
    raw = bytearray(serialize_message(_busy_markers()))
    for _ in range(data.draw(st.integers(1, 8))):
        raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    try:
        columns = read_marker_array_cdr(bytes(raw))
        obstacles_from_markers(columns, "world")
    except InputError as exc:
        assert str(exc)


def test_snapshot_records_are_named_and_grouped_in_order_of_appearance():
    markers = [_marker("b", 1, (1, 0, 0), (0.1, 0.2, 0.3), text="growth_rate=0.2"),
               _marker("a", 0, (0, 0, 0), (0.1, 0.2, 0.3)), _marker("b", 0, (0, 0, 0), (0.1, 0.2, 0.3)),
               _marker("", 0, (5, 5, 5), (0.1, 0.2, 0.3))]
    snapshot = obstacles_from_markers(read_marker_array_cdr(serialize_message(MarkerArray(markers=markers))),
                                           "world")
    assert [o.id for o in snapshot.obstacles] == ["b", "a", "obstacle"]  # no ns: named for people
    b = snapshot.obstacles[0]
    assert isinstance(b, MarkerObstacle)
    assert b.stamps_ns.tolist() == [T0, T0 + STEP_NS] and b.positions[:, 0].tolist() == [0, 1]
    assert b.growth_rate == 0.2 and snapshot.obstacles[1].growth_rate is None


BAD = {
    "frame": (lambda ms: setattr(ms[1].header, "frame_id", "camera_link"),
              "obstacle marker 1 (ns 'p', id 1) is in frame 'camera_link', not the planning frame 'world'"),
    "nan": (lambda ms: setattr(ms[2].pose.position, "y", math.nan), "obstacle marker 2 (ns 'p', id 2) has a NaN"),
    "scale": (lambda ms: setattr(ms[0].scale, "x", 0.0), "obstacle marker 0 (ns 'p', id 0) has a non-positive"),
    "duplicate": (lambda ms: setattr(ms[1].header, "stamp", ms[0].header.stamp),
                  "obstacle 'p' has two predicted steps with the same stamp"),
    "zero": (lambda ms: setattr(ms[0].header, "stamp", to_stamp(0)), "obstacle 'p' has a zero or negative stamp"),
    "growth": (lambda ms: setattr(ms[1], "text", "growth_rate=-1"), "obstacle marker 1 (ns 'p', id 1): growth_rate"),
    # finite but far off: squared in the bounds they would overflow to inf and read as clear
    "far": (lambda ms: setattr(ms[2].pose.position, "x", 1e155),
            "obstacle marker 2 (ns 'p', id 2) has a NaN, infinite or far-off position"),
    "huge": (lambda ms: setattr(ms[1].scale, "y", 4e155), "obstacle marker 1 (ns 'p', id 1) has a non-positive, "
                                                            "non-finite or huge scale"),
    "huge cube": (lambda ms: [setattr(ms[1], "type", Marker.CUBE), setattr(ms[1].scale, "x", 6e4)],
                  "obstacle marker 1 (ns 'p', id 1) has a non-positive, non-finite or huge scale [60000.0"),
    "fast growth": (lambda ms: setattr(ms[1], "text", "growth_rate=1e200"),
                    "obstacle marker 1 (ns 'p', id 1): growth_rate must be finite, >= 0 and at most"),
    # not a marker at all: malformed, never "nothing to see"
    "action": (lambda ms: setattr(ms[1], "action", 1), "marker 1 (ns 'p', id 1) has action 1: not ADD (0)"),
    "type": (lambda ms: setattr(ms[0], "type", 42), "marker 0 (ns 'p', id 0) has type 42: not a visualization_msgs"),
}


@pytest.mark.parametrize("case", sorted(BAD))
@pytest.mark.parametrize("raw", [False, True], ids=["objects", "cdr"])
def test_bad_markers_keep_their_reasons_on_both_decode_paths(ur5, case, raw):
    markers = [_marker("p", k, (3.0, 0.1 * k, 1.0), (0.3, 0.3, 0.3)) for k in range(3)]
    change, reason = BAD[case]
    change(markers)
    msg = MarkerArray(markers=markers)
    session = WatchdogSession(ur5, SessionConfig())
    edge(session).on_plan(plan_msg_from_arrays(list(ur5.joint_names), np.array([0.0, 1.0, 2.0]), np.zeros((3, 6)),
                                              T0 + 10**9), T0)
    edge(session).on_obstacles(serialize_message(msg) if raw else msg, T0)
    judgement = session.judge(T0)
    assert judgement.level == ERROR and reason in judgement.message, judgement.message
    assert judgement.at_risk_segments == [0, 1]
    with pytest.raises(InputError, match="limit is 2"):
        obstacles_from_markers(read_marker_array_cdr(serialize_message(msg)) if raw else msg, "world",
                                    max_markers=2)


def test_markers_without_ns_are_never_merged_with_an_obstacle_named_obstacle():
    """Grouped by the ns as sent: a person with no ns and another whose ns is "obstacle" stay two."""
    markers = [_marker("", k, (0.0, 0.0, 0.0), (0.4, 0.4, 1.7)) for k in range(2)] + [
        _marker("obstacle", k, (50.0, 0.0, 0.0), (0.4, 0.4, 1.7)) for k in range(2)]
    snapshot = obstacles_from_markers(read_marker_array_cdr(serialize_message(MarkerArray(markers=markers))),
                                           "world")
    assert [(o.id, o.positions[:, 0].tolist()) for o in snapshot.obstacles] == [("(no ns)", [0.0, 0.0]),
                                                                                ("obstacle", [50.0, 50.0])]
    markers.append(_marker("(no ns)", 0, (9.0, 0.0, 0.0), (0.4, 0.4, 1.7)))  # and every name stays one obstacle's
    snapshot = obstacles_from_markers(MarkerArray(markers=markers), "world")
    assert [o.id for o in snapshot.obstacles] == ["(no ns 2)", "obstacle", "(no ns)"]


@pytest.mark.parametrize("scope, kept", [("", []), ("q", ["p"]), ("r", ["p", "q"])])
def test_deleteall_clears_its_namespace_or_everything(scope, kept):
    """A DELETEALL with a ns deletes that namespace's markers only (rviz2 since Humble), with none every marker
    before it: a DELETEALL for another namespace must not make a person vanish."""
    clear = Marker(ns=scope, action=Marker.DELETEALL)
    markers = [_marker("p", 0, (1, 0, 0), (0.3, 0.3, 0.3)), _marker("q", 0, (2, 0, 0), (0.3, 0.3, 0.3)), clear,
               _marker("s", 0, (3, 0, 0), (0.3, 0.3, 0.3))]
    for decode in (lambda msg: msg, lambda msg: read_marker_array_cdr(serialize_message(msg))):
        snapshot = obstacles_from_markers(decode(MarkerArray(markers=markers)), "world")
        assert [o.id for o in snapshot.obstacles] == [*kept, "s"]


def _rclpy_reads(raw: bytes, kind):
    from rclpy.serialization import deserialize_message

    return deserialize_message(raw, kind)


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "numpy"])
@pytest.mark.parametrize("count", [1, 20], ids=["walked", "run"])
def test_a_string_without_its_nul_is_read_as_rclpy_reads_it(ur5, count, compiled):
    """CDR strings carry their NUL; a publisher that sends "worldX" in its place means frame 'worldX' (rclpy
    reads that), not "world": the raw decoder, its runs of equal markers and the re-read of a known layout
    must all say what rclpy says, so the foreign frame fails safe."""
    markers = [_marker("p", k, (3.0, 0.1 * k, 1.0), (0.3, 0.3, 0.3)) for k in range(count)]
    good = serialize_message(MarkerArray(markers=markers))
    bad = good.replace(b"world\x00", b"worldX")
    assert [m.header.frame_id for m in _rclpy_reads(bad, MarkerArray).markers] == ["worldX"] * count
    assert read_marker_array_cdr(bad).frames.tolist() == ["worldX"] * count
    reader = _reader(compiled)
    reader.read(good, "world")
    with pytest.raises(InputError, match="in frame 'worldX'"):
        reader.read(bad, "world")
    # ns 'p\x02' as rclpy reads it: another obstacle than 'p' (the ns with its length, so that padding bytes,
    # which rclpy leaves uninitialized, are never rewritten)
    named = good.replace(b"\x02\x00\x00\x00p\x00", b"\x02\x00\x00\x00p\x02")
    assert named != good
    assert read_marker_array_cdr(named).ns.tolist() == [m.ns for m in _rclpy_reads(named, MarkerArray).markers]
    early = good.replace(b"world\x00", b"wo\x00ld\x00")  # a NUL inside: rclpy stops there
    assert read_marker_array_cdr(early).frames.tolist() == ["wo"] * count


def test_a_plan_string_without_its_nul_is_read_as_rclpy_reads_it(ur5):
    from trajectory_msgs.msg import JointTrajectory

    msg = plan_msg_from_arrays(list(ur5.joint_names), np.array([0.0, 1.0]), np.zeros((2, 6)), T0)
    msg.header.frame_id = "world"
    good = serialize_message(msg)
    for old, new, field_value in [(b"world\x00", b"worldX", "worldX"), (b"wrist_3_joint\x00", b"wrist_3_jointX",
                                                                           "wrist_3_jointX")]:
        bad = good.replace(old, new)
        want = _rclpy_reads(bad, JointTrajectory)
        got = plan_message(bad)
        assert (got.frame_id, got.joint_names) == (want.header.frame_id, tuple(want.joint_names))
        assert field_value in (got.frame_id, *got.joint_names)
