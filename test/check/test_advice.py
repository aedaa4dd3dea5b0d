"""Speed advice against the exact reference's per-scale labels (test/scenarios/advice/advice.json: a person
or a hand crossing the arm's path; labels computed by bench/reference.py's semantics, not by this code)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from paci_watchdog.check import advice
from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.obstacles import make_obstacle
from paci_watchdog.core.settings import SessionConfig, WatchdogSettings
from paci_watchdog.core.timing import Timing
from paci_watchdog.tools.scenario import load_scenario

FOLDER = Path(__file__).resolve().parents[1] / "scenarios" / "advice"
LABELS = json.loads((FOLDER / "advice.json").read_text())
LADDER = tuple(LABELS["ladder"])
NAMES = sorted(LABELS["scenarios"])
# 12 generated crossings (bench.generate --advice --count 12 --seed 31; labels by bench/reference.label_scales)
GENERATED = FOLDER.parent / "advice_generated"
GENERATED_LABELS = json.loads((GENERATED / "advice.json").read_text())
GENERATED_NAMES = sorted(GENERATED_LABELS["scenarios"])
ALL_NAMES = NAMES + GENERATED_NAMES  # the labelled-corpus tests run over both folders
WHERE = {**dict.fromkeys(NAMES, (FOLDER, LABELS)), **dict.fromkeys(GENERATED_NAMES, (GENERATED, GENERATED_LABELS))}


def _label(name: str, scale: float) -> dict:
    return WHERE[name][1]["scenarios"][name]["per_scale"][repr(float(scale))]


@pytest.fixture(scope="module")
def judged() -> dict[str, tuple]:
    """Every labelled scenario's advice over the labelled ladder (one sweep per plan), both folders."""
    out = {}
    for name in ALL_NAMES:
        scenario = load_scenario(str(WHERE[name][0] / f"{name}.yaml"))
        dog = Watchdog(scenario.robot)
        dog.set_plan(scenario.plan)
        out[name] = (scenario, dog, advice.advise(dog, scenario.obstacles, LADDER))
    return out


def test_the_corpus_is_the_shared_one_and_covers_every_kind_of_answer():
    assert len(NAMES) == 24 and LADDER == (1.0, 0.75, 0.5, 0.25, 0.0)
    answers = {LABELS["scenarios"][n]["safe_speed_scale"] for n in NAMES}
    assert {1.0, 0.0, -1.0} <= answers and answers & {0.75, 0.5, 0.25}
    assert len(GENERATED_NAMES) == 12 and tuple(GENERATED_LABELS["ladder"]) == LADDER
    assert not set(NAMES) & set(GENERATED_NAMES)


@pytest.mark.parametrize("name", ALL_NAMES)
def test_no_scale_labelled_colliding_is_ever_judged_clear(judged, name):
    """Per scale, not only the advised one: a run the reference finds in contact is never "clear", and its
    separation bound never exceeds the true distance."""
    _, _, found = judged[name]
    for v in found.scales:
        label = _label(name, v.scale)
        if not label["clear"]:
            assert v.clear is False and v.first_collision_time is not None, (v.scale, label)
        assert v.min_separation <= label["min_distance"] + 1e-9, (v.scale, v.min_separation, label)


@pytest.mark.parametrize("names", [NAMES, GENERATED_NAMES], ids=["shared", "generated"])
def test_the_advice_is_never_unsafe_and_mostly_the_labelled_one(judged, names):
    labels = WHERE[names[0]][1]["scenarios"]
    advised = {n: judged[n][2].safe_speed_scale for n in names}
    unsafe = [n for n, s in advised.items() if s >= 0 and not _label(n, s)["clear"]]
    assert not unsafe
    equal = sum(advised[n] == labels[n]["safe_speed_scale"] for n in names)
    assert equal >= 0.9 * len(names), equal
    slower = [n for n in names if 0 < labels[n]["safe_speed_scale"] < 1]
    assert sum(advised[n] > 0 for n in slower) >= 2 / 3 * len(slower)


