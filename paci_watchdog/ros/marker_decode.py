"""MarkerArray columns -> the session's ObstacleSnapshot: validation, grouping into obstacles, containing
shapes, and the layout cache (`MarkerArrayReader`) that re-reads only the numbers of a message laid out
as the previous one.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from visualization_msgs.msg import Marker

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.limits import MAX_LENGTH
from paci_watchdog.core.obstacles import segment_frames
from paci_watchdog.ros import cdr
from paci_watchdog.ros.marker_cdr import _MESH_WORDS, _TAIL_WORDS, MarkerColumns, _Places, _read_cdr, marker_columns
from paci_watchdog.ros.reread_kernel import reread_numbers
from paci_watchdog.session.snapshot import Anchoring, MarkerObstacle, ObstacleSnapshot

SQRT3 = math.sqrt(3.0)
SQRT2 = math.sqrt(2.0)
OBSTACLE_MARKER_TYPES = (Marker.SPHERE, Marker.CUBE, Marker.CYLINDER)
MAX_MARKER_TYPE = Marker.ARROW_STRIP  # types are 0 (ARROW) .. 12 (ARROW_STRIP) in Jazzy
ROLL_TOLERANCE = 1e-6  # rad: markers whose rolls differ by less (mod pi) share one roll
SHAPE_TOLERANCE = 1e-9  # of the largest squared semi-axis: an orientation this close to the core's frame is exact

def _factorize(values: np.ndarray) -> tuple[np.ndarray, list]:
    """Codes (M,) and the distinct values in order of first appearance: hashing, cheaper than sorting strings."""
    items = values.tolist()
    distinct = list(dict.fromkeys(items))
    code = {v: i for i, v in enumerate(distinct)}
    return np.fromiter(map(code.__getitem__, items), dtype=np.int64, count=len(items)), distinct


def _growth_of(text: str, where: str) -> float | None:
    """Optional per-obstacle growth in the marker text, `growth_rate=0.05` (m/s); else the node's parameter."""
    text = text.strip()
    if not text.startswith("growth_rate="):
        return None
    try:
        value = float(text.split("=", 1)[1])
    except ValueError as exc:
        raise InputError(f"{where}: cannot read '{text}' as growth_rate=<m/s>") from exc
    if not math.isfinite(value) or value < 0 or value > MAX_LENGTH:
        raise InputError(f"{where}: growth_rate must be finite, >= 0 and at most {MAX_LENGTH:g} m/s, got {value}")
    return value


