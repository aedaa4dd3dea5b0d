"""The compiled conservative check (numba, `jit`): the whole check of every obstacle in one pass.

Why: the numpy check spends its time in ~100 calls of fixed cost (a few microseconds each: occupancy
under the timing model, obstacle intervals x slab blocks, the block cut, the rows, the robot's
sphere, the narrow phase, the verdict), not in the work (a few thousand capsule-ellipsoid pairs).
`_check_rows` does all of it in one pass over the rows, so the cost follows the work; `_check_kernel`,
the one compiled entry, takes its arrays packed into few (each array argument costs a dispatch) and
carves them into views for it. `kernels` packs the arrays, calls it and reads its outputs.

Both paths produce the same rows in the same order with the same valid lower bound on the separation
of every (slab, obstacle interval) row from the robot (to rounding: the same arithmetic in the same
order), with the same "refine only where it can matter" rounds (`conservative.check_obstacles_numpy`
and `narrow_numpy` are the numpy original).
"""

from __future__ import annotations

from types import ModuleType
from typing import Any

import numpy as np

from paci_watchdog.check.jit import entry, jit
from paci_watchdog.check.kernel_geometry import _after, _interval_bounds, _segment_frames_into
from paci_watchdog.check.kernel_narrow import _narrow_group


@jit
def _occupancy_s(start: float, end: float, timing: np.ndarray, ti: int) -> tuple[float, float, bool]:
    """`Timing.occupancy` of one plan-time slab [start, end]: wall interval [lo, hi] and whether it is live.

    timing[ti]: `Timing.occupancy_terms` (m, lead, tolerance, w0, progress_lo, progress_hi, speed, floor)."""
    m, lead, tol, w0 = timing[ti, 0], timing[ti, 1], timing[ti, 2], timing[ti, 3]
    progress_lo, progress_hi, speed, floor = timing[ti, 4], timing[ti, 5], timing[ti, 6], timing[ti, 7]
    cap = start - lead - tol
    lo = max(m, m + start - tol - progress_hi)
    if cap > w0:
        lo = max(lo, cap)
    hi = max(m, w0) + (end - progress_lo + tol) / speed
    lo = max(lo, floor)
    return lo, max(hi, lo), (end >= progress_lo - tol) and (lo <= hi)


@jit
def _robot_cut(r: int, row_slab: np.ndarray, robot_centre: np.ndarray, robot_radius: np.ndarray,
               geometry: np.ndarray) -> float:
    """Row r's first cut: the robot's sphere of its slab against the obstacle's bounds (a lower bound for
    every capsule; `_check_rows` phase B's, the same arithmetic)."""
    kk = row_slab[r]
    dx, dy = robot_centre[kk, 0] - geometry[r, 0], robot_centre[kk, 1] - geometry[r, 1]
    dz = robot_centre[kk, 2] - geometry[r, 2]
    return (np.sqrt(dx * dx + dy * dy + dz * dz) - robot_radius[kk]
            - max(geometry[r, 3], max(geometry[r, 4], geometry[r, 5])) - geometry[r, 6])


@jit
def _decide_block(row_lo: int, row_hi: int, inside_lo: int, inside_hi: int, row_slab: np.ndarray,
                  row_source: np.ndarray, robot_centre: np.ndarray, robot_radius: np.ndarray, geometry: np.ndarray,
                  frame_of: np.ndarray,
                  frames: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray, capsule_table: np.ndarray,
                  iterations: int, band: float, near: np.ndarray, sep: np.ndarray, refined: np.ndarray,
                  touched: np.ndarray, heap: np.ndarray, key: np.ndarray, rows: np.ndarray, row_capsule: np.ndarray,
                  inside: np.ndarray) -> float:
    """The early check's rows row_lo:row_hi and inside pairs inside_lo:inside_hi of one block: every row's
    separation bound (the robot's sphere; where it is <= 0 the narrow phase's contact rounds, horizon 0: no
    separation refined beyond deciding contact) into rows[:, 2]; returns the earliest contact's start (inf:
    none)."""
    count = 0
    for r in range(row_lo, row_hi):
        cut = _robot_cut(r, row_slab, robot_centre, robot_radius, geometry)
        rows[r, 2], row_capsule[r] = cut, 0
        if cut <= 0.0:
            near[count] = r
            count += 1
    if count:
        _narrow_group(near, count, row_source, geometry, frame_of, frames, a, b, radius, capsule_table, 0.0,
                      iterations, band, sep, refined, touched, heap, key, rows, row_capsule)
    first = np.inf
    for r in range(row_lo, row_hi):
        if rows[r, 2] <= 0.0:
            first = min(first, rows[r, 0])
    for g in range(inside_lo, inside_hi):
        first = min(first, inside[g, 0])
    return first