def test_minus_one_when_nothing_is_clear_not_even_stopping(judged):
    name = "a712_0005_panda_advice"  # every scale in contact by the labels
    assert LABELS["scenarios"][name]["safe_speed_scale"] == -1.0
    found = judged[name][2]
    assert found.safe_speed_scale == advice.NO_SAFE_SCALE
    assert all(v.clear is False for v in found.scales)
    assert "not even stopping" in found.reason


def test_stopping_is_advised_when_only_the_stop_is_clear(judged):
    name = "a712_0011_panda_advice"  # the stop clear by 0.26 m, every moving scale in contact
    assert LABELS["scenarios"][name]["safe_speed_scale"] == 0.0
    assert judged[name][2].safe_speed_scale == 0.0


def test_the_stop_holds_the_start_pose_over_the_window(judged):
    """s = 0: the robot stands at its start pose from w0 to w1; a standing obstacle on its final pose (which
    every moving run reaches) leaves the stop clear, one on its start pose leaves nothing clear."""
    scenario, dog, _ = judged["a712_0003_panda_advice"]
    w0, w1 = scenario.plan.window
    assert advice.stop_range(Timing.whole_window((w0, w1)), (w0, w1)) == (w0, w0)
    assert advice.stop_horizon(Timing.whole_window((w0, w1)), (w0, w1)) == (w0, w1)
    sweep = dog.sweep
    end_pose = 0.5 * (sweep.a[-1] + sweep.b[-1]).mean(axis=0)  # among the robot's last capsules
    start_pose = 0.5 * (sweep.a[0] + sweep.b[0]).mean(axis=0)
    far = np.linalg.norm(end_pose - start_pose)
    assert far > 0.3  # the plan moves the arm well away from where it starts
    size = 0.2 * far
    at_end = make_obstacle("at_end", size, size, size, [w0], [end_pose])
    found = advice.advise(dog, [at_end], LADDER)
    assert [v.clear for v in found.scales] == [False, False, False, False, True]
    assert found.safe_speed_scale == 0.0
    at_start = make_obstacle("at_start", size, size, size, [w0], [start_pose])
    found = advice.advise(dog, [at_start], LADDER)
    assert found.safe_speed_scale == advice.NO_SAFE_SCALE and found.scales[-1].first_collision_time == w0


