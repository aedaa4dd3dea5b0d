"""The verdict's messages are published as CDR bytes built directly (conversions.at_risk_cdr,
float64_cdr): they must be exactly what rclpy serializes for the message objects, and readable by
rclpy and by rosbags (the bag replay records the same bytes)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64, Int32MultiArray

from paci_watchdog import conversions as conv

INT32 = st.integers(-(2**31), 2**31 - 1)
SEGMENTS = st.one_of(st.just([]), st.lists(st.integers(-1, 300), max_size=40), st.lists(INT32, max_size=40))
FLOATS = st.one_of(st.floats(allow_nan=False), st.sampled_from([math.inf, -math.inf, 0.0, -0.0, 5e-324]))


@settings(max_examples=200, deadline=None)
@given(SEGMENTS)
def test_at_risk_bytes_are_rclpys_serialization_and_both_readers_read_them(segments):
    data = conv.at_risk_cdr(segments)
    assert isinstance(data, bytes)
    assert data == serialize_message(conv.at_risk_msg(segments))
    assert deserialize_message(data, Int32MultiArray).data.tolist() == segments
    store = conv.jazzy_typestore()
    msg = store.deserialize_cdr(data, "std_msgs/msg/Int32MultiArray")  # strict: rejects trailing bytes
    assert msg.data.tolist() == segments and not msg.layout.dim and msg.layout.data_offset == 0
    assert bytes(store.serialize_cdr(msg, "std_msgs/msg/Int32MultiArray")) == data


@settings(max_examples=200, deadline=None)
@given(FLOATS)
def test_float64_bytes_are_rclpys_serialization_and_both_readers_read_them(value):
    data = conv.float64_cdr(value)
    assert data == serialize_message(conv.float_msg(value))
    assert deserialize_message(data, Float64).data == value
    store = conv.jazzy_typestore()
    msg = store.deserialize_cdr(data, "std_msgs/msg/Float64")
    assert msg.data == value
    assert bytes(store.serialize_cdr(msg, "std_msgs/msg/Float64")) == data


def test_nan_is_kept_bit_for_bit():
    assert conv.float64_cdr(math.nan) == serialize_message(Float64(data=math.nan))


@pytest.mark.parametrize("segments", [[2**31], [-(2**31) - 1]])
def test_segments_beyond_int32_are_refused_as_the_message_refuses_them(segments):
    with pytest.raises(OverflowError):
        conv.at_risk_msg(segments)
    with pytest.raises(OverflowError):
        conv.at_risk_cdr(segments)
