"""Plans decoded from their CDR bytes (conversions.read_joint_trajectory_cdr: the node's raw plan
subscription and the bag replay) against the message itself, with rosbags' deserializer as the
independent truth: every field, both serializers (rclpy's, which leaves trailing bytes, and rosbags'),
regular points (read as arrays) and irregular ones (walked), truncated bytes."""

from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from paci_watchdog.core.errors import InputError
from paci_watchdog.ros import decode
from paci_watchdog.ros.cdr import jazzy_typestore
from paci_watchdog.ros.decode import plan_from_msg, plan_message
from paci_watchdog.session.records import PlanMessage

TYPE = "trajectory_msgs/msg/JointTrajectory"
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
names = st.text(st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)), max_size=7)


@st.composite
def trajectories(draw, regular: bool | None = None) -> JointTrajectory:
    """Frame and names of any length (so the points start at either 8-byte phase), any point count, the
    sequences of a point empty or full; `regular`: every point alike (True), or some differing (False)."""
    msg = JointTrajectory()
    msg.header.frame_id = draw(names)
    msg.header.stamp.sec = draw(st.integers(-2**31, 2**31 - 1))
    msg.header.stamp.nanosec = draw(st.integers(0, 2**32 - 1))
    joints = draw(st.integers(0, 7))
    msg.joint_names = [draw(names.filter(bool)) for _ in range(joints)]
    count = draw(st.integers(0, 12))
    lengths = [draw(st.sampled_from([0, joints, draw(st.integers(0, 9))])) for _ in range(4)]
    points = []
    for _ in range(count):
        own = list(lengths)
        if regular is False or (regular is None and draw(st.booleans())):
            own[draw(st.integers(0, 3))] = draw(st.integers(0, 9))
        values = [draw(st.lists(finite, min_size=n, max_size=n)) for n in own]
        points.append(JointTrajectoryPoint(positions=values[0], velocities=values[1], accelerations=values[2],
                                           effort=values[3], time_from_start=Duration(
                                               sec=draw(st.integers(-2**31, 2**31 - 1)),
                                               nanosec=draw(st.integers(0, 2**32 - 1)))))
    msg.points = points
    return msg


def _expected(msg: JointTrajectory) -> dict:
    """What rosbags' own deserializer reads from rosbags' own serialization of the message."""
    store = jazzy_typestore()
    data = bytes(store.serialize_cdr(store.deserialize_cdr(_rosbags_bytes(msg), TYPE), TYPE))
    ref = store.deserialize_cdr(data, TYPE)
    return {"stamp_ns": ref.header.stamp.sec * 1_000_000_000 + ref.header.stamp.nanosec,
            "frame_id": ref.header.frame_id, "joint_names": tuple(ref.joint_names),
            "times": [float(p.time_from_start.sec) + float(p.time_from_start.nanosec) * 1e-9 for p in ref.points],
            "rows": [[p.positions.tolist() for p in ref.points], [p.velocities.tolist() for p in ref.points],
                     [p.accelerations.tolist() for p in ref.points]]}


def _rosbags_bytes(msg: JointTrajectory) -> bytes:
    """The message's CDR without the trailing bytes rclpy's serializer leaves (rosbags refuses them)."""
    data = serialize_message(msg)
    store = jazzy_typestore()
    for end in range(len(data), 0, -1):
        try:
            store.deserialize_cdr(data[:end], TYPE)
            return data[:end]
        except Exception:
            continue
    raise AssertionError("rosbags cannot read the message")


def _assert_decodes_as(record: PlanMessage, expected: dict) -> None:
    assert (record.stamp_ns, record.frame_id, record.joint_names) == (
        expected["stamp_ns"], expected["frame_id"], expected["joint_names"])
    assert record.times.tolist() == expected["times"]
    for got, want in zip((record.positions, record.velocities, record.accelerations), expected["rows"], strict=True):
        assert [list(np.asarray(r, dtype=float)) for r in got] == want


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trajectories())
def test_cdr_bytes_decode_as_rosbags_reads_them(msg):
    expected = _expected(msg)
    for data in (serialize_message(msg), _rosbags_bytes(msg)):
        _assert_decodes_as(plan_message(data), expected)
    _assert_decodes_as(plan_message(msg), expected)  # the message object: the same record


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trajectories(regular=True))
def test_alike_points_are_read_as_arrays_without_walking_them(msg):
    walked = []
    original = decode._walked_points
    decode._walked_points = lambda *args: walked.append(args) or original(*args)
    try:
        record = plan_message(serialize_message(msg))
    finally:
        decode._walked_points = original
    assert not walked or not msg.points
    if msg.points:
        assert isinstance(record.positions, np.ndarray) and record.positions.shape == (
            len(msg.points), len(msg.points[0].positions))
    _assert_decodes_as(record, _expected(msg))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trajectories(regular=False).filter(lambda m: len(m.points) > 1))
def test_differing_points_are_walked_and_still_exact(msg):
    _assert_decodes_as(plan_message(serialize_message(msg)), _expected(msg))


def test_a_point_with_other_lengths_is_named_by_make_plan(ur5):
    points = [JointTrajectoryPoint(positions=[0.1 * k] * 6, time_from_start=Duration(sec=k)) for k in range(5)]
    points[3] = JointTrajectoryPoint(positions=[0.0] * 5, time_from_start=Duration(sec=3))
    msg = JointTrajectory(joint_names=list(ur5.joint_names), points=points)
    with pytest.raises(InputError, match="plan point 3 has 5 positions for 6 joint names"):
        plan_from_msg(serialize_message(msg), ur5)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trajectories(regular=True).filter(lambda m: len(m.points) > 0))
def test_truncated_bytes_are_refused_never_misread(msg):
    data = _rosbags_bytes(msg)
    expected = _expected(msg)
    for end in range(len(data)):
        try:
            record = plan_message(data[:end])
        except InputError as exc:
            assert "plan message" in str(exc)
            continue
        _assert_decodes_as(record, expected)  # only padding was cut


def test_big_endian_cdr_is_read_by_the_general_deserializer():
    msg = JointTrajectory(joint_names=["a", "b"], points=[
        JointTrajectoryPoint(positions=[1.0, 2.0], velocities=[0.5, 0.25], time_from_start=Duration(sec=1, nanosec=5))])
    store = jazzy_typestore()
    big = bytes(store.serialize_cdr(store.deserialize_cdr(_rosbags_bytes(msg), TYPE), TYPE, little_endian=False))
    assert big[:2] == b"\x00\x00"
    _assert_decodes_as(plan_message(big), _expected(msg))
