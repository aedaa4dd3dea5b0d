"""A serialized visualization_msgs/MarkerArray as columns (one row per marker): the fast CDR walk.

Only the variable-length fields are walked in Python, and not even those where markers repeat one layout
(a run of plain markers is checked at once); the numbers are gathered with numpy. ros/marker_decode.py
validates and groups the columns into an obstacle snapshot.
"""

from __future__ import annotations

import itertools
import operator
import struct
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from paci_watchdog.core.errors import InputError
from paci_watchdog.ros import cdr
from paci_watchdog.ros.cdr import align, c_string

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore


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


_U32 = cdr.u32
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
        p = align(p, 8)
        p += 24 * n
    n = u32(data, p)[0]  # colors
    p += 4 + 16 * n
    n = u32(data, p)[0]  # texture_resource
    p += 4 + n
    p = align(p, 4)
    n = u32(data, p + 8)[0]  # texture.header: stamp, frame_id
    p += 12 + n
    p = align(p, 4)
    n = u32(data, p)[0]  # texture.format
    p += 4 + n
    p = align(p, 4)
    n = u32(data, p)[0]  # texture.data
    p += 4 + n
    p = align(p, 4)
    n = u32(data, p)[0]  # uv_coordinates
    p += 4 + 8 * n
    n = u32(data, p)[0]  # text
    add_text(data[p + 4:p + 4 + n])
    p += 4 + n
    p = align(p, 4)
    return _walk_mesh(data, p)


def _walk_mesh(data: bytes, p: int) -> int:
    """Skip mesh_resource, mesh_file and mesh_use_embedded_materials from p (aligned). Returns the end."""
    u32 = _U32
    n = u32(data, p)[0]  # mesh_resource
    p += 4 + n
    p = align(p, 4)
    n = u32(data, p)[0]  # mesh_file.filename
    p += 4 + n
    p = align(p, 4)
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
        out[rows] = c_string(chars[0].tobytes()).decode()
        return
    edges = np.flatnonzero((chars[1:] != chars[:-1]).any(axis=1)) + 1
    for a, b in itertools.pairwise([0, *edges.tolist(), count]):
        out[rows.start + a:rows.start + b] = c_string(chars[a].tobytes()).decode()


# Hand-written decoder, kept: bench/results/ingest.json (in git history) measures bytes -> snapshot against rosbags'
# message objects gathered at 16.55 vs 0.81 ms (20x) for 500 markers, 105.6 vs 2.93 ms (36x) for 2500.
# visualization_msgs/Marker before texture_resource, texture, uv_coordinates and mesh_file were added (rosbags'
# Foxy and Galactic definitions): what a bag from a distribution without them carries (issue 29: a Humble bag)
_OLDER_MARKER_FIELDS = "texture_resource, texture, uv_coordinates and mesh_file"


@lru_cache(maxsize=1)
def _older_typestore() -> Typestore:
    """rosbags' Galactic definitions, built once: a new store generates its (de)serializers again (~50 ms a call)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_GALACTIC)


def _refuse_older_layout(data: bytes) -> None:
    """InputError saying so when bytes that are no Jazzy MarkerArray fit the older Marker layout exactly (a bag
    recorded where Marker lacks the fields Jazzy has): not "truncated", but another message definition."""
    store = _older_typestore()
    try:
        msg = store.deserialize_cdr(data, "visualization_msgs/msg/MarkerArray")
        again = bytes(store.serialize_cdr(msg, "visualization_msgs/msg/MarkerArray"))
    except Exception:
        return  # not that layout either: malformed, as reported
    if again.rstrip(b"\0") != bytes(data).rstrip(b"\0"):
        return  # it read, but not the whole message: no claim about its layout
    markers: list = msg.markers  # type: ignore[attr-defined]  # rosbags' generated message class
    raise InputError(f"obstacle message is a MarkerArray of {len(markers)} markers in an older layout, not "
                     f"Jazzy's: its Marker lacks {_OLDER_MARKER_FIELDS} (as a bag from a ROS 2 distribution "
                     "without them carries it, a Humble bag, say); convert it to the Jazzy definition")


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
    if not cdr.is_little_endian(data):  # rosbags' general deserializer
        msg = cdr.deserialize(data, "visualization_msgs/msg/MarkerArray", "obstacle message")
        if len(msg.markers) > max_markers:
            raise InputError(f"obstacle message has {len(msg.markers)} markers; the limit is {max_markers}")
        return marker_columns(msg), None
    (count,) = _U32(data, 4)
    if count > max_markers:
        raise InputError(f"obstacle message has {count} markers; the limit is {max_markers}")
    if count * _MIN_MARKER_BYTES > len(data) - 8:
        raise InputError(f"obstacle message is truncated: {count} markers cannot fit in {len(data)} bytes")
    u32, plain_tail, plain_mesh, size = _U32, _PLAIN_TAIL.unpack_from, _PLAIN_MESH.unpack_from, len(data)
    words = cdr.words(data)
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
            p = align(p, 4)
            start = p
            heads[i] = p  # header.stamp
            n = u32(data, p + 8)[0]
            frame_n = n
            frame = data[p + 12:p + 12 + n]  # string lengths count the terminating NUL
            p += 12 + n
            p = align(p, 4)
            ns_at, n = p, u32(data, p)[0]
            ns_n = n
            name = data[p + 4:p + 4 + n]
            p += 4 + n
            p = align(p, 4)
            ints[i] = p  # id, type, action
            int_at = p
            p += 12
            p = align(p, 8) + 108  # pose, scale (float64), color, lifetime, frame_locked: 105 bytes
            plain = None
            tail = plain_tail(data, p) if p + _PLAIN_TAIL.size <= size else None
            if tail is not None and tail[:7] == _PLAIN_TAIL_VALUES:  # no points, colors, texture, uv: only the text
                tail_at, n = p, tail[7]
                text = data[p + 52:p + 52 + n]
                p += 52 + n
                p = align(p, 4)
                if p + _PLAIN_MESH.size <= size and plain_mesh(data, p) == _PLAIN_MESH_VALUES:
                    plain = (tail_at, n, p)
                    p += 21  # no mesh; mesh_use_embedded_materials
                else:
                    p = _walk_mesh(data, p)
            else:
                p = _walk_tail(data, p, walked_texts.append)
                text = walked_texts.pop()
            try:
                frames[i], names[i], texts[i] = (c_string(frame).decode(), c_string(name).decode(),
                                                 c_string(text).decode())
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
            length = align(p, 4) - start  # to the next marker's start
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
        _refuse_older_layout(data)
        raise InputError(f"obstacle message is truncated or malformed: marker {i} of {count} runs "
                         f"past its {size} bytes") from None
    if p > size:
        _refuse_older_layout(data)
        raise InputError(f"obstacle message is truncated: {count} markers need {p} bytes, got {size}")
    signed = words.view("<i4")  # every field gathered here is aligned in the payload, so in the buffer too
    head = heads >> 2
    stamps = signed[head].astype(np.int64) * 1_000_000_000 + words[head + 1].astype(np.int64)
    at = ints >> 2
    numbers = signed[at[:, None] + _INT_WORDS].astype(np.int64)
    doubles = cdr.doubles(data)
    floats = doubles[cdr.double_index(cdr.align(ints + 12, 8))[:, None] + _FLOAT_WORDS]  # pose, scale (8-aligned)
    columns = MarkerColumns(stamps, frames, names, numbers[:, 0], numbers[:, 1], numbers[:, 2], floats[:, :7],
                            floats[:, 7:10], texts)
    return columns, _Places(heads, ints, places) if all_plain else None

