"""Little-endian CDR, as the middleware carries it and rosbag2 records it: the one codec module.

Primitives and alignment are written here once (CDR aligns relative to the payload, which starts after
the 4-byte encapsulation), with one reader (offset-based functions and the numpy views the decoders
gather from) and one writer (`Writer`). The hand-written decoders (ros/decode.py, ros/marker_cdr.py) and
encoders (ros/build.py, ros/markers.py) use only these; anything not little-endian goes to rosbags'
general deserializer (`jazzy_typestore`).
"""

from __future__ import annotations

import struct
from functools import lru_cache
from typing import Any

import numpy as np

from paci_watchdog.core.errors import InputError

CDR_LE = b"\x00\x01\x00\x00"  # the encapsulation of little-endian CDR, as rclpy serializes and bags record
PAYLOAD = len(CDR_LE)  # alignment counts from here
U32 = struct.Struct("<I")
u32 = U32.unpack_from  # (value,) of the uint32 at an offset
u32_bytes = U32.pack
STAMP = struct.Struct("<iI")  # builtin_interfaces/Time and Duration: int32 sec, uint32 nanosec


@lru_cache(maxsize=1)
def jazzy_typestore():
    """rosbags' Jazzy message definitions (bag files, and the decoders' fallback for other encodings), built once."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


# ----------------------------------------------------------------- alignment
def padding(p: int, n: int) -> int:
    """Bytes from buffer offset p to the next offset that is n-aligned in the payload (n: 4 or 8)."""
    return -(p - PAYLOAD) & (n - 1)


def phase(p: Any, n: int = 8) -> Any:
    """How far buffer offset(s) p lie past an n-aligned offset of the payload (0: aligned)."""
    return (p - PAYLOAD) & (n - 1)


def align(p: Any, n: int) -> Any:
    """Buffer offset(s) p (an int, or an array of them) moved to the next n-aligned offset of the payload."""
    return p + (-(p - PAYLOAD) & (n - 1))


# -------------------------------------------------------------------- reader
def is_little_endian(data: bytes) -> bool:
    """Does data carry little-endian CDR (else: rosbags' general deserializer)?"""
    return data[:2] == CDR_LE[:2]


def deserialize(data: bytes, type_name: str, what: str):
    """A message object from CDR bytes of any encapsulation (rosbags); InputError naming `what` when it cannot."""
    try:
        return jazzy_typestore().deserialize_cdr(data, type_name)
    except Exception as exc:
        raise InputError(f"{what} could not be decoded: {exc}") from exc


def c_string(raw: bytes) -> bytes:
    """A CDR string's bytes (its length counts the terminating NUL) as rclpy reads them: up to the first NUL,
    or all of them when there is none (so "worldX" is not taken for "world")."""
    cut = raw.find(b"\0")
    return raw if cut < 0 else raw[:cut]


def read_string(data: bytes, p: int, what: str) -> tuple[str, int]:
    """The string whose length word is at p (aligned), and the offset after it; InputError naming `what`."""
    (n,) = u32(data, p)
    if p + 4 + n > len(data):
        raise InputError(f"{what} is truncated: a string of {n} bytes at byte {p}")
    try:
        return c_string(data[p + 4:p + 4 + n]).decode(), p + 4 + n
    except UnicodeDecodeError as exc:
        raise InputError(f"{what} has a string that is not UTF-8: {exc}") from None


def words(data: bytes) -> np.ndarray:
    """The buffer as little-endian uint32 (every 4-aligned field of the payload is 4-aligned here too)."""
    return np.frombuffer(data, dtype="<u4", count=len(data) // 4)


def doubles(data: bytes) -> np.ndarray:
    """The payload as little-endian float64, from its first byte (where 8-aligned fields are)."""
    return np.frombuffer(data, dtype="<f8", offset=PAYLOAD, count=(len(data) - PAYLOAD) // 8)


def double_index(p: Any) -> Any:
    """Index in `doubles` of the 8-aligned buffer offset(s) p."""
    return (p - PAYLOAD) >> 3


# -------------------------------------------------------------------- writer
def stamp_words(stamp_ns: int) -> tuple[int, int]:
    """A builtin_interfaces/Time's (sec, nanosec) as CDR words: the int32 seconds wrapped to 32 bits, as rclpy
    writes a Time's (a clock set wrong, sim time), never an error; pack both "<II"."""
    return (stamp_ns // 1_000_000_000) & 0xFFFFFFFF, stamp_ns % 1_000_000_000


def string_bytes(text: str) -> bytes:
    """A CDR string as rclpy writes a str: the length (counting the terminating NUL), the UTF-8 bytes up to a
    NUL the text may hold, the NUL (no padding: Writer pads before what follows)."""
    data = text.encode()
    if b"\x00" in data:
        data = data[:data.index(b"\x00")]
    return u32_bytes(len(data) + 1) + data + b"\x00"


_ZEROS = bytes(8)


class Writer:
    """Serialized CDR built part by part, each aligned in the payload as rclpy's serialize_message aligns it
    (padding before a field, never after the last: the bytes rclpy gives)."""

    __slots__ = ("parts", "size")

    def __init__(self) -> None:
        self.parts: list[bytes] = [CDR_LE]
        self.size = PAYLOAD

    def align(self, n: int) -> None:
        pad = -(self.size - PAYLOAD) & (n - 1)
        if pad:
            self.parts.append(_ZEROS[:pad])
            self.size += pad

    def raw(self, data: bytes, alignment: int = 1) -> None:
        """Bytes already serialized (a cached string, an array), after aligning to `alignment`."""
        if alignment > 1:
            self.align(alignment)
        self.parts.append(data)
        self.size += len(data)

    def pack(self, alignment: int, layout: struct.Struct, *values) -> None:
        self.raw(layout.pack(*values), alignment)

    def u32(self, value: int) -> None:
        self.raw(u32_bytes(value), 4)

    def string(self, text: str) -> None:
        self.raw(string_bytes(text), 4)

    def bytes(self) -> bytes:
        return b"".join(self.parts)
