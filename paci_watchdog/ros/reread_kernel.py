"""An obstacle message laid out as the last one: its numbers read and checked in one compiled call (numba).

Why here, by the ROS decoding: it reads MarkerArray CDR bytes for `conversions._Layout.reread`, and knows
nothing of the check. It is marked for numba by `check.jit` and compiled with the check kernel
(`check.kernels`: `start_warm_up`, `ready`); until then, or when it cannot answer, the numpy re-read does.
"""

from __future__ import annotations

import functools
from types import ModuleType
from typing import Any

import numpy as np

from paci_watchdog.check import jit, kernels


def _reread_signature(numba: ModuleType) -> Any:
    """`_reread_kernel`'s one signature: the message's three views read-only, the layout's arrays too."""
    t = numba.types
    ro = functools.partial(t.Array, ndim=1, layout="C", readonly=True)
    return t.int64(ro(t.uint32), ro(t.uint8), ro(t.float64), ro(t.int64), ro(t.int64), ro(t.float64),
                   ro(t.float64), t.Array(t.int64, 1, "C"), t.Array(t.float64, 1, "C"))


@jit.entry(_reread_signature)
def _reread_kernel(words: np.ndarray, raw: np.ndarray, doubles: np.ndarray, index: np.ndarray, expected: np.ndarray,
                   limits: np.ndarray, factor: np.ndarray, out_i8: np.ndarray, out_f8: np.ndarray) -> int:
    """`conversions._Layout.reread`'s numpy checks and gathers in one pass (every snapshot of a predictor
    sending the same people and steps again comes through here): 0 when the message is laid out as the
    layout's and all its numbers are valid, else 1 (read it again in full: that says what is wrong).

    words, raw, doubles: the message as uint32 words, bytes and float64 from byte 4 (little-endian CDR);
    index: the counts (words, bytes, checked markers, rows, obstacles), then the words and bytes compared,
    each checked marker's first number (in doubles: position, quaternion, scale), each row's checked marker,
    each row's stamp word, whether the next row is the same obstacle's (rows - 1), each obstacle's first
    row (obstacles + 1: the last, where they end); expected: the words' then the bytes' values; limits:
    each checked marker's ten lower bounds, then the upper bounds; factor: each row's containing-ellipsoid
    factor. Out: out_i8 the rows' stamps (ns); out_f8 the rows' positions (rows x 3), quaternions (rows x 4)
    and extents (rows x 3), then per obstacle its largest extents (obstacles x 3), then the largest extent of
    all (0 if none)."""
    n_words, n_bytes, n_checked, n_rows, n_obstacles = index[0], index[1], index[2], index[3], index[4]
    at = 5
    for i in range(n_words):
        if words[index[at + i]] != expected[i]:
            return 1
    at += n_words
    for i in range(n_bytes):
        if raw[index[at + i]] != expected[n_words + i]:
            return 1
    at += n_bytes
    high = 10 * n_checked
    for m in range(n_checked):  # NaN is within no bounds
        first = index[at + m]
        for c in range(10):
            value = doubles[first + c]
            if not (value >= limits[10 * m + c] and value <= limits[high + 10 * m + c]):
                return 1
    float_at, row_checked, stamp_word = at, at + n_checked, at + n_checked + n_rows
    follows, starts = stamp_word + n_rows, stamp_word + n_rows + max(n_rows - 1, 0)
    for r in range(n_rows):
        w = index[stamp_word + r]
        sec = np.int64(words[w])
        if sec >= 2147483648:  # int32 seconds
            sec -= 4294967296
        stamp = sec * 1000000000 + np.int64(words[w + 1])
        if stamp <= 0 or (r > 0 and index[follows + r - 1] != 0 and stamp <= out_i8[r - 1]):
            return 1  # unstamped, or steps out of order or repeated: grouped again in full
        out_i8[r] = stamp
    largest = out_f8[10 * n_rows:10 * n_rows + 3 * n_obstacles]
    overall = 0.0
    for o in range(n_obstacles):
        big0, big1, big2 = -np.inf, -np.inf, -np.inf
        for r in range(index[starts + o], index[starts + o + 1]):
            first = index[float_at + index[row_checked + r]]
            for c in range(3):
                out_f8[3 * r + c] = doubles[first + c]
            for c in range(4):
                out_f8[3 * n_rows + 4 * r + c] = doubles[first + 3 + c]
            f = factor[r]
            e0, e1, e2 = doubles[first + 7] * f, doubles[first + 8] * f, doubles[first + 9] * f
            out_f8[7 * n_rows + 3 * r], out_f8[7 * n_rows + 3 * r + 1], out_f8[7 * n_rows + 3 * r + 2] = e0, e1, e2
            big0, big1, big2 = max(big0, e0), max(big1, e1), max(big2, e2)
        largest[3 * o], largest[3 * o + 1], largest[3 * o + 2] = big0, big1, big2
        overall = max(overall, big0, big1, big2)
    out_f8[10 * n_rows + 3 * n_obstacles] = overall
    return 0


def reread_numbers(data: bytes, index: np.ndarray, expected: np.ndarray, limits: np.ndarray, factor: np.ndarray,
                   rows: int, obstacles: int) -> tuple[np.ndarray, np.ndarray] | bool:
    """`_reread_kernel` on one message (arguments as it takes them): (stamps, numbers) when it is laid out as
    the layout's and every number is valid, False when not (read it in full), True when the kernel cannot
    answer (not loaded yet, or this machine's byte order: the numpy re-read answers)."""
    kernel = jit.compiled(_reread_kernel)
    if kernel is None or not kernels.ready(wait=False):
        if kernel is None and kernels.ready(wait=False):  # imported after the kernels loaded: load it too
            kernels.start_warm_up()
        return True
    size = len(data)
    out_i8, out_f8 = np.empty(rows, dtype=np.int64), np.empty(10 * rows + 3 * obstacles + 1)
    try:
        status = kernel(np.frombuffer(data, dtype="<u4", count=size // 4), np.frombuffer(data, dtype=np.uint8),
                        np.frombuffer(data, dtype="<f8", offset=4, count=(size - 4) // 8), index, expected, limits,
                        factor, out_i8, out_f8)
    except TypeError as exc:  # "<u4" is not this machine's uint32 (big-endian): numpy answers
        kernels.record_dispatch_error(exc)
        return True
    return (out_i8, out_f8) if status == 0 else False
