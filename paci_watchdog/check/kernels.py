"""The conservative check as one compiled kernel (numba), with its numpy original as fallback: the dispatch.

The kernel itself is `kernel_check` (on `kernel_geometry`'s scalar bounds), compiled by `jit`; the numpy
original is `conservative.check_obstacles_numpy` on `narrow_numpy`. Here: loading the kernel (`ready`,
`start_warm_up`, `state`), and `check`, which packs a sweep and obstacles into the kernel's few arrays and
hands back its outputs (`Checked`), or None while the kernel is not ready (numpy answers then).

Start-up: the kernel is cached on disk (numba `cache=True`, see `jit`). The node calls `start_warm_up()`
so that loading or compiling it never delays a verdict: until it is ready the numpy path answers. Loading
compiles every function marked for numba by then, the MarkerArray re-read kernel (`ros.reread_kernel`)
included when it is imported; one imported later is compiled by the next `start_warm_up` or `ready`.
"""

from __future__ import annotations

import functools
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from paci_watchdog.check import jit, kernel_check, kernel_geometry
from paci_watchdog.check.narrow_numpy import segment_ellipsoid_lower_bound_numpy
from paci_watchdog.check.sweep import ConservativeSweep, capsule_table

if TYPE_CHECKING:
    from paci_watchdog.core.obstacles import ObstaclePrediction

_lock = threading.Lock()
_ready = threading.Event()
_warm_thread: threading.Thread | None = None
compile_seconds: float | None = None  # how long loading (cache hit) or compiling the kernels took
compile_error: str | None = None
dispatch_error: str | None = None  # set if a call ever had argument types the compiled kernel does not take


def _compile() -> None:
    """Import numba, then load every function marked for it from the on-disk cache, or compile (and cache) it."""
    global compile_seconds, compile_error
    with _lock:
        if (_ready.is_set() and not jit.pending()) or compile_error is not None:
            return
        if not jit.ENABLED:
            compile_error = "disabled by PACI_WATCHDOG_NUMBA"
            return
        start = time.perf_counter()
        try:
            import numba

            jit.compile_pending(numba)
            # the dispatcher's first typeof of an array imports numpy.ma (tens of ms): here, not in the first check
            import numpy.ma  # noqa: F401
        except Exception as exc:
            compile_error = repr(exc)
            return
        compile_seconds = (compile_seconds or 0.0) + time.perf_counter() - start
        _ready.set()


def start_warm_up() -> threading.Thread | None:
    """Load or compile the kernel in a background thread; until it is ready, calls use numpy.

    For the node: its first verdicts must not wait for a compilation (a cold cache takes seconds). Again
    after loading, for a kernel module imported since (`jit.pending`).
    """
    global _warm_thread
    if (_ready.is_set() and not jit.pending()) or compile_error is not None:
        return None
    with _lock:
        if _warm_thread is None or not _warm_thread.is_alive():
            _warm_thread = threading.Thread(target=_compile, name="paci_watchdog-jit", daemon=True)
            _warm_thread.start()
    return _warm_thread


def record_dispatch_error(exc: Exception) -> None:
    """A compiled kernel refused a call's argument types (numpy answered it): for `state`."""
    global dispatch_error
    dispatch_error = repr(exc)


def ready(wait: bool = True) -> bool:
    """Is the compiled kernel usable now? With wait and no background warm-up running, load it here."""
    if _ready.is_set():
        return True
    if compile_error is not None:
        return False
    thread = _warm_thread
    if thread is not None and thread.is_alive():
        return False  # warming in the background: do not block, use numpy meanwhile
    if wait:
        _compile()
    return _ready.is_set()


