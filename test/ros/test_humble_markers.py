"""A MarkerArray in the older Marker layout (no texture_resource, texture, uv_coordinates, mesh_file), as a bag from a
distribution without those fields carries it (issue 29: a Humble bag), is refused saying so, not as "truncated".

The bytes are serialized by rosbags from its own message definitions, not by the product: ROS2_GALACTIC's Marker is
that older layout. (rosbags' ROS2_HUMBLE store has the Jazzy fields, so it cannot make one.)
"""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from paci_watchdog.core.errors import InputError
from paci_watchdog.ros.marker_decode import MarkerArrayReader

TYPE = "visualization_msgs/msg/MarkerArray"


def _array(store_name: Stores, count: int) -> bytes:
    store = get_typestore(store_name)
    t = store.types
    fields = t["visualization_msgs/msg/Marker"].__dataclass_fields__
    extra = {}
    if "texture" in fields:  # the Jazzy layout's added fields, empty
        extra = {"texture_resource": "", "uv_coordinates": [],
                 "texture": t["sensor_msgs/msg/CompressedImage"](
                     header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                                     frame_id=""), format="", data=np.zeros(
                         0, dtype="uint8")),
                 "mesh_file": t["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(
                     0, dtype="uint8"))}
    markers = [t["visualization_msgs/msg/Marker"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=1_800_000_000, nanosec=0),
                                        frame_id="world"),
        ns=f"person_{i}", id=0, type=2, action=0,
        pose=t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=1.0 + i, y=0.0, z=0.5),
                                         orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
        scale=t["geometry_msgs/msg/Vector3"](x=0.2, y=0.2, z=0.2),
        color=t["std_msgs/msg/ColorRGBA"](r=1.0, g=0.0, b=0.0, a=1.0),
        lifetime=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False, points=[], colors=[],
        text="", mesh_resource="", mesh_use_embedded_materials=False, **extra) for i in range(count)]
    return bytes(store.serialize_cdr(t[TYPE](markers=markers), TYPE))


@pytest.mark.parametrize("count", [1, 3, 40])
def test_an_older_layout_marker_array_is_refused_naming_its_layout(count):
    with pytest.raises(InputError) as caught:
        MarkerArrayReader().read(_array(Stores.ROS2_GALACTIC, count), "world")
    text = str(caught.value)
    assert "older layout, not Jazzy's" in text and "texture_resource" in text and "mesh_file" in text, text
    assert "truncated" not in text and f"{count} markers" in text


def test_the_same_markers_in_jazzys_layout_are_read():
    snapshot = MarkerArrayReader().read(_array(Stores.ROS2_JAZZY, 3), "world")
    assert len(snapshot.obstacles) == 3


def test_older_layout_bytes_cut_short_are_still_truncated():
    data = _array(Stores.ROS2_GALACTIC, 3)
    with pytest.raises(InputError, match="truncated"):
        MarkerArrayReader().read(data[:-40], "world")
