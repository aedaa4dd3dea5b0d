"""The node's messages are published as CDR bytes built directly (conversions.at_risk_cdr,
float64_cdr, diagnostics_cdr): they must be exactly what rclpy serializes for the message objects, and readable by
rclpy and by rosbags (the bag replay records the same bytes)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64, Int32MultiArray

from paci_watchdog.ros.build import DIAGNOSTIC_NAME, at_risk_cdr, at_risk_msg, diagnostics_cdr, float64_cdr, float_msg
from paci_watchdog.ros.cdr import jazzy_typestore

INT32 = st.integers(-(2**31), 2**31 - 1)
SEGMENTS = st.one_of(st.just([]), st.lists(st.integers(-1, 300), max_size=40), st.lists(INT32, max_size=40))
FLOATS = st.one_of(st.floats(allow_nan=False), st.sampled_from([math.inf, -math.inf, 0.0, -0.0, 5e-324]))


@settings(max_examples=200, deadline=None)
@given(SEGMENTS)
def test_at_risk_bytes_are_rclpys_serialization_and_both_readers_read_them(segments):
    data = at_risk_cdr(segments)
    assert isinstance(data, bytes)
    assert data == serialize_message(at_risk_msg(segments))
    assert deserialize_message(data, Int32MultiArray).data.tolist() == segments
    store = jazzy_typestore()
    msg = store.deserialize_cdr(data, "std_msgs/msg/Int32MultiArray")  # strict: rejects trailing bytes
    assert msg.data.tolist() == segments and not msg.layout.dim and msg.layout.data_offset == 0
    assert bytes(store.serialize_cdr(msg, "std_msgs/msg/Int32MultiArray")) == data


@settings(max_examples=200, deadline=None)
@given(FLOATS)
def test_float64_bytes_are_rclpys_serialization_and_both_readers_read_them(value):
    data = float64_cdr(value)
    assert data == serialize_message(float_msg(value))
    assert deserialize_message(data, Float64).data == value
    store = jazzy_typestore()
    msg = store.deserialize_cdr(data, "std_msgs/msg/Float64")
    assert msg.data == value
    assert bytes(store.serialize_cdr(msg, "std_msgs/msg/Float64")) == data


def test_nan_is_kept_bit_for_bit():
    assert float64_cdr(math.nan) == serialize_message(Float64(data=math.nan))


@pytest.mark.parametrize("segments", [[2**31], [-(2**31) - 1]])
def test_segments_beyond_int32_are_refused_as_the_message_refuses_them(segments):
    with pytest.raises(OverflowError):
        at_risk_msg(segments)
    with pytest.raises(OverflowError):
        at_risk_cdr(segments)


TEXT = st.text(st.characters(blacklist_categories=("Cs",)), max_size=12)  # any UTF-8, NULs included
# int32 seconds, and beyond (a clock set wrong, sim time): rclpy wraps a Time's seconds, and so must we, not raise
STAMPS = st.one_of(st.integers(0, 2**31 * 10**9 - 1), st.integers(-(2**62), 2**62))
VALUES = st.dictionaries(TEXT, st.one_of(TEXT, st.floats(), st.integers()), max_size=20)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 3), TEXT, TEXT, VALUES, STAMPS)
def test_diagnostics_bytes_are_rclpys_serialization_and_both_readers_read_them(level, message, hardware_id, values,
                                                                               stamp_ns):
    """The truth: the message built from diagnostic_msgs' classes, as rclpy serializes it (which cuts a string at
    a NUL it holds, and leaves its padding bytes uninitialized: compared as read back, and by length) and as
    rosbags reads and writes it (zero padding, as ours)."""
    judgement = SimpleNamespace(level=level, message=message, values=values)
    status = DiagnosticStatus(level=bytes([level]), name=DIAGNOSTIC_NAME, message=message, hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    expected = DiagnosticArray(status=[status])
    expected.header.stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    data = diagnostics_cdr(judgement, stamp_ns, hardware_id)
    theirs = serialize_message(expected)
    assert len(data) == len(theirs)
    assert deserialize_message(data, DiagnosticArray) == deserialize_message(theirs, DiagnosticArray)
    store, kind = jazzy_typestore(), "diagnostic_msgs/msg/DiagnosticArray"
    msg = store.deserialize_cdr(data, kind)  # strict: rejects trailing bytes
    assert bytes(store.serialize_cdr(msg, kind)) == data
    assert bytes(store.serialize_cdr(store.deserialize_cdr(theirs, kind), kind)) == data


def test_diagnostics_of_a_real_judgement_read_back():
    judgement = SimpleNamespace(level=2, message="cannot judge: no plan", values={"plan": "none", "segments": 0})
    read = deserialize_message(diagnostics_cdr(judgement, 1_700_000_000_123_456_789, "/paci_watchdog"),
                               DiagnosticArray)
    (status,) = read.status
    assert (read.header.stamp.sec, read.header.stamp.nanosec, read.header.frame_id) == (1_700_000_000, 123_456_789, "")
    assert (status.level, status.name, status.message, status.hardware_id) == (
        b"\x02", DIAGNOSTIC_NAME, "cannot judge: no plan", "/paci_watchdog")
    assert [(kv.key, kv.value) for kv in status.values] == [("plan", "none"), ("segments", "0")]