def state() -> str:
    """Which check runs now, for diagnostics: "compiled", or "numpy" with the reason."""
    if _ready.is_set():
        if dispatch_error is None:
            return "compiled"
        return f"compiled (a call it could not take went to numpy: {dispatch_error})"
    if compile_error is not None:
        return f"numpy (compiled kernel unavailable: {compile_error})"
    thread = _warm_thread
    if thread is not None and thread.is_alive():
        return "numpy (compiled kernel loading)"
    return "numpy (compiled kernel not loaded)"


@dataclass
class Checked:
    """What one compiled check returns (`kernel_check._check_kernel`), every obstacle's results in shared buffers:
    obstacle o owns rows[end(o-1, 0):end(o, 0)] (and likewise far: column 1, inside: 2, hits: 3, its at-risk
    segments: 4), end(o, column) = ends[5 o + column].

    rows (R, 3): start, end, separation lower bound of each (slab, obstacle interval) row; row_slab (R,);
    row_capsule (R,) the closest capsule; far (F, 3): start, end, separation bound of the block pairs settled
    as far; inside (G, 4): start, end, block, separation bound of the blocks inside an obstacle; hits (H, 4):
    start, end, capsule, slab of every possible contact. Views of out_f8 and out_i8, made when read."""

    status: int  # 0 judged; 2 one obstacle needs too many pairs; 3 all of them together do
    needed: list[int]  # status 2: (obstacle, pairs); status 3: (rows,)
    capacity: tuple[int, int, int]  # R, F, G
    out_f8: np.ndarray
    out_i8: np.ndarray
    ends: list[int]  # (O x 5) flat, Python numbers: a numpy scalar costs a microsecond or more per obstacle
    summary: list[float]  # (O x 2) flat: smallest separation bound, first contact time (inf: none)

    def part(self, o: int) -> Callable[[str], np.ndarray]:
        """Obstacle o's arrays by name (rows, row_slab, far, inside, hits), sliced when asked for: the
        `conservative.ConservativeVerdict.detail` of the kernel's verdicts."""
        return functools.partial(self._part, o)

    def _part(self, o: int, name: str) -> np.ndarray:
        column = _PART_COLUMN[name]
        lo = 0 if o == 0 else self.ends[5 * o - 5 + column]
        return self.whole(name)[lo:self.ends[5 * o + column]]

    def segments(self, lo: int, hi: int) -> list[int]:
        """The at-risk segments lo:hi of the list the kernel wrote (obstacle o's: end(o-1, 4):end(o, 4))."""
        at = 2 * self.capacity[0] + 5 * (len(self.ends) // 5) + 3
        return self.out_i8[at + lo:at + hi].tolist()

    def whole(self, name: str) -> np.ndarray:
        """One output whole, as `_check_kernel` carves it."""
        r = self.capacity[0]
        if name == "row_slab":
            return self.out_i8[:r]
        if name == "row_capsule":
            return self.out_i8[r:2 * r]
        start, width, count = _float_outputs(*self.capacity)[name]
        return self.out_f8[start:start + width * count].reshape(count, width)


_PART_COLUMN = {"rows": 0, "row_slab": 0, "far": 1, "inside": 2, "hits": 3}  # Checked.ends' column of each part


@functools.lru_cache(maxsize=8)  # per check: the capacity changes rarely
def _float_outputs(rows: int, far: int, inside: int) -> dict[str, tuple[int, int, int]]:
    """Where out_f8 holds each float output (start, columns, rows), in `_check_kernel`'s order; "end": its size.
    Read only (cached)."""
    layout, start = {}, 0
    for name, width, count in (("rows", 3, rows), ("far", 3, far), ("inside", 4, inside),
                               ("hits", 4, rows + inside)):
        layout[name] = (start, width, count)
        start += width * count
    layout["end"] = (start, 0, 0)
    return layout


class _Workspace(threading.local):
    """Scratch buffers kept between checks (per thread) and the output sizes to allocate next time."""

    def __init__(self) -> None:
        self.capacity = (4096, 1024, 256)  # rows, far, inside: grown to what a check needed
        self.scratch: tuple[np.ndarray, ...] = ()
        self.scratch_for: tuple[tuple[int, int, int], int, int] = ((0, 0, 0), 0, 0)
        self.frames = np.empty((64, 3, 3))  # the obstacles' frames (the kernel writes them; nothing returns them)

    def buffers(self, capsules: int, segments: int) -> tuple[np.ndarray, ...]:
        """The capacity as an array, then scratch_f8 (geometry, sep, key, box), scratch_i8 (frame_of, near,
        heap, row_source), scratch_u8 (refined, touched, flags) for it, as `_check_kernel` carves them."""
        if self.scratch_for != (self.capacity, capsules, segments):
            rows = self.capacity[0]
            self.scratch = (np.array(self.capacity, dtype=np.int64), np.empty((8 + capsules) * rows + 7),
                            np.empty(4 * rows, dtype=np.int64),
                            np.empty((capsules + 1) * rows + segments, dtype=np.uint8))
            self.scratch_for = (self.capacity, capsules, segments)
        return self.scratch

    def frames_for(self, count: int) -> np.ndarray:
        if self.frames.shape[0] < count:
            self.frames = np.empty((max(count, 2 * self.frames.shape[0]), 3, 3))
        return self.frames


_workspace = _Workspace()


def _sweep_inputs(sweep: ConservativeSweep) -> tuple:
    """The sweep packed as `_check_kernel` carves it (floats, then the counts and integers), its segment
    numbering and settings (cached: once per plan)."""
    cached = sweep.kernel_inputs
    if cached is None:
        i8 = np.int64
        segment = np.asarray(sweep.slab_segment, dtype=i8)
        offset = -int(segment.min()) if len(segment) else 0
        table = sweep.capsule_table
        if table is None:  # a sweep not made by build_sweep (the tests' synthetic ones)
            table = capsule_table(sweep.sphere_centre, sweep.sphere_radius, sweep.half_axis, sweep.radius)
        floats = np.concatenate([np.asarray(x, dtype=float).ravel() for x in (
            sweep.slab_start, sweep.slab_end, sweep.robot_centre, sweep.robot_radius, sweep.block_centre,
            sweep.block_radius, sweep.block_start, sweep.block_end, sweep.a, sweep.b, sweep.radius, table)])
        slabs, capsules = sweep.a.shape[:2]
        segments = (int(segment.max()) if len(segment) else 0) + offset + 1
        ints = np.concatenate([[slabs, capsules, len(sweep.block_first), segments], segment, sweep.block_first,
                               sweep.block_count]).astype(i8)
        settings = sweep.settings
        cached = ((floats, ints), offset, segments, (float(settings.distance_horizon), int(settings.refine_iterations)))
        sweep.kernel_inputs = cached
    return cached


Run = tuple[Sequence[float], float | None, float, int, int]  # timing terms, scale (None: as is), anchor, blocks


def run_header(runs: Sequence[Run]) -> list[float]:
    """The runs' part of the kernel's header (`_check_kernel`): per run its timing terms, the scale (0: as is) and
    anchor of its clock and its blocks. The same for every advice with the same runs: made once (`advice._Ladder`)."""
    header: list[float] = []
    for terms, scale, anchor, block_lo, block_hi in runs:
        header.extend(terms)
        header.extend((0.0 if scale is None else scale, anchor, block_lo, block_hi))
    return header


def _packed(obstacles: Sequence[ObstaclePrediction], runs: Sequence[Run],
            header: RunHeader | None = None) -> tuple[tuple[np.ndarray, ...], int]:
    """The kernel's header (`_check_kernel`: the runs' part, `run_header`; per obstacle its roll's cosine and sine,
    growth rate and number of samples; then the held slabs' tail, `RunHeader`'s when given), every
    obstacle's samples and sample table end to end, and how many frames the kernel computes
    (`_segment_frames_into`): max(S-1, 1) per obstacle. Run r's obstacle i is kernel obstacle r * O + i; every run
    shares the obstacles' one set of samples, sample table, frames and spatial cut."""
    if header is not None:
        made, frame_count = header.make(obstacles)
    else:  # one list, one array (the re-check's: as it was)
        numbers: list[float] = [float(len(runs)), float(len(obstacles)), *run_header(runs)]
        frame_count = 0
        for o in obstacles:
            samples = len(o.times)
            numbers.extend((math.cos(o.roll), math.sin(o.roll), o.growth_rate, samples))
            frame_count += max(samples - 1, 1)
        made = np.array(numbers)
    if len(obstacles) == 1:
        times, table = obstacles[0].times, obstacles[0].sample_table
    else:
        times = np.concatenate([o.times for o in obstacles])
        table = np.concatenate([o.sample_table for o in obstacles])
    return (made, np.ascontiguousarray(times), np.ascontiguousarray(table)), frame_count


class RunHeader:
    """The kernel's header for fixed runs (and the held slabs' tail) and any obstacles: per obstacle count a
    template with the runs' and the tail's numbers in place, copied and completed with the obstacles' per call
    (making the whole array from a Python list cost ~10 us an advice, its runs and held pieces being most of it).
    The same for every advice with the same runs: made once (`advice._Ladder`)."""

    def __init__(self, runs: Sequence[Run], tail: np.ndarray | Sequence[float] = ()) -> None:
        # the tail as an array (`held_tail`'s: the stop's pieces, hundreds of numbers live), joined as one
        self.runs, self.prefix, self.tail = len(runs), run_header(runs), np.asarray(tail, dtype=float)
        self._templates: dict[int, np.ndarray] = {}

    def make(self, obstacles: Sequence[ObstaclePrediction]) -> tuple[np.ndarray, int]:
        """The header for these obstacles and how many frames the kernel computes for them."""
        count = len(obstacles)
        template = self._templates.get(count)
        if template is None:
            template = np.concatenate((np.array([float(self.runs), float(count), *self.prefix,
                                                 *([0.0] * (4 * count))]), self.tail))
            self._templates[count] = template
        own: list[float] = []
        frame_count = 0
        for o in obstacles:
            samples = len(o.times)
            own.extend((math.cos(o.roll), math.sin(o.roll), o.growth_rate, samples))
            frame_count += max(samples - 1, 1)
        header = template.copy()
        at = 2 + len(self.prefix)
        header[at:at + 4 * count] = own
        return header, frame_count


def check(sweep: ConservativeSweep, obstacles: Sequence[ObstaclePrediction], timing_terms: Sequence[float],
          band: float, max_rows: int, early: bool = False) -> Checked | None:
    """The whole conservative check in one compiled call; None while the kernel is not ready (use numpy).
    early: each obstacle judged only until its first contact (`kernel_check._check_rows`: the advice's runs)."""
    if not (_ready.is_set() or ready()) or not obstacles:
        return None
    packed, frame_count = _packed(obstacles, [(timing_terms, None, 0.0, 0, len(sweep.block_first))])
    return _call(sweep, packed, frame_count, len(obstacles), band, max_rows, int(early))


def check_runs(sweep: ConservativeSweep, obstacles: Sequence[ObstaclePrediction], runs: Sequence[Run], band: float,
               max_rows: int, inputs: tuple | None = None, until_clear: bool = False,
               held: np.ndarray | None = None, header: RunHeader | None = None) -> Checked | None:
    """The speed advice's runs in one compiled call: per run (timing terms, scale, anchor, first and end block)
    every obstacle on the clock u = anchor + scale (t - anchor) (`advice.retimed`'s times and growth, to the bit;
    scale None: as it is) against those blocks of the sweep, judged until its first contact with the shared
    spatial cut and no separation refined (`kernel_check._check_rows`, early == 2). Kernel obstacle r * O + i
    is run r's obstacle i. until_clear: the runs judged in order until one is clear, the later ones not judged
    (empty; early == 3). None while the kernel is not ready. inputs: the sweep packed (`joined_inputs`; default
    the sweep's own, `_sweep_inputs`); held: slabs appended to the sweep's in place (`held_tail`: the stop's);
    header: `RunHeader(runs, held)` when made already (held then not read)."""
    if not (_ready.is_set() or ready()) or not obstacles or not runs:
        return None
    if header is None:
        header = RunHeader(runs, () if held is None else held)
    packed, frame_count = _packed(obstacles, runs, header)
    return _call(sweep, packed, frame_count, len(obstacles) * len(runs), band, max_rows, 3 if until_clear else 2,
                 inputs)


def held_tail(first: int, count: int, edges: np.ndarray, block: int) -> np.ndarray:
    """Slabs appended to a sweep for the compiled check without copying its capsules (`kernel_check._with_held`):
    the sweep's slabs first..first+count-1 held over each piece [edges[p], edges[p+1]] (piece-major), in blocks
    of `block` consecutive ones. The header's tail: what `joined_inputs` packs for those slabs (`advice.held_slabs`)
    and their `conservative.block_spheres`, to the bit, made in the kernel from the sweep's own inputs (the speed
    advice's stop, whose held slabs change with every measured progress: gathering and packing them in numpy
    cost about 0.4 ms a check, more than its kernel pass)."""
    return np.concatenate([[count, first, len(edges) - 1, block], edges])


def joined_inputs(sweep: ConservativeSweep, keep: np.ndarray, slab_start: np.ndarray, slab_end: np.ndarray,
                  blocks: tuple[np.ndarray, ...]) -> tuple:
    """`_sweep_inputs` of the sweep with slabs appended (its blocks from len(sweep.block_first) on): slab i of
    them is the sweep's slab keep[i] (its capsules, robot sphere and segment) at times [slab_start[i],
    slab_end[i]], in blocks (first, count, centre, radius, start, end: `conservative.block_spheres`). What
    `_sweep_inputs` gives for such a sweep, to the bit, packed straight from the sweep's own inputs: the speed
    advice's stop (held slabs), whose times change with every measured progress, without a sweep of its own."""
    (floats, ints), offset, segments, settings = _sweep_inputs(sweep)
    slabs, caps, blocks_before = int(ints[0]), int(ints[1]), int(ints[2])
    held, first, count = len(keep), blocks[0], blocks[1]
    added = len(first)
    out = np.empty(len(floats) + held * (6 + 15 * caps) + 6 * added)
    at, src = 0, 0
    # (source width per slab or block, the appended part): in _sweep_inputs' order
    parts: list[tuple[int, int | np.ndarray]] = [
        (slabs, slab_start), (slabs, slab_end), (3 * slabs, 3), (slabs, 1), (3 * blocks_before, blocks[2]),
        (blocks_before, blocks[3]), (blocks_before, blocks[4]), (blocks_before, blocks[5]),
        (3 * slabs * caps, 3 * caps), (3 * slabs * caps, 3 * caps), (slabs * caps, caps), (8 * slabs * caps, 8 * caps)]
    for width, extra in parts:
        out[at:at + width] = floats[src:src + width]
        at, src = at + width, src + width
        if isinstance(extra, int):  # per slab: the sweep's own rows keep, gathered straight into place
            source = floats[src - width:src].reshape(slabs, extra)
            np.take(source, keep, axis=0, out=out[at:at + held * extra].reshape(held, extra))
            at += held * extra
        else:
            values = np.asarray(extra, dtype=float).ravel()
            out[at:at + len(values)] = values
            at += len(values)
    segment = ints[4:4 + slabs]
    header = np.array([slabs + held, caps, blocks_before + added, segments], dtype=np.int64)
    joined = np.concatenate([header, segment, segment[keep], ints[4 + slabs:4 + slabs + blocks_before],
                             np.asarray(first, dtype=np.int64) + slabs, ints[4 + slabs + blocks_before:],
                             np.asarray(count, dtype=np.int64)])
    return (out[:at], joined), offset, segments, settings


def _call(sweep: ConservativeSweep, packed: tuple[np.ndarray, ...], frame_count: int, count: int, band: float,
          max_rows: int, early: int, inputs: tuple | None = None) -> Checked | None:
    """One call of the compiled check on packed obstacles (count of them), its buffers grown until they hold it."""
    (sweep_f8, sweep_i8), offset, segments, (horizon, iterations) = inputs or _sweep_inputs(sweep)
    frames = _workspace.frames_for(frame_count)
    capsules = int(sweep_i8[1])
    while True:
        rows_cap, far_cap, inside_cap = _workspace.capacity
        scratch = _workspace.buffers(capsules, segments)
        floats = _float_outputs(rows_cap, far_cap, inside_cap)["end"][0]
        out_f8 = np.empty(floats + 2 * count)  # rows, far, inside, hits, summary
        # row_slab, row_capsule, ends, needed, segments
        out_i8 = np.empty(2 * rows_cap + 5 * count + 3 + count * segments, dtype=np.int64)
        try:
            status = kernel_check._check_kernel(sweep_f8, sweep_i8, *packed, frames, horizon, iterations, band,
                                                max_rows, offset, early, *scratch, out_f8, out_i8)
        except TypeError as exc:  # types the one compiled signature does not take: numpy answers, never a failure
            record_dispatch_error(exc)
            return None
        numbers = out_i8[2 * rows_cap:2 * rows_cap + 5 * count + 3].tolist()  # ends, needed
        needed = numbers[5 * count:]
        if status != 1:
            break
        # a buffer was too small: grow to what was needed (and some), judge again
        rows_cap, far_cap, inside_cap = (max(have, int(need * 1.25) + 16)
                                         for have, need in zip(_workspace.capacity, needed, strict=True))
        _workspace.capacity = (rows_cap, far_cap, inside_cap)
    return Checked(int(status), needed, (rows_cap, far_cap, inside_cap), out_f8, out_i8, numbers[:5 * count],
                   out_f8[floats:].tolist())


def segment_ellipsoid_lower_bound(p0: np.ndarray, p1: np.ndarray, semi: np.ndarray, iterations: int,
                                  need: np.ndarray | None = None) -> np.ndarray:
    """Compiled `segment_ellipsoid_lower_bound_numpy` (same arguments, same result)."""
    need = np.full(len(p0), np.inf) if need is None else np.broadcast_to(need, (len(p0),))
    if not ready():
        return segment_ellipsoid_lower_bound_numpy(p0, p1, semi, iterations, need)
    f8 = np.float64
    out = np.empty(len(p0))
    with _lock:
        kernel = cast(Any, kernel_geometry._segment_bounds_kernel)
        if not kernel.signatures:  # compiled on first use only: the node never needs it
            kernel.compile(kernel_geometry.SEGMENT_SIGNATURE)
    kernel(np.asarray(p0, dtype=f8), np.asarray(p1, dtype=f8), np.asarray(semi, dtype=f8), int(iterations),
           np.asarray(need, dtype=f8), out)
    return out


def segment_frames(positions: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """Compiled `obstacles.segment_frames` (the frames the compiled check uses), for the tests."""
    positions = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 3)
    if not ready():
        from paci_watchdog.core.obstacles import segment_frames as numpy_frames

        return numpy_frames(positions, roll)
    out = np.empty((max(len(positions) - 1, 1), 3, 3))
    with _lock:
        kernel = cast(Any, kernel_geometry._segment_frames_kernel)
        if not kernel.signatures:  # compiled on first use only: the node never needs it
            kernel.compile(kernel_geometry.FRAMES_SIGNATURE)
    kernel(positions, math.cos(roll), math.sin(roll), out)
    return out