def test_a_retimed_obstacle_at_virtual_time_is_the_real_one_at_wall_time():
    """The re-timing identity the advice rests on, against the obstacle's own semantics."""
    o = make_obstacle("p", 0.3, 0.4, 0.2, [0.5, 1.0, 2.5], [[0, 0, 0], [1, 0, 0], [1, 2, 0]], growth_rate=0.1,
                      extents=[[0.2, 0.3, 0.4], [0.3, 0.3, 0.4], [0.1, 0.5, 0.4]])
    c, s = 0.2, 0.25
    moved = advice.retimed(o, c, s)
    t = np.linspace(-1.0, 12.0, 301)
    u = c + s * (t - c)
    for a, b in zip(o.centre_and_extents(t), moved.centre_and_extents(u), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_allclose(o.growth(t), moved.growth(u), atol=1e-12)
    np.testing.assert_allclose(o.frames, moved.frames)


def test_measured_timing_and_a_change_time_only_widen_what_can_collide(judged):
    """With tolerances and a time to change speed every run is judged over more (never a clear it would
    not be nominally), and the advice is never faster than the nominal one."""
    for name in NAMES[:8]:
        scenario, dog, nominal = judged[name]
        w0 = scenario.plan.window[0]
        measured = Timing(w0, w0, w0, 0.8, 0.05, w0)
        wide = advice.advise(dog, scenario.obstacles, LADDER, measured, speed_change_time=0.2)
        for a, b in zip(nominal.scales, wide.scales, strict=True):
            assert b.min_separation <= a.min_separation + 1e-9, (name, a.scale)
            assert not (b.clear and not a.clear), (name, a.scale)
            if a.first_collision_time is not None:
                assert b.first_collision_time <= a.first_collision_time + 1e-9
        assert wide.safe_speed_scale <= nominal.safe_speed_scale or wide.safe_speed_scale == 0.0


def test_the_virtual_timing_of_a_nominal_check_is_the_plan_itself():
    nominal = Timing.whole_window((0.5, 3.0))
    for s in (1.0, 0.5, 0.1):
        assert advice.virtual_timing(nominal, s, 0.5) == Timing(0.5, 0.5, 0.5)
    # a change time: up to (1 - s) T ahead, s * min_speed_scale * T behind
    measured = Timing(1.0, 1.2, 1.3, 0.5, 0.1, 0.9)
    v = advice.virtual_timing(measured, 0.5, 0.0, speed_change_time=0.4)
    expected = (0.9 + 0.5 * 0.1, 1.2 - 0.5 * 0.5 * 0.4, 1.3 + 0.5 * 0.4, 0.5, 0.1, 0.9)
    assert (v.now, v.progress_lo, v.progress_hi, v.min_speed_scale, v.tolerance, v.measured_at) == pytest.approx(
        expected)


def test_stopping_at_the_first_clear_scale_leaves_the_slower_ones_unjudged(judged):
    scenario, dog, full = judged["a712_0018_ur5_advice"]  # 1.0 collides, 0.75 is clear
    quick = advice.advise(dog, scenario.obstacles, LADDER, complete=False)
    assert quick.safe_speed_scale == full.safe_speed_scale == 0.75
    assert [v.clear for v in quick.scales] == [False, True, None, None, None]
    assert quick.scales[1].min_separation == pytest.approx(full.scales[1].min_separation)


def test_stopping_at_the_first_clear_scale_judges_those_scales_as_the_whole_ladder_does(judged):
    """complete=False (one pass judged in order until a scale is clear, the stop only when every moving scale
    collides) against the whole ladder in one pass: the same verdict for every scale it judges, nothing after the
    first clear one; and every run's reductions, made from the kernel's flat outputs, are those of its obstacles'
    verdicts (`ScaleVerdict.detail`, made when asked for)."""
    from paci_watchdog.check import conservative

    stopped_early = 0
    for name in ALL_NAMES:
        scenario, dog, full = judged[name]
        quick = advice.advise(dog, scenario.obstacles, LADDER, complete=False)
        assert quick.safe_speed_scale == full.safe_speed_scale, name
        first_clear = next((i for i, v in enumerate(full.scales) if v.clear), len(LADDER))
        stopped_early += first_clear < len(LADDER) - 1
        for i, (a, b) in enumerate(zip(full.scales, quick.scales, strict=True)):
            if i > first_clear:
                assert b.clear is None and b.first_collision_time is None and b.detail == (), (name, a.scale)
                continue
            assert (a.clear, a.first_collision_time, a.min_separation, a.at_risk_segments, a.judged_until) == (
                b.clear, b.first_collision_time, b.min_separation, b.at_risk_segments, b.judged_until), (name, a.scale)
        for v in full.scales:
            run = conservative.RunFound.of(v.detail)
            c, s = v.clock
            first = None if run.first_collision_time is None else c + (run.first_collision_time - c) / s
            assert (run.collision, first, run.min_separation, run.at_risk_segments) == (
                not v.clear, v.first_collision_time, v.min_separation, v.at_risk_segments), (name, v.scale)
    assert stopped_early > 5


def test_without_obstacles_every_scale_is_clear_over_its_own_horizon(judged):
    scenario, dog, _ = judged["a712_0018_ur5_advice"]
    w0, w1 = scenario.plan.window
    found = advice.advise(dog, [], LADDER)
    assert [v.clear for v in found.scales] == [True] * len(LADDER) and found.safe_speed_scale == 1.0
    assert [v.judged_until for v in found.scales] == pytest.approx([w0 + (w1 - w0) / s for s in LADDER[:-1]] + [w1])
    assert all(v.min_separation == np.inf and v.detail == () for v in found.scales)
    quick = advice.advise(dog, [], LADDER, complete=False)
    assert [v.clear for v in quick.scales] == [True] + [None] * (len(LADDER) - 1)
    assert advice.advise(dog, [], (0.0,)).scales[0].judged_until == w1


@pytest.mark.parametrize("ladder", [(), (0.5, 1.0), (1.0, 1.0, 0.0), (1.5, 0.5), (1.0, -0.5)])
def test_a_ladder_that_cannot_be_read_is_refused(judged, ladder):
    scenario, dog, _ = judged["a712_0018_ur5_advice"]
    with pytest.raises(InputError, match="speed_scale_ladder"):
        advice.advise(dog, scenario.obstacles, ladder)
    with pytest.raises(InputError, match="speed_scale_ladder"):
        SessionConfig(speed_scale_ladder=ladder)


def test_the_paper_method_gives_no_advice(judged):
    scenario = judged["a712_0018_ur5_advice"][0]
    dog = Watchdog(scenario.robot, WatchdogSettings(method="paper"))
    dog.set_plan(scenario.plan)
    with pytest.raises(InputError, match="conservative"):
        advice.advise(dog, scenario.obstacles, LADDER)


def test_check_json_carries_the_advice(capsys):
    from paci_watchdog.tools import cli

    name = "a712_0018_ur5_advice"
    assert cli.main(["check", str(FOLDER / f"{name}.yaml"), "--json"]) == cli.EXIT_COLLISION
    line = json.loads(capsys.readouterr().out)
    assert line["safe_speed_scale"] == 0.75
    assert [v["scale"] for v in line["speed_scales"]] == list(LADDER)
    assert [v["clear"] for v in line["speed_scales"]][:2] == [False, True]
    assert cli.main(["check", str(FOLDER / f"{name}.yaml"), "--speed-scale-ladder", "0.5", "1"]) == cli.EXIT_BAD_INPUT


def test_the_stop_holds_each_slab_over_pieces_that_tile_its_horizon(judged):
    """The stationary sweep: every held slab over consecutive pieces that cover the stop's horizon exactly (no
    instant left out), none longer than max_slab_duration unless the cap forces longer ones, on one grid so
    that a longer horizon's pieces contain a shorter one's."""
    scenario, dog, _ = judged["a712_0001_panda_advice"]
    sweep, (w0, w1) = dog.sweep, scenario.plan.window
    step = sweep.settings.max_slab_duration
    for tau, wall in (((w0, w0), (w0, w1)), ((w0, w0 + 0.3), (w0 - 0.013, w1 + 0.4))):
        held = advice.stationary_sweep(sweep, tau, wall)
        count = int(np.sum(held.slab_start == wall[0]))  # held slabs, each over the first piece first
        assert count == int(np.sum(sweep.slab_end >= tau[0]) - np.sum(sweep.slab_start > tau[1]))
        pieces = np.column_stack([held.slab_start, held.slab_end])
        assert np.all(np.diff(held.slab_start) >= 0)  # slabs (so blocks) start in time order: the early check
        assert len(pieces) % count == 0 and len(pieces) <= advice.MAX_HELD_SLABS + 2 * count
        per_slab = [pieces[i::count] for i in range(count)]
        for i, own in enumerate(per_slab):
            np.testing.assert_array_equal(held.a[i::count], np.broadcast_to(held.a[i], held.a[i::count].shape))
            assert own[0, 0] == wall[0] and own[-1, 1] == wall[1]
            np.testing.assert_array_equal(own[1:, 0], own[:-1, 1])  # contiguous: the union is the wall
        longest = float(np.max(pieces[:, 1] - pieces[:, 0]))
        if len(per_slab) * (wall[1] - wall[0]) / step < advice.MAX_HELD_SLABS / 2:
            assert longest <= step * (1 + 1e-9)
    short = advice.held_edges(1, (0.05, 1.0), 0.0, step)
    long = advice.held_edges(1, (0.0, 1.3), 0.0, 4 * step)
    inner = long[(long > 0.05) & (long < 1.0)]
    assert len(inner) and set(np.round(inner, 9)) <= set(np.round(short, 9))  # each long piece a union of short ones
    assert len(advice.held_edges(50, (0.0, 100.0), 0.0, step)) - 1 <= advice.MAX_HELD_SLABS // 50 + 2
    assert list(advice.held_edges(3, (1.0, float("inf")), 0.0, step)) == [1.0, float("inf")]


@pytest.mark.parametrize("timing", [Timing(0.0, 0.0, 0.0), Timing(1.0, 1.2, 1.3, 0.5, 0.1, 0.9),
                                    Timing(0.3, -0.2, 0.1, 0.25, 0.05, 0.2), Timing(2.0, 2.5, 2.6, 1.0, 0.0, None)])
def test_the_end_of_a_run_is_the_timing_models_last_occupancy(judged, timing):
    sweep = judged["a712_0018_ur5_advice"][1].sweep
    _, hi, _ = timing.occupancy(sweep.slab_end[-1:], sweep.slab_end[-1:], sweep.window_start)
    end = advice._run_end(timing.occupancy_terms(sweep.window_start), float(sweep.slab_end[-1]))
    assert end == pytest.approx(float(hi[0]), abs=1e-12)


def test_the_early_check_finds_the_same_contacts_and_first_times_as_a_full_numpy_check(judged):
    """The early check (judged until the first contact) against the numpy original judging everything: the same
    clear or not and the same first contact per obstacle, at every scale of every labelled scenario; a run judged
    in full also the same separation."""
    from paci_watchdog.check import conservative, kernels

    if not kernels.ready():
        pytest.skip("compiled kernel unavailable")
    early_stops = 0
    for name in NAMES:
        scenario, dog, _ = judged[name]
        c = scenario.plan.window[0]
        timing = Timing.whole_window(scenario.plan.window)
        for s in (1.0, 0.5, 0.25):
            batch = [advice.retimed(o, c, s) for o in scenario.obstacles]
            fast = conservative.check_obstacles(dog.sweep, batch, timing, early=True)
            full = conservative.check_obstacles_numpy(dog.sweep, batch, timing)
            for f, g in zip(fast, full, strict=True):
                assert f.collision == g.collision and f.first_collision_time == pytest.approx(g.first_collision_time)
                if f.min_separation == -np.inf:
                    early_stops += 1
                    assert g.collision
                else:
                    assert f.min_separation == pytest.approx(g.min_separation, abs=1e-9)
    assert early_stops > 10  # the corpus has runs that stop early


def test_a_check_that_is_clear_means_the_run_at_scale_one_is_clear(judged):
    """The session advises the ladder's top (1) without running the ladder when its own check is clear
    (session.advice.clear_as_planned): the check covers every rate in [min_speed_scale, 1] from the measured
    progress, and advising the top means no change of speed, so no speed_change_time applies (advise's change
    time lets a robot hold any slower rate, even 0, which the check's own assumption excludes). Held here
    against advise() itself, over measured timings at several points of each plan and obstacles shifted in time
    (clear and colliding)."""
    import dataclasses

    clear_checks = 0
    for name in NAMES:
        scenario, dog, _ = judged[name]
        w0, w1 = scenario.plan.window
        for fraction in (0.0, 0.3, 0.6):
            m = w0 + fraction * (w1 - w0)
            timing = Timing(m, m - 0.02, m + 0.02, 0.5, 0.1, m)
            for shift in (-1.0, 0.0, 1.0, 2.5):
                obstacles = [dataclasses.replace(o, times=o.times + shift) for o in scenario.obstacles]
                if dog.check(obstacles, timing).collision:
                    continue
                clear_checks += 1
                at_one = advice.advise(dog, obstacles, (1.0, 0.0), timing, speed_change_time=0.0).scales[0]
                assert at_one.clear, (name, fraction, shift)
    assert clear_checks >= 40, clear_checks  # the implication was exercised, not vacuous


def test_the_one_pass_over_every_run_finds_what_full_numpy_checks_of_each_run_find(judged):
    """advise() judges every run in one compiled pass (re-timed in the kernel, the spatial cut shared, no
    separation refined): per scale of every labelled scenario, the same clear or not and first contact as the
    numpy original judging that run in full (re-timed copies; the stop on its stationary sweep), at-risk
    segments among its, and a separation bound never above the full check's."""
    from paci_watchdog.check import conservative, kernels

    if not kernels.ready():
        pytest.skip("compiled kernel unavailable")
    coarser = 0
    for name in ALL_NAMES:
        scenario, dog, found = judged[name]
        window = scenario.plan.window
        timing = Timing.whole_window(window)
        for v in found.scales:
            if v.scale > 0:
                run = [advice.retimed(o, window[0], v.scale) for o in scenario.obstacles]
                full = conservative.check_obstacles_numpy(dog.sweep, run, timing)
                first = min((f.first_collision_time for f in full if f.collision), default=None)
                first = None if first is None else window[0] + (first - window[0]) / v.scale
            else:
                wall = advice.stop_horizon(timing, window)
                held = advice.stationary_sweep(dog.sweep, advice.stop_range(timing, window), wall)
                full = conservative.check_obstacles_numpy(held, scenario.obstacles, Timing.nominal(wall[0], wall))
                first = min((f.first_collision_time for f in full if f.collision), default=None)
            assert v.clear == (not any(f.collision for f in full)), (name, v.scale)
            assert (v.first_collision_time is None) == (first is None), (name, v.scale)
            if first is not None:
                assert v.first_collision_time == pytest.approx(first, abs=1e-9), (name, v.scale)
            # judged until the first contact: the segments of the blocks judged, among the full check's
            segments = {g for f in full for g in f.at_risk_segments}
            assert set(v.at_risk_segments) <= segments and bool(v.at_risk_segments) == bool(segments), (name, v.scale)
            smallest = min((f.min_separation for f in full), default=np.inf)
            assert v.min_separation <= smallest + 1e-9, (name, v.scale)
            coarser += v.min_separation < smallest - 1e-9
    assert coarser > 0  # the bound is the early pass's, not refined: the test can tell them apart


def test_the_stops_packed_slabs_are_a_stationary_sweep_joined_to_the_plans(judged):
    """The stop's held slabs are packed straight after the plan's compiled inputs (kernels.joined_inputs, no sweep
    of their own: its times change with every measured progress): the same arrays, to the bit, as the plan's
    sweep and the stationary sweep concatenated field by field and packed as any sweep is, at measured timings
    along two plans."""
    import dataclasses

    from paci_watchdog.check import kernels

    names = ("slab_start", "slab_end", "slab_segment", "a", "b", "radius", "sphere_centre", "sphere_radius",
             "motion_bound", "half_axis", "robot_centre", "robot_radius", "block_count", "block_centre",
             "block_radius", "block_start", "block_end", "capsule_table")
    checked, compared = 0, 0
    for name in ("a712_0000_ur5_advice", "a712_0003_panda_advice"):
        scenario, dog, _ = judged[name]
        sweep, window = dog.sweep, scenario.plan.window
        for m in np.linspace(window[0], window[1], 7):
            timing = Timing(m + 0.004, m - 0.01, m + 0.01, 0.5, 0.1, m)
            tau, wall = advice.stop_range(timing, window, 0.2), advice.stop_horizon(timing, window)
            held = advice.stationary_sweep(sweep, tau, wall)
            fields = {n: np.concatenate([getattr(sweep, n), getattr(held, n)]) for n in names}
            both = dataclasses.replace(sweep, **fields, block_first=np.concatenate([sweep.block_first,
                                                                   held.block_first + len(sweep.slab_start)]),
                                       kernel_inputs=None)
            (floats, ints), *rest = kernels._sweep_inputs(both)
            stop = advice._held(sweep, tau, wall)
            (got_f, got_i), *got_rest = stop.inputs
            assert np.array_equal(got_f, floats) and np.array_equal(got_i, ints) and got_rest == rest, (name, m)
            assert stop.blocks == len(held.block_first) and len(held.slab_start) > len(sweep.slab_start) // 4
            # the kernel makes the held slabs and their blocks from the tail (capsules read in place): the same
            # pass, to the bit, as over the joined inputs
            if kernels.ready():
                blocks = len(sweep.block_first)
                run = (Timing.nominal(wall[0], wall).occupancy_terms(wall[0]), None, wall[0], blocks,
                       blocks + stop.blocks)
                joined = kernels.check_runs(sweep, scenario.obstacles, [run], 0.05, 250_000, stop.inputs)
                joined_rows = {k: joined.whole(k).copy() for k in ("rows", "row_slab", "far", "inside", "hits")}
                in_place = kernels.check_runs(sweep, scenario.obstacles, [run], 0.05, 250_000, held=stop.tail)
                assert (joined.status, joined.ends, joined.summary) == (in_place.status, in_place.ends,
                                                                       in_place.summary), (name, m)
                last = 5 * (len(scenario.obstacles) - 1)  # the outputs' used lengths: the last obstacle's ends
                used = {"rows": joined.ends[last], "row_slab": joined.ends[last], "far": joined.ends[last + 1],
                        "inside": joined.ends[last + 2], "hits": joined.ends[last + 3]}
                for k, v in joined_rows.items():
                    assert np.array_equal(v[:used[k]], in_place.whole(k)[:used[k]]), (name, m, k)
                compared += used["rows"]
            checked += 1
    assert checked == 14 and (compared > 100 or not kernels.ready())  # rows compared: the comparison bites


def _every_field(found: advice.Advice) -> list:
    """Every output of an advice, the detail verdicts' arrays as bytes (identity to the bit)."""
    out: list = [found.safe_speed_scale]
    for v in found.scales:
        out.append((v.scale, v.clear, v.first_collision_time, v.min_separation, v.at_risk_segments, v.judged_until,
                    v.clock, [(d.collision, d.first_collision_time, d.min_separation, d.at_risk_segments,
                               *(np.asarray(getattr(d, n)).tobytes() for n in ("rows", "far", "inside", "hits")))
                              for d in v.detail]))
    return out


@pytest.mark.parametrize("name", ["a712_0013_panda_advice", "a712_0014_ur5_advice", "a712_0023_panda_advice"])
def test_a_ladders_later_advice_is_its_first_to_the_bit(name):
    """What a ladder shares over advice (`advice._Ladder`: its runs, the stop's held slabs appended by the kernel the
    first time, packed after the plan's from the second on) changes nothing: every advice with the same plan, timing
    and ladder equals the first one's to the bit, and one with another timing equals a fresh watchdog's."""
    scenario = load_scenario(str(FOLDER / f"{name}.yaml"))
    config = SessionConfig()
    w0, w1 = scenario.plan.window
    live = [Timing(m + 0.004, m - 0.01, m + 0.01, config.min_speed_scale, config.timing_tolerance, m)
            for m in (w0 + 0.3 * (w1 - w0), w0 + 0.6 * (w1 - w0))]

    def fresh(timing: Timing | None, complete: bool) -> list:
        dog = Watchdog(scenario.robot)
        dog.set_plan(scenario.plan)
        return _every_field(advice.advise(dog, scenario.obstacles, LADDER, timing, config.speed_change_time
                                          if timing else 0.0, complete))

    dog = Watchdog(scenario.robot)
    dog.set_plan(scenario.plan)
    for timing in (None, live[0], live[1], live[0]):
        for complete in (True, False):
            want = fresh(timing, complete)
            for _ in range(3):
                got = advice.advise(dog, scenario.obstacles, LADDER, timing,
                                    config.speed_change_time if timing else 0.0, complete)
                assert _every_field(got) == want, (timing, complete)