def _quat_matrices(q: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations of quaternions (n, 4) as x, y, z, w (normalised here; callers reject zero)."""
    x, y, z, w = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                     np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                     np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], 1)


def _validate_markers(cols: MarkerColumns, rows: np.ndarray, planning_frame: str, use_marker_orientation: bool,
                      largest_scale: np.ndarray) -> np.ndarray:
    """Check the obstacle markers `rows` at once; the first bad one (in message order) raises, naming it.

    largest_scale (rows, 1): each one's largest scale, its containing ellipsoid within MAX_LENGTH. Returns each
    row's growth rate from its text (NaN: none given)."""
    frame_of, frames_u = _factorize(cols.frames[rows])
    planning = planning_frame.lstrip("/")
    frame_ok = np.array([f.lstrip("/") in ("", planning) for f in frames_u], dtype=bool)
    text_of, texts_u = _factorize(cols.texts[rows])
    growth_u = np.full(len(texts_u), np.nan)
    text_ok = np.ones(len(texts_u), dtype=bool)
    for k, text in enumerate(texts_u):
        try:
            value = _growth_of(text, "")
        except InputError:
            text_ok[k] = False
        else:
            growth_u[k] = np.nan if value is None else value
    position, quat, scale = cols.poses[rows, :3], cols.poses[rows, 3:], cols.scales[rows]
    norm = np.linalg.norm(quat, axis=1)
    if (frame_ok.all() and text_ok.all() and (np.abs(position) <= MAX_LENGTH).all()
            and ((scale > 0) & (scale <= largest_scale)).all() and np.isfinite(norm).all()
            and not (use_marker_orientation and (norm < 1e-9).any())):
        return growth_u[text_of]  # all good (the usual case); else find the first bad marker below
    problems = np.column_stack([
        ~frame_ok[frame_of],
        ~np.all(np.abs(position) <= MAX_LENGTH, axis=1),  # NaN fails this too
        ~np.all((scale > 0) & (scale <= largest_scale), axis=1),
        ~np.isfinite(norm) | (use_marker_orientation & (norm < 1e-9)),
        ~text_ok[text_of]])
    bad = np.flatnonzero(problems.any(axis=1))
    if len(bad):
        j = int(bad[0])
        index = int(rows[j])
        where = f"obstacle marker {index} (ns '{cols.ns[index]}', id {int(cols.ids[index])})"
        kind = int(np.argmax(problems[j]))
        if kind == 0:
            raise InputError(f"{where} is in frame '{cols.frames[index]}', not the planning frame "
                             f"'{planning_frame}' (no tf2 here: publish predictions in the planning frame)")
        if kind == 1:
            raise InputError(f"{where} has a NaN, infinite or far-off position {position[j].tolist()} (the limit "
                             f"is {MAX_LENGTH:g} m from the origin)")
        if kind == 2:
            raise InputError(f"{where} has a non-positive, non-finite or huge scale {scale[j].tolist()} (the limit "
                             f"is {float(largest_scale[j, 0]):g} m, {MAX_LENGTH:g} m for its containing ellipsoid)")
        if kind == 3:
            raise InputError(f"{where}: marker orientation is not a valid quaternion {quat[j].tolist()}")
        _growth_of(cols.texts[index], where)  # raises with the marker named
    return growth_u[text_of]


def _orientation_roll(rotations: np.ndarray, extents: np.ndarray, positions: np.ndarray) -> float | None:
    """The roll under which the core's frame (frame of motion + one roll) places every step's ellipsoid
    exactly where its marker orientation does (up to the ellipsoid's symmetries); None when none does."""
    steps = len(rotations)
    unrolled = segment_frames(positions, 0.0)
    last = len(unrolled) - 1
    # a step is seen in the frames of both segments it bounds (one at the ends, where it is also held)
    step = np.concatenate([np.arange(steps), np.arange(steps)])
    segment = np.concatenate([np.clip(np.arange(steps) - 1, 0, last), np.clip(np.arange(steps), 0, last)])
    semi2 = (0.5 * extents[step]) ** 2
    wanted = np.einsum("nij,nj,nkj->nik", rotations[step], semi2, rotations[step])
    tolerance = SHAPE_TOLERANCE * semi2.max(axis=1)
    normal, binormal = unrolled[0][:, 1], unrolled[0][:, 2]
    y_axis, z_axis = rotations[0][:, 1], rotations[0][:, 2]  # width and height axes of the first marker
    for roll in (math.atan2(y_axis @ binormal, y_axis @ normal), math.atan2(-(z_axis @ normal), z_axis @ binormal)):
        frames = segment_frames(positions, roll)[segment]
        shape = np.einsum("nij,nj,nkj->nik", frames, semi2, frames)
        if np.all(np.abs(shape - wanted).max(axis=(1, 2)) <= tolerance):
            return roll
    return None


def obstacles_from_markers(msg, planning_frame: str, use_marker_orientation: bool = False,
                           max_markers: int = 100_000) -> ObstacleSnapshot:
    """Read the node's MarkerArray convention: one marker per (obstacle = ns, step = id).

    msg: a MarkerArray object, or its MarkerColumns (read_marker_array_cdr). Each marker is one step:
    its stamp, centre and its own full extents (scale x depth, y width, z height; CUBE and CYLINDER
    replaced by the ellipsoid containing them), so sizes change per step as the predictor sent them.
    The core has one roll per obstacle (frame of motion + roll); where the markers ask for more, the
    step is replaced by a shape containing it, never smaller than what was sent:

    - default: a marker's roll is its orientation's rotation about x. When the rolls of an
      obstacle's markers differ (mod pi, by more than ROLL_TOLERANCE), every step keeps its depth
      along the motion and gets a circular cross-section of its larger of width and height (roll
      0): it contains the step's ellipse at any roll, and so any roll between two steps.
    - use_marker_orientation: the marker's orientation is the ellipsoid's (x = depth, y = width,
      z = height, in the planning frame, identity included). When every step's ellipsoid is what
      the frame of motion with one roll gives, that roll is used; otherwise every step becomes a
      sphere of its largest semi-axis, which contains it whatever it turns to between steps.
    """
    if isinstance(msg, MarkerColumns):
        cols = msg
    else:
        if len(msg.markers) > max_markers:
            raise InputError(f"obstacle message has {len(msg.markers)} markers; the limit is {max_markers}")
        cols = marker_columns(msg)
    if len(cols) > max_markers:
        raise InputError(f"obstacle message has {len(cols)} markers; the limit is {max_markers}")
    grouping = _group(cols, planning_frame, use_marker_orientation)
    rows = grouping.rows
    return _assemble(grouping, cols.stamps[rows], cols.poses[rows, :3], cols.poses[rows, 3:], cols.scales[rows],
                     use_marker_orientation)


@dataclass(frozen=True, eq=False)
class _Grouping:
    """A snapshot's obstacles as everything but the markers' numbers decides them (types, actions, names,
    frames, texts), and the order of their steps; the markers' numbers are valid."""

    checked: np.ndarray  # the obstacle markers, validated (also those a later DELETEALL clears)
    rows: np.ndarray  # the markers kept, by obstacle in order of appearance, each obstacle's in stamp order
    ids: list  # obstacle names
    starts: np.ndarray  # each obstacle's first position in rows
    ends: np.ndarray
    follows: np.ndarray  # (len(rows) - 1,): the next row is the same obstacle's
    factor: np.ndarray  # (rows, 1): the containing ellipsoid's scale factor (CUBE, CYLINDER), else 1
    rates: list[float]  # per obstacle: growth rate from the markers' texts, NaN: none given
    ignored_types: set[int]
    delete_all: bool
    scale_limit: np.ndarray  # (checked, 1): the largest scale of each, its containing ellipsoid within MAX_LENGTH


def _containing_factor(types: np.ndarray) -> np.ndarray:
    """(rows, 1): the scale factor of the ellipsoid that contains each shape (CUBE: through the box's corners,
    CYLINDER: containing it, SPHERE: itself)."""
    return np.where(types == Marker.CUBE, SQRT3, np.where(types == Marker.CYLINDER, SQRT2, 1.0))[:, None]


def _not_cleared(ns: np.ndarray, rows: np.ndarray, clears: np.ndarray) -> np.ndarray:
    """Which marker rows no later DELETEALL clears: one with an empty ns clears every marker before it, one
    with a ns only that namespace's (rviz2 since Humble, visualization_msgs/Marker.msg)."""
    scopes = ns[clears]
    everything = clears[scopes == ""]
    last = np.full(len(rows), everything[-1] if len(everything) else -1)
    for scope in set(scopes.tolist()) - {""}:  # one pass per namespace a DELETEALL names (a few at most)
        mine = ns[rows] == scope
        last[mine] = np.maximum(last[mine], clears[scopes == scope][-1])
    return rows > last


def _group(cols: MarkerColumns, planning_frame: str, use_marker_orientation: bool) -> _Grouping:
    """Validate a snapshot's markers and group them into obstacles; InputError naming the first bad one."""
    actions, types = cols.actions, cols.types
    add = actions == Marker.ADD  # DELETE of one marker: a snapshot replaces everything anyway
    valid = (add & (types >= 0) & (types <= MAX_MARKER_TYPE)) | (actions == Marker.DELETE) | (
        actions == Marker.DELETEALL)
    if not valid.all():  # a marker that is not one: malformed, not "nothing to see"
        index = int(np.argmin(valid))
        where = f"marker {index} (ns '{cols.ns[index]}', id {int(cols.ids[index])})"
        if not add[index]:
            raise InputError(f"{where} has action {int(actions[index])}: not ADD (0), DELETE (2) or DELETEALL (3)")
        raise InputError(f"{where} has type {int(types[index])}: not a visualization_msgs/Marker type "
                         f"(0..{MAX_MARKER_TYPE})")
    shaped = (types == OBSTACLE_MARKER_TYPES[0]) | (types == OBSTACLE_MARKER_TYPES[1]) | (
        types == OBSTACLE_MARKER_TYPES[2])
    ignored = add & ~shaped
    ignored_types = set(types[ignored].tolist()) if ignored.any() else set()
    clears = np.flatnonzero(cols.actions == Marker.DELETEALL)
    checked = rows = np.flatnonzero(add & shaped)
    # the containing ellipsoid of a CUBE (x sqrt 3) or CYLINDER (x sqrt 2) must stay within MAX_LENGTH too
    scale_limit = MAX_LENGTH / _containing_factor(types[checked])
    growth = _validate_markers(cols, rows, planning_frame, use_marker_orientation, scale_limit)  # also if cleared later
    if len(clears):
        kept = _not_cleared(cols.ns, rows, clears)
        rows, growth = rows[kept], growth[kept]
    if not len(rows):
        nothing = np.empty(0, dtype=np.int64)
        return _Grouping(checked, nothing, [], nothing, nothing, np.empty(0, dtype=bool), np.empty((0, 1)), [],
                         ignored_types, bool(len(clears)), scale_limit)
    group, ids = _factorize(cols.ns[rows])  # obstacle index, in order of first appearance; by the ns as sent
    if "" in ids:  # named for people, and never the name of another obstacle
        ids[ids.index("")] = next(name for name in itertools.chain(["obstacle", "(no ns)"], (
            f"(no ns {k})" for k in itertools.count(2))) if name not in ids)
    stamps = cols.stamps[rows]
    order = np.lexsort((stamps, group))
    rows, group, stamps, growth = rows[order], group[order], stamps[order], growth[order]
    follows = group[1:] == group[:-1]
    starts = np.flatnonzero(np.concatenate(([True], ~follows)))
    ends = np.append(starts[1:], len(rows))
    same = follows & (stamps[1:] == stamps[:-1])
    duplicated = set(group[1:][same].tolist())
    unstamped = set(group[starts][stamps[starts] <= 0].tolist())
    if duplicated or unstamped:
        g = min(duplicated | unstamped)
        if g in duplicated:
            raise InputError(f"obstacle '{ids[g]}' has two predicted steps with the same stamp")
        raise InputError(f"obstacle '{ids[g]}' has a zero or negative stamp: every step needs its absolute time")
    types = types[rows]
    factor = _containing_factor(types)
    rates = np.fmax.reduceat(growth, starts).tolist()  # NaN only when no marker of the obstacle gave one
    return _Grouping(checked, rows, ids, starts, ends, follows, factor, rates, ignored_types, bool(len(clears)),
                     scale_limit)


def _assemble(grouping: _Grouping, stamps: np.ndarray, positions: np.ndarray, quat: np.ndarray, scales: np.ndarray,
              use_marker_orientation: bool) -> ObstacleSnapshot:
    """The snapshot of grouped markers from their numbers (grouping.rows' stamps, positions, quaternions x, y,
    z, w and scales), containing shapes applied (obstacles_from_markers)."""
    if not len(stamps):
        return ObstacleSnapshot(delete_all=grouping.delete_all, ignored_types=set(grouping.ignored_types))
    extents = scales * grouping.factor  # CUBE: through the box's corners; CYLINDER: containing it
    return _snapshot(grouping, stamps, positions, quat, extents, np.maximum.reduceat(extents, grouping.starts, axis=0),
                     float(extents.max(initial=0.0)), use_marker_orientation)


def _snapshot(grouping: _Grouping, stamps: np.ndarray, positions: np.ndarray, quat: np.ndarray, extents: np.ndarray,
              largest_extents: np.ndarray, overall: float, use_marker_orientation: bool) -> ObstacleSnapshot:
    """_assemble's snapshot from the rows' extents (containing shapes applied), each obstacle's largest extents
    and the largest of all (0 without rows), however they were computed (numpy, or the compiled re-read)."""
    snapshot = ObstacleSnapshot(delete_all=grouping.delete_all, ignored_types=set(grouping.ignored_types))
    if not len(stamps):
        return snapshot
    starts, ends = grouping.starts, grouping.ends
    raw = quat.tobytes()
    if raw == raw[:32] * len(quat):  # one orientation (bit for bit) for all markers: one roll
        x, y, z, w = quat[0].tolist()  # the same arithmetic as below, on one marker's floats
        first_rolls = [float(np.arctan2(2.0 * (w * x + y * z), w * w - x * x - y * y + z * z))] * len(starts)
        rolls_differ = [False] * len(starts)
    else:
        x, y, z, w = quat.T
        rolls = np.arctan2(2.0 * (w * x + y * z), w * w - x * x - y * y + z * z)  # about x, any quaternion norm
        rolled_apart = np.abs((rolls - np.repeat(rolls[starts], ends - starts) + 0.5 * np.pi) % np.pi - 0.5 * np.pi)
        first_rolls = rolls[starts].tolist()
        rolls_differ = (np.maximum.reduceat(rolled_apart, starts) > ROLL_TOLERANCE).tolist()
    rotations = _quat_matrices(quat) if use_marker_orientation else None
    largest = largest_extents.tolist()  # per obstacle: the scalar size
    add_obstacle = snapshot.obstacles.append
    for g, (name, start, end, first_roll, differ, rate) in enumerate(zip(
            grouping.ids, starts.tolist(), ends.tolist(), first_rolls, rolls_differ, grouping.rates, strict=True)):
        steps = slice(start, end)
        sizes, roll = extents[steps], first_roll
        if rotations is not None:  # use_marker_orientation
            found = _orientation_roll(rotations[steps], sizes, positions[steps])
            if found is None:
                sizes, roll = np.repeat(sizes.max(axis=1, keepdims=True), 3, axis=1), 0.0
                largest[g] = sizes.max(axis=0).tolist()
            else:
                roll = found
        elif differ:
            cross = sizes[:, 1:].max(axis=1, keepdims=True)
            sizes, roll = np.column_stack([sizes[:, :1], cross, cross]), 0.0
            largest[g] = sizes.max(axis=0).tolist()
        add_obstacle(MarkerObstacle(str(name), stamps[steps], positions[steps], sizes, roll,
                                    None if math.isnan(rate) else rate))
    # validated: positions within MAX_LENGTH, finite rolls and rates, stamps strictly increasing per obstacle;
    # the sizes are within MAX_LENGTH unless a containing shape (x sqrt 3, x sqrt 2) went beyond it
    follows = None if len(starts) == 1 else grouping.follows  # None: one obstacle, every step follows
    snapshot.anchoring = Anchoring(stamps, follows, largest, overall <= MAX_LENGTH, True)
    return snapshot


# Layout cache, kept: bench/results/ingest.json (in git history) measures a message laid out as the last at
# 0.109 vs 0.81 ms for a full decode of 500 markers (7.4x), 0.825 vs 2.93 ms for 2500 (3.6x).
class MarkerArrayReader:
    """Obstacle snapshots from CDR bytes, as read_marker_array_cdr and obstacles_from_markers give them (and
    raise), for a stream of messages: a message laid out as the previous one, byte for byte but for the
    markers' stamps, poses and scales (a predictor sending the same people and steps again), is not walked,
    validated and grouped again; only its numbers are read, checked and assembled."""

    def __init__(self, compiled: bool = True) -> None:
        self._layout: _Layout | None = None
        self.compiled = compiled  # re-read in one compiled call once the kernels are loaded (False: numpy only)

    def read(self, data: bytes | bytearray | memoryview, planning_frame: str,
             use_marker_orientation: bool = False) -> ObstacleSnapshot:
        data = bytes(data)
        layout = self._layout
        if layout is not None and layout.options == (planning_frame, use_marker_orientation):
            snapshot = layout.reread(data, self.compiled)
            if snapshot is not None:
                return snapshot
        self._layout = None
        try:
            cols, places = _read_cdr(data, 100_000)
        except InputError as exc:
            exc.malformed = True  # type: ignore[attr-defined]  # the bytes are no whole MarkerArray
            raise
        grouping = _group(cols, planning_frame, use_marker_orientation)
        rows = grouping.rows
        snapshot = _assemble(grouping, cols.stamps[rows], cols.poses[rows, :3], cols.poses[rows, 3:],
                             cols.scales[rows], use_marker_orientation)
        if places is not None:
            self._layout = _Layout(data, places, grouping, (planning_frame, use_marker_orientation))
        return snapshot


class _Layout:
    """Where a decoded message's numbers are, and what everything else in it decided (MarkerArrayReader).

    "Laid out the same" compares exactly the bytes the decoder reads apart from the numbers: the marker
    count, the string lengths and contents (frame, ns, text), id, type and action, and the counts and
    lengths that make a marker plain. Padding (which serializers leave uninitialized), colours, lifetimes
    and the other fields the decoder skips may differ."""

    def __init__(self, data: bytes, places: _Places, grouping: _Grouping, options: tuple[str, bool]) -> None:
        self.options, self.grouping, self.size = options, grouping, len(data)
        heads, ints, plain = places.heads, places.ints, places.plain
        ns_at, tail_at, mesh_at = plain[:, 0], plain[:, 1], plain[:, 2]
        words = [heads + 8, ns_at, ints, ints + 4, ints + 8, *(tail_at[:, None] + 4 * _TAIL_WORDS).T,
                 tail_at + 48, *(mesh_at[:, None] + 4 * _MESH_WORDS).T]
        self.word_at = np.concatenate([np.array([4]), np.stack(words, axis=1).ravel()]) >> 2  # with the count
        strings = [(heads + 12, plain[:, 3]), (ns_at + 4, plain[:, 4]), (tail_at + 52, plain[:, 5])]
        starts = np.concatenate([at for at, _ in strings])
        lengths = np.concatenate([n for _, n in strings])  # every byte, the NUL too: "worldX" is not "world"
        offsets = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
        self.byte_at = np.concatenate([np.array([0, 1]), np.repeat(starts, lengths) + offsets])  # with the encoding
        self.word_values = cdr.words(data)[self.word_at]
        self.byte_values = np.frombuffer(data, dtype=np.uint8)[self.byte_at]
        floats_at = cdr.align(ints + 12, 8)  # each marker's pose and scale (float64, aligned in the payload)
        doubles_at = cdr.double_index(floats_at)[:, None] + np.arange(10)  # in cdr.doubles' view
        self.checked_floats = doubles_at[grouping.checked]
        # each marker's numbers as reread checks them: positions within MAX_LENGTH, quaternions below 1e150 (so
        # their norms are finite too), scales positive and their containing ellipsoids within MAX_LENGTH
        below_1e150 = np.nextafter(1e150, 0.0)
        self.float_high = np.column_stack([np.full((len(grouping.checked), 3), MAX_LENGTH),
                                           np.full((len(grouping.checked), 4), below_1e150),
                                           np.repeat(grouping.scale_limit, 3, axis=1)])
        self.float_low = np.column_stack([-self.float_high[:, :7],
                                          np.full((len(grouping.checked), 3), np.nextafter(0.0, 1.0))])
        self.rows_in_checked = np.searchsorted(grouping.checked, grouping.rows)  # rows: some of checked, reordered
        self.kept_in_order = bool(np.array_equal(self.rows_in_checked, np.arange(len(grouping.checked))))
        self.position_at = doubles_at[grouping.rows][:, :3]
        self.stamp_words = heads[grouping.rows] >> 2
        self.nanosec_words = self.stamp_words + 1
        self.follows = None if grouping.follows.all() else grouping.follows  # None: one obstacle
        # the same checks and gathers as one compiled call (ros.reread_kernel.reread_numbers), for the usual options
        rows, checked = len(grouping.rows), len(grouping.checked)
        index = np.concatenate([[len(self.word_at), len(self.byte_at), checked, rows, len(grouping.starts)],
                                self.word_at, self.byte_at, self.checked_floats[:, 0], self.rows_in_checked,
                                self.stamp_words, grouping.follows, grouping.starts, [rows]]).astype(np.int64)
        expected = np.concatenate([self.word_values, self.byte_values]).astype(np.int64)
        limits = np.concatenate([self.float_low.ravel(), self.float_high.ravel()])
        factor = np.ascontiguousarray(grouping.factor[:, 0], dtype=np.float64)
        for a in (index, expected, limits, factor):
            a.setflags(write=False)
        self.kernel_inputs = None if options[1] else (index, expected, limits, factor, rows, len(grouping.starts))

    def reread(self, data: bytes, compiled: bool = True) -> ObstacleSnapshot | None:
        """The snapshot of data if it is laid out as this message and all its numbers are valid, else None
        (as few array calls as can be: this runs for every snapshot, its caches mostly cold). compiled: in one
        compiled call once the kernels are loaded (not with use_marker_orientation), else with numpy."""
        size = self.size
        if len(data) != size:
            return None
        if compiled and self.kernel_inputs is not None:
            index, expected, limits, factor, rows, obstacles = self.kernel_inputs
            found = reread_numbers(data, index, expected, limits, factor, rows, obstacles)
            if found is False:
                return None
            if found is not True:
                stamps, numbers = found
                positions, quat = numbers[:3 * rows].reshape(rows, 3), numbers[3 * rows:7 * rows].reshape(rows, 4)
                extents = numbers[7 * rows:10 * rows].reshape(rows, 3)
                largest = numbers[10 * rows:10 * rows + 3 * obstacles].reshape(obstacles, 3)
                return _snapshot(self.grouping, stamps, positions, quat, extents, largest, float(numbers[-1]), False)
        words = cdr.words(data)
        if not ((words[self.word_at] == self.word_values).all()
                and (np.frombuffer(data, dtype=np.uint8)[self.byte_at] == self.byte_values).all()):
            return None
        doubles = cdr.doubles(data)
        floats = doubles[self.checked_floats]
        if len(floats):
            # every number within its bounds (NaN is within none); else read again in full: it says which
            # marker is bad
            if not ((floats >= self.float_low) & (floats <= self.float_high)).all():
                return None
            quat = floats[:, 3:7]
            if self.options[1] and (np.sqrt(np.add.reduce(quat * quat, axis=1)) < 1e-9).any():
                return None
        grouping = self.grouping
        stamps = words.view("<i4")[self.stamp_words].astype(np.int64) * 1_000_000_000 + words[self.nanosec_words]
        if len(stamps) > 1:  # steps in another order, repeated or unstamped: grouped again in full
            steps = np.diff(stamps)
            if self.follows is not None:
                steps = steps[self.follows]
            if (len(steps) and steps.min() <= 0) or stamps.min() <= 0:
                return None
        elif len(stamps) and stamps[0] <= 0:
            return None
        kept = floats if self.kept_in_order else floats[self.rows_in_checked]
        return _assemble(grouping, stamps, doubles[self.position_at], kept[:, 3:7], kept[:, 7:], self.options[1])