# --------------------------------------------------------------------------------------------------
# the speed advice's shared spatial cut: where an obstacle can be at all, whatever its timing

HEADER_PARAMS = 11  # per kernel obstacle (made from the header): roll cosine, sine, growth rate, table row, timing,
# owner, frame, scale and anchor of its clock, its blocks
RUN_TERMS = 12  # per run in the header: its timing terms (8), the scale and anchor of its clock, its blocks

PRUNE_CHUNK = 8  # obstacle intervals per chunk sphere of the shared spatial cut
PRUNE_SLACK = 1e-9  # m taken off the shared cut's bound: its pairs are then far by the per-pair bound too,
# whatever the rounding of either


@jit
def _interval_spheres(table: np.ndarray, tfirst: int, count: int, spheres: np.ndarray, base: int,
                      chunks: np.ndarray, chunk_base: int) -> None:
    """Per obstacle interval j = 0..count (before the first sample, between samples j-1 and j, after the last) a
    sphere (centre, radius) holding the obstacle without its growth throughout j, into spheres[base + j]: the
    centre moves on the segment between the samples and each extent between theirs, so the ball about the
    segment's middle of half its length plus half the largest extent holds every ball `_interval_bounds`
    bounds a part of j by (its middle on the segment, its motion, half its largest extent). It depends on the
    samples' positions only, not their times: one for every re-timing of the obstacle. Per PRUNE_CHUNK
    consecutive intervals a sphere holding theirs, into chunks[chunk_base + q]."""
    for j in range(count + 1):
        lo, hi = tfirst + min(max(j - 1, 0), count - 1), tfirst + min(j, count - 1)
        dx, dy, dz = table[hi, 0] - table[lo, 0], table[hi, 1] - table[lo, 1], table[hi, 2] - table[lo, 2]
        extent = max(max(table[lo, 3], table[hi, 3]), max(max(table[lo, 4], table[hi, 4]),
                                                          max(table[lo, 5], table[hi, 5])))
        for k in range(3):
            spheres[base + j, k] = 0.5 * (table[lo, k] + table[hi, k])
        spheres[base + j, 3] = 0.5 * np.sqrt(dx * dx + dy * dy + dz * dz) + 0.5 * extent
    for q in range((count + PRUNE_CHUNK) // PRUNE_CHUNK):
        j0, j1 = base + q * PRUNE_CHUNK, base + min((q + 1) * PRUNE_CHUNK, count + 1)
        for k in range(3):
            low, high = np.inf, -np.inf
            for j in range(j0, j1):
                low, high = min(low, spheres[j, k]), max(high, spheres[j, k])
            chunks[chunk_base + q, k] = 0.5 * (low + high)
        reach = 0.0
        for j in range(j0, j1):
            dx, dy = spheres[j, 0] - chunks[chunk_base + q, 0], spheres[j, 1] - chunks[chunk_base + q, 1]
            dz = spheres[j, 2] - chunks[chunk_base + q, 2]
            reach = max(reach, np.sqrt(dx * dx + dy * dy + dz * dz) + spheres[j, 3])
        chunks[chunk_base + q, 3] = reach


@jit
def _sphere_gap(centre: np.ndarray, radius: np.ndarray, blk: int, spheres: np.ndarray, at: int) -> float:
    """The distance between block blk's sphere and spheres[at], less both radii (a lower bound between them)."""
    dx, dy = centre[blk, 0] - spheres[at, 0], centre[blk, 1] - spheres[at, 1]
    dz = centre[blk, 2] - spheres[at, 2]
    return np.sqrt(dx * dx + dy * dy + dz * dz) - radius[blk] - spheres[at, 3]


# --------------------------------------------------------------------------------------------------
# the whole check, and its one entry


@jit
def _check_rows(slab_start: np.ndarray, slab_end: np.ndarray, slab_segment: np.ndarray, robot_centre: np.ndarray,
                robot_radius: np.ndarray, block_first: np.ndarray, block_count: np.ndarray,
                block_centre: np.ndarray, block_radius: np.ndarray, block_start: np.ndarray, block_end: np.ndarray,
                a: np.ndarray, b: np.ndarray, radius: np.ndarray, capsule_table: np.ndarray, timing: np.ndarray,
                firsts: np.ndarray, times: np.ndarray, table: np.ndarray, params: np.ndarray, frames: np.ndarray,
                horizon: float, iterations: int, band: float, max_rows: int, segment_offset: int, rows: np.ndarray,
                row_slab: np.ndarray, row_capsule: np.ndarray, source: np.ndarray, row_source: np.ndarray,
                geometry: np.ndarray, frame_of: np.ndarray,
                near: np.ndarray, sep: np.ndarray, refined: np.ndarray, touched: np.ndarray, heap: np.ndarray,
                key: np.ndarray, box: np.ndarray, far: np.ndarray, inside: np.ndarray, hits: np.ndarray,
                flags: np.ndarray, segments: np.ndarray, ends: np.ndarray, summary: np.ndarray,
                needed: np.ndarray, early: int) -> int:
    """The whole conservative check of every obstacle in one compiled pass (`conservative.check_obstacles_numpy`
    step by step, in the same order, so the same rows and the same bounds come out).

    Per obstacle o (sample times firsts[0, o]:firsts[0, o+1] of times, its sample table rows from params[o, 3];
    its intrinsic frames, rolled by the angle of cosine and sine params[o, :2], written into frames from
    params[o, 6] by its owner params[o, 5] (the first of the obstacles sharing that table: the advice's
    re-timings of one obstacle); growth rate params[o, 2]; timing model timing[params[o, 4]]; the blocks
    params[o, 9]:params[o, 10] of the sweep, which may hold two: the advice's plan and stop):
    (slab block, obstacle interval) pairs under the timing model, settled at block level when far (-> far)
    or inside the obstacle throughout (-> inside), else expanded to (slab, interval) rows (-> rows: start,
    end, separation; row_slab, row_capsule); then the robot's sphere per row, the narrow phase of the near
    rows, the contacts (-> hits: start, end, capsule, slab), the segments at risk (-> segments, in increasing
    order, marked in the scratch flags: column = segment + segment_offset), and summary[o] = (smallest
    separation, first contact time). ends[o] = end offsets in rows, far, inside, hits, segments.

    Returns 0, or 1 when a buffer is too small (needed = the sizes of rows, far, inside; nothing judged),
    2 when obstacle needed[0] alone needs needed[1] > max_rows close pairs, 3 when all obstacles together
    need needed[0] > max_rows rows. Scratch: geometry, frame_of, near, sep, refined, touched, heap, key, box,
    flags.

    early (the speed advice's runs, which need clear or not and when first): each block's rows are decided as
    they are made (robot sphere, then the contact rounds of the narrow phase, no separation refined), and an
    obstacle stops at the first block that starts after a contact found (blocks start in time order, so that
    contact is its first): its rows, contacts and segments are those of the blocks judged, its smallest
    separation -inf (not judged). An obstacle with no contact found so early is judged in full, as without.
    early == 2 (the advice) adds the shared spatial cut: a (block, interval) pair whose block sphere is beyond
    the horizon from a sphere holding the obstacle throughout its interval (or a chunk of PRUNE_CHUNK of them:
    `_interval_spheres`, made once per table), plus the most it grows meanwhile, is far without its own bound,
    which is at least as large: the same pairs go on to rows, only the far ones' recorded bounds (all beyond the
    horizon) are coarser, and a chunk's far intervals are one far pair; and an obstacle's rows are judged once,
    in the early pass (no separation refined after it): its smallest separation is that pass's bound.
    early == 3 (the advice stopping at the first clear scale) is early == 2 judging the runs (an obstacle's
    timing params[o, 4], consecutive) in order until one is clear: the runs after it are not judged (their
    obstacles empty: no rows, no contact, separation inf); the runs judged come out as early == 2 has them.
    """
    obstacles = params.shape[0]
    blocks = block_first.shape[0]
    n_rows, n_far, n_inside = 0, 0, 0
    decided = np.zeros(obstacles, dtype=np.uint8)  # early: judged only until its first contact
    prune = early >= 2
    sphere_at = np.zeros(obstacles, dtype=np.int64)  # prune: each owner's first interval sphere, first chunk
    chunk_at = np.zeros(obstacles, dtype=np.int64)
    n_spheres, n_chunks = 0, 0
    for o in range(obstacles):
        if prune and int(params[o, 5]) == o:
            count = firsts[0, o + 1] - firsts[0, o]
            sphere_at[o], chunk_at[o] = n_spheres, n_chunks
            n_spheres += count + 1
            n_chunks += (count + PRUNE_CHUNK) // PRUNE_CHUNK
    spheres, chunks = np.empty((n_spheres, 4)), np.empty((n_chunks, 4))
    chunk_gap = np.full((blocks, n_chunks), np.nan)  # block sphere to chunk sphere, less both radii: made when first
    # needed (NaN: not yet), most pairs never are
    run_clear = True  # early == 3: no contact found in the run judged so far (and every block of it decided)
    # phase A: rows, far and inside pairs of every obstacle
    for o in range(obstacles):
        if early == 3 and o > 0 and params[o, 4] != params[o - 1, 4]:  # the first obstacle of the next run
            if run_clear:  # the run before is clear: this one and every later one are not judged (empty)
                for rest in range(o, obstacles):
                    ends[rest, 0], ends[rest, 1], ends[rest, 2] = n_rows, n_far, n_inside
                break
            run_clear = True
        first, count = firsts[0, o], firsts[0, o + 1] - firsts[0, o]
        rate = params[o, 2]
        tfirst, ti, owner, frame0 = int(params[o, 3]), int(params[o, 4]), int(params[o, 5]), int(params[o, 6])
        frame_count = max(count - 1, 1)
        if owner == o:  # an obstacle's re-timings share its table, frames and spheres: made once, by the first
            _segment_frames_into(table, tfirst, count, params[o, 0], params[o, 1], frames, frame0)
            if prune:
                _interval_spheres(table, tfirst, count, spheres, sphere_at[o], chunks, chunk_at[o])
        base, chunk0 = sphere_at[owner], chunk_at[owner]
        close = 0  # slabs of the close block pairs: past max_rows the obstacle is refused (counted, not expanded)
        j_first = 0
        contact = np.inf  # early: the first contact found so far
        for blk in range(int(params[o, 9]), int(params[o, 10])):
            block_lo, block_hi, live = _occupancy_s(block_start[blk], block_end[blk], timing, ti)
            if not live:
                continue
            if early and block_lo > contact:  # every later block starts later still: the first contact is known
                decided[o] = 1
                break
            block_rows, block_inside = n_rows, n_inside
            j_first = _after(times, first, count, block_lo, j_first)  # blocks come in time order: a good guess
            j_last = max(_after(times, first, count, block_hi, j_first), j_first)
            if j_last > j_first and times[first + j_last - 1] == block_hi:
                j_last -= 1  # side="left" for the interval holding block_hi
            j_last = max(j_last, j_first)
            # prune: the growth the pair bounds below add over any part of this block's occupancy, at most
            grows = rate * (block_hi - min(block_lo, times[first])) + PRUNE_SLACK
            skip_to = j_first
            for j in range(j_first, j_last + 1):
                if j < skip_to:
                    continue
                edge_lo = -np.inf if j == 0 else times[first + j - 1]
                edge_hi = np.inf if j == count else times[first + j]
                if prune:  # far by the shared spatial cut: far by the pair's own bound (it is at most that)
                    q_last = min((j // PRUNE_CHUNK + 1) * PRUNE_CHUNK - 1, j_last)
                    q = chunk0 + j // PRUNE_CHUNK
                    if chunk_gap[blk, q] != chunk_gap[blk, q]:  # not made yet
                        chunk_gap[blk, q] = _sphere_gap(block_centre, block_radius, blk, chunks, q)
                    gap = chunk_gap[blk, q] - grows
                    if not gap > horizon:
                        q_last = j
                        gap = _sphere_gap(block_centre, block_radius, blk, spheres, base + j) - grows
                    if gap > horizon:  # the intervals j..q_last as one far pair, with the shared bound
                        edge_hi = np.inf if q_last == count else times[first + q_last]
                        if n_far < far.shape[0]:
                            far[n_far, 0], far[n_far, 1], far[n_far, 2] = max(block_lo, edge_lo), min(block_hi,
                                                                                                      edge_hi), gap
                        n_far += 1
                        skip_to = q_last + 1
                        continue
                t0, t1 = max(block_lo, edge_lo), min(block_hi, edge_hi)
                inner = _interval_bounds(times, table, first, count, rate, t0, t1, j, box, 0, tfirst)
                gx, gy = block_centre[blk, 0] - box[0, 0], block_centre[blk, 1] - box[0, 1]
                gz = block_centre[blk, 2] - box[0, 2]
                gap = np.sqrt(gx * gx + gy * gy + gz * gz)
                coarse = gap - block_radius[blk] - max(box[0, 3], max(box[0, 4], box[0, 5])) - box[0, 6]
                if not coarse <= horizon:
                    if n_far < far.shape[0]:
                        far[n_far, 0], far[n_far, 1], far[n_far, 2] = t0, t1, coarse
                    n_far += 1
                    continue
                if gap + block_radius[blk] <= inner:  # a block inside the obstacle throughout: contact
                    if n_inside < inside.shape[0]:
                        inside[n_inside, 0], inside[n_inside, 1] = t0, t1
                        inside[n_inside, 2], inside[n_inside, 3] = blk, coarse
                    n_inside += 1
                    continue
                close += block_count[blk]
                if close > max_rows:
                    continue
                same = -1  # the row before, when it has the same times (the stop's held slabs of one piece)
                for kk in range(block_first[blk], block_first[blk] + block_count[blk]):
                    slab_lo, slab_hi, slab_live = _occupancy_s(slab_start[kk], slab_end[kk], timing, ti)
                    r0, r1 = max(slab_lo, edge_lo), min(slab_hi, edge_hi)
                    if not (slab_live and r0 <= r1):
                        same = -1
                        continue
                    if n_rows < rows.shape[0]:
                        rows[n_rows, 0], rows[n_rows, 1] = r0, r1
                        row_slab[n_rows], row_source[n_rows] = kk, source[kk]
                        frame_of[n_rows] = frame0 + min(max(j - 1, 0), frame_count - 1)
                        if same >= 0 and rows[same, 0] == r0 and rows[same, 1] == r1:  # the same bounds: copied
                            for c in range(7):
                                geometry[n_rows, c] = geometry[same, c]
                        else:
                            _interval_bounds(times, table, first, count, rate, r0, r1, j, geometry, n_rows, tfirst)
                        same = n_rows
                    n_rows += 1
            if early and n_rows <= rows.shape[0] and n_inside <= inside.shape[0] and close <= max_rows:
                if n_rows == block_rows and n_inside == block_inside:
                    continue  # nothing to decide (_decide_block would find no contact): not called, its ~30 array
                    # arguments' reference counting was a third of a far run's time
                contact = min(contact, _decide_block(block_rows, n_rows, block_inside, n_inside, row_slab, row_source,
                                                     robot_centre, robot_radius, geometry, frame_of, frames, a, b,
                                                     radius, capsule_table, iterations, band, near, sep, refined,
                                                     touched, heap, key, rows, row_capsule, inside))
                if n_inside > block_inside:  # a contact: phase B's test of every row and inside pair, here
                    run_clear = False
                for r in range(block_rows, n_rows):
                    if rows[r, 2] <= 0.0:
                        run_clear = False
            elif early:  # not decided (a buffer too small: judged again; too many pairs: refused)
                run_clear = False
        if close > max_rows:
            needed[0], needed[1] = o, close
            return 2
        ends[o, 0], ends[o, 1], ends[o, 2] = n_rows, n_far, n_inside
    if n_rows > max_rows:
        needed[0] = n_rows
        return 3
    if n_rows > rows.shape[0] or n_far > far.shape[0] or n_inside > inside.shape[0]:
        needed[0], needed[1], needed[2] = n_rows, n_far, n_inside
        return 1
    # phase B: per obstacle, the robot's sphere per row, the narrow phase where it can matter, the verdict
    n_hits, n_segments = 0, 0
    for o in range(obstacles):
        flags[:] = 0
        row_lo = 0 if o == 0 else ends[o - 1, 0]
        far_lo = 0 if o == 0 else ends[o - 1, 1]
        inside_lo = 0 if o == 0 else ends[o - 1, 2]
        count = 0
        # decided, or the advice (prune): its rows were, block by block
        for r in range(row_lo, ends[o, 0] if not (decided[o] or prune) else row_lo):
            kk = row_slab[r]
            dx, dy = robot_centre[kk, 0] - geometry[r, 0], robot_centre[kk, 1] - geometry[r, 1]
            dz = robot_centre[kk, 2] - geometry[r, 2]
            cut = (np.sqrt(dx * dx + dy * dy + dz * dz) - robot_radius[kk]
                   - max(geometry[r, 3], max(geometry[r, 4], geometry[r, 5])) - geometry[r, 6])
            rows[r, 2], row_capsule[r] = cut, 0
            if cut <= horizon:
                near[count] = r
                count += 1
        if count:
            _narrow_group(near, count, row_source, geometry, frame_of, frames, a, b, radius, capsule_table,
                          horizon, iterations, band, sep, refined, touched, heap, key, rows, row_capsule)
        smallest, first_hit = np.inf, np.inf
        for r in range(row_lo, ends[o, 0]):
            smallest = min(smallest, rows[r, 2])
            if rows[r, 2] <= 0.0:
                hits[n_hits, 0], hits[n_hits, 1], hits[n_hits, 2], hits[n_hits, 3] = (
                    rows[r, 0], rows[r, 1], row_capsule[r], row_slab[r])
                n_hits += 1
                first_hit = min(first_hit, rows[r, 0])
                flags[slab_segment[row_slab[r]] + segment_offset] = 1
        for g in range(far_lo, ends[o, 1]):
            smallest = min(smallest, far[g, 2])
        for g in range(inside_lo, ends[o, 2]):
            smallest = min(smallest, inside[g, 3])
            blk = int(inside[g, 2])
            slab0 = block_first[blk]
            hits[n_hits, 0], hits[n_hits, 1], hits[n_hits, 2], hits[n_hits, 3] = inside[g, 0], inside[g, 1], 0, slab0
            n_hits += 1
            first_hit = min(first_hit, inside[g, 0])
            # a contained block flags every segment from the smallest to the largest of its (consecutive)
            # slabs' (build_sweep numbers them in time order: its first slab's to its last's)
            lowest, highest = slab_segment[slab0], slab_segment[slab0]
            for kk in range(slab0 + 1, slab0 + block_count[blk]):
                lowest, highest = min(lowest, slab_segment[kk]), max(highest, slab_segment[kk])
            for s in range(lowest, highest + 1):
                flags[s + segment_offset] = 1
        if n_hits > (0 if o == 0 else ends[o - 1, 3]):
            for s in range(flags.shape[0]):
                if flags[s]:
                    segments[n_segments] = s - segment_offset
                    n_segments += 1
        summary[o, 0], summary[o, 1] = -np.inf if decided[o] else smallest, first_hit
        ends[o, 3], ends[o, 4] = n_hits, n_segments
    return 0


@jit
def _with_held(header: np.ndarray, tail: int, slab_start: np.ndarray, slab_end: np.ndarray, robot_centre: np.ndarray,
               robot_radius: np.ndarray, slab_segment: np.ndarray, block_first: np.ndarray, block_count: np.ndarray,
               block_centre: np.ndarray, block_radius: np.ndarray, block_start: np.ndarray,
               block_end: np.ndarray) -> tuple:
    """The sweep's per-slab and per-block arrays with the stop's held slabs appended, from the header's tail
    (`kernels.held_tail`: count, first, pieces P, block size, the P + 1 pieces' edges): held slab p * count + q
    is the sweep's slab first + q over piece p (its robot sphere and segment; its capsules read in place: per
    slab its source), in blocks of `block size` consecutive held slabs with the spheres
    `conservative.block_spheres` makes (the same arithmetic in the same order: the same bounds, to the bit)."""
    slabs, blocks = slab_start.shape[0], block_first.shape[0]
    count, first, pieces, size = int(header[tail]), int(header[tail + 1]), int(header[tail + 2]), int(header[tail + 3])
    held = count * pieces
    held_blocks = (held + size - 1) // size
    total, all_blocks = slabs + held, blocks + held_blocks
    start, end, centre, rad = np.empty(total), np.empty(total), np.empty((total, 3)), np.empty(total)
    segment, source = np.empty(total, dtype=np.int64), np.empty(total, dtype=np.int64)
    for k in range(slabs):
        start[k], end[k], rad[k], segment[k], source[k] = (slab_start[k], slab_end[k], robot_radius[k],
                                                           slab_segment[k], k)
        for c in range(3):
            centre[k, c] = robot_centre[k, c]
    for p in range(pieces):
        for q in range(count):
            k, s = slabs + p * count + q, first + q
            start[k], end[k], rad[k], segment[k], source[k] = (header[tail + 4 + p], header[tail + 5 + p],
                                                               robot_radius[s], slab_segment[s], s)
            for c in range(3):
                centre[k, c] = robot_centre[s, c]
    b_first, b_count = np.empty(all_blocks, dtype=np.int64), np.empty(all_blocks, dtype=np.int64)
    b_centre, b_radius = np.empty((all_blocks, 3)), np.empty(all_blocks)
    b_start, b_end = np.empty(all_blocks), np.empty(all_blocks)
    for g in range(blocks):
        b_first[g], b_count[g], b_radius[g], b_start[g], b_end[g] = (block_first[g], block_count[g], block_radius[g],
                                                                     block_start[g], block_end[g])
        for c in range(3):
            b_centre[g, c] = block_centre[g, c]
    for h in range(held_blocks):  # block_spheres: the box of the slab spheres, its middle, the farthest reach
        g, k0 = blocks + h, slabs + h * size
        k1 = min(k0 + size, total)
        b_first[g], b_count[g] = k0, k1 - k0
        for c in range(3):
            low, high = centre[k0, c] - rad[k0], centre[k0, c] + rad[k0]
            for k in range(k0 + 1, k1):
                low, high = min(low, centre[k, c] - rad[k]), max(high, centre[k, c] + rad[k])
            b_centre[g, c] = 0.5 * (low + high)
        reach = -np.inf
        for k in range(k0, k1):
            dx, dy, dz = centre[k, 0] - b_centre[g, 0], centre[k, 1] - b_centre[g, 1], centre[k, 2] - b_centre[g, 2]
            reach = max(reach, np.sqrt(dx * dx + dy * dy + dz * dz) + rad[k])
        b_radius[g], b_start[g], b_end[g] = reach, start[k0], end[k1 - 1]
    return start, end, centre, rad, segment, source, b_first, b_count, b_centre, b_radius, b_start, b_end


def _check_signature(numba: ModuleType) -> Any:
    """The one signature compiled: C-contiguous arrays (the sweep packed once per plan, the carved views
    contiguous too), which lets LLVM vectorise the broad phase over the capsule table; inputs read-only (a
    writable array converts to read-only, not the other way round); scratch and outputs writable."""
    t = numba.types

    def array(dtype, ndim: int, readonly: bool = True):
        return t.Array(dtype, ndim, "C", readonly=readonly)

    def out(dtype, ndim: int):
        return array(dtype, ndim, False)

    f8, i8, u8 = t.float64, t.int64, t.uint8
    return i8(array(f8, 1), array(i8, 1),  # the sweep
              array(f8, 1), array(f8, 1), array(f8, 2), out(f8, 3),  # the timing and the obstacles
              f8, i8, f8, i8, i8, i8, array(i8, 1),
              out(f8, 1), out(i8, 1), out(u8, 1), out(f8, 1), out(i8, 1))  # scratch, outputs


@entry(_check_signature)
def _check_kernel(sweep_f8: np.ndarray, sweep_i8: np.ndarray, header: np.ndarray, times: np.ndarray,
                  table: np.ndarray, frames: np.ndarray, horizon: float, iterations: int, band: float,
                  max_rows: int, segment_offset: int, early: int, capacity: np.ndarray,
                  scratch_f8: np.ndarray, scratch_i8: np.ndarray, scratch_u8: np.ndarray, out_f8: np.ndarray,
                  out_i8: np.ndarray) -> int:
    """`_check_rows` with its 47 arrays packed into 12: dispatching a call costs about 0.2 microseconds per
    array argument (on a slow machine), and making a small array from Python a microsecond or more.

    sweep_f8, sweep_i8: the sweep packed once per plan (`_sweep_inputs`; sweep_i8 starts with the slab,
    capsule, block and segment counts); header: the number T of runs and O of obstacles, per run (RUN_TERMS)
    its timing terms (8, `Timing.occupancy_terms`), the scale and anchor of its clock (scale 0: times as they
    are) and its first and end block, then per obstacle its roll's cosine and sine, growth rate and number of
    samples, all as floats (the counts are small integers, exact in a float). Kernel obstacle r * O + i is
    run r's obstacle i: its HEADER_PARAMS are made here (a few floats per run and obstacle from Python, not
    eleven: building them there cost more than a fifth of an advice), its table row and frames those of
    obstacle i (made by run 0's copy, its owner), its growth rate divided by the run's scale (the
    arithmetic of `advice.retimed`); capacity: rows, far, inside that the scratch and outputs hold; the scratch
    (scratch_f8: geometry, sep, key, box; scratch_i8: frame_of, near, heap; scratch_u8: refined, touched,
    flags) and the outputs (out_f8: rows, far, inside, hits, summary; out_i8: row_slab, row_capsule, ends,
    needed, segments) are carved here, in the order `_Workspace` and `Checked` use."""
    slabs, caps, blocks, n_segments = sweep_i8[0], sweep_i8[1], sweep_i8[2], sweep_i8[3]
    timings, per_run = int(header[0]), int(header[1])
    obstacles = timings * per_run
    timing = np.empty((timings, 8))
    firsts = np.empty((1, obstacles + 1), dtype=np.int64)
    params = np.empty((obstacles, HEADER_PARAMS))
    own = 2 + RUN_TERMS * timings  # the obstacles' own terms: cosine, sine, growth rate, samples
    total = 0
    for i in range(per_run):
        total += int(header[own + 4 * i + 3])
    for r in range(timings):
        at = 2 + RUN_TERMS * r
        for k in range(8):
            timing[r, k] = header[at + k]
        scale, anchor, block_lo, block_hi = header[at + 8], header[at + 9], header[at + 10], header[at + 11]
        sample_first, frame_first = 0, 0
        for i in range(per_run):
            o = r * per_run + i
            cos, sin, rate, samples = header[own + 4 * i], header[own + 4 * i + 1], header[own + 4 * i + 2], int(
                header[own + 4 * i + 3])
            firsts[0, o] = r * total + sample_first
            params[o, 0], params[o, 1], params[o, 2] = cos, sin, rate if scale == 0.0 else rate / scale
            params[o, 3], params[o, 4], params[o, 5], params[o, 6] = sample_first, r, i, frame_first
            params[o, 7], params[o, 8], params[o, 9], params[o, 10] = scale, anchor, block_lo, block_hi
            sample_first += samples
            frame_first += max(samples - 1, 1)
    firsts[0, obstacles] = timings * total
    # each obstacle's sample times on its clock u = anchor + scale (t - anchor) (scale 0: as they are), the
    # arithmetic of `advice.retimed`, from the table rows' times
    vtimes = np.empty(firsts[0, obstacles])
    for o in range(obstacles):
        tfirst, scale, anchor = int(params[o, 3]), params[o, 7], params[o, 8]
        for i in range(firsts[0, o + 1] - firsts[0, o]):
            t = times[tfirst + i]
            vtimes[firsts[0, o] + i] = t if scale == 0.0 else anchor + scale * (t - anchor)
    n_rows, n_far, n_inside = capacity[0], capacity[1], capacity[2]
    at = 0
    slab_start = sweep_f8[at:at + slabs]
    at += slabs
    slab_end = sweep_f8[at:at + slabs]
    at += slabs
    robot_centre = sweep_f8[at:at + 3 * slabs].reshape((slabs, 3))
    at += 3 * slabs
    robot_radius = sweep_f8[at:at + slabs]
    at += slabs
    block_centre = sweep_f8[at:at + 3 * blocks].reshape((blocks, 3))
    at += 3 * blocks
    block_radius = sweep_f8[at:at + blocks]
    at += blocks
    block_start = sweep_f8[at:at + blocks]
    at += blocks
    block_end = sweep_f8[at:at + blocks]
    at += blocks
    a = sweep_f8[at:at + 3 * slabs * caps].reshape((slabs, caps, 3))
    at += 3 * slabs * caps
    b = sweep_f8[at:at + 3 * slabs * caps].reshape((slabs, caps, 3))
    at += 3 * slabs * caps
    radius = sweep_f8[at:at + slabs * caps].reshape((slabs, caps))
    at += slabs * caps
    capsule_table = sweep_f8[at:at + 8 * slabs * caps].reshape((slabs, 8, caps))
    slab_segment = sweep_i8[4:4 + slabs]
    block_first = sweep_i8[4 + slabs:4 + slabs + blocks]
    block_count = sweep_i8[4 + slabs + blocks:4 + slabs + 2 * blocks]
    tail = 2 + RUN_TERMS * timings + 4 * per_run
    held = int(header[tail]) if header.shape[0] > tail else 0
    if held:  # the stop's held slabs, after the sweep's: their capsules read in place (source: the sweep's slab)
        (slab_start, slab_end, robot_centre, robot_radius, slab_segment, source, block_first, block_count,
         block_centre, block_radius, block_start, block_end) = _with_held(
            header, tail, slab_start, slab_end, robot_centre, robot_radius, slab_segment, block_first, block_count,
            block_centre, block_radius, block_start, block_end)
    else:
        source = np.arange(slabs)
    geometry = scratch_f8[:7 * n_rows].reshape((n_rows, 7))
    sep = scratch_f8[7 * n_rows:(7 + caps) * n_rows].reshape((n_rows, caps))
    key = scratch_f8[(7 + caps) * n_rows:(8 + caps) * n_rows]
    box = scratch_f8[(8 + caps) * n_rows:(8 + caps) * n_rows + 7].reshape((1, 7))
    frame_of, near, heap = scratch_i8[:n_rows], scratch_i8[n_rows:2 * n_rows], scratch_i8[2 * n_rows:3 * n_rows]
    row_source = scratch_i8[3 * n_rows:4 * n_rows]
    refined = scratch_u8[:caps * n_rows].reshape((n_rows, caps))
    touched = scratch_u8[caps * n_rows:(caps + 1) * n_rows]
    flags = scratch_u8[(caps + 1) * n_rows:(caps + 1) * n_rows + n_segments]
    rows = out_f8[:3 * n_rows].reshape((n_rows, 3))
    at = 3 * n_rows
    far = out_f8[at:at + 3 * n_far].reshape((n_far, 3))
    at += 3 * n_far
    inside = out_f8[at:at + 4 * n_inside].reshape((n_inside, 4))
    at += 4 * n_inside
    hits = out_f8[at:at + 4 * (n_rows + n_inside)].reshape((n_rows + n_inside, 4))
    at += 4 * (n_rows + n_inside)
    summary = out_f8[at:at + 2 * obstacles].reshape((obstacles, 2))
    row_slab, row_capsule = out_i8[:n_rows], out_i8[n_rows:2 * n_rows]
    at = 2 * n_rows
    ends = out_i8[at:at + 5 * obstacles].reshape((obstacles, 5))
    at += 5 * obstacles
    needed = out_i8[at:at + 3]
    segments = out_i8[at + 3:at + 3 + obstacles * n_segments]
    return _check_rows(slab_start, slab_end, slab_segment, robot_centre, robot_radius, block_first, block_count,
                       block_centre, block_radius, block_start, block_end, a, b, radius, capsule_table, timing, firsts,
                       vtimes, table, params, frames, horizon, iterations, band, max_rows, segment_offset, rows,
                       row_slab, row_capsule, source, row_source, geometry, frame_of, near, sep, refined, touched, heap,
                       key, box, far, inside, hits, flags, segments, ends, summary, needed, early)
