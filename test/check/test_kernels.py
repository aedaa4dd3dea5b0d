"""The compiled check (check/kernel_check.py, kernel_geometry.py) against the truth and the numpy original.

(a) its segment-ellipsoid bound never exceeds the true distance (coal's GJK, and an independent
    dense computation: golden-section search along the segment over exact point-ellipsoid distances);
(b) it is never looser than the numpy functions it replaces, so where those are exact it reports
    contact exactly when the true distance is <= 0;
(c) the conservative method gives the same decisions with it as with numpy on the labelled corpus
    and on random plans, and misses nothing the numpy path caught;
plus the start-up machinery: the kernel loads from its cache even when the package is read-only, and a
cached kernel is compiled again when a module it calls into changes.

Without a compiled kernel these tests fail (in CI always, and wherever numba is meant to run): the node ships
with the kernel, a green run without it says nothing. They skip only when numba is turned off on purpose
(PACI_WATCHDOG_NUMBA=0) outside CI.
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from paci_watchdog.check import conservative, jit, kernels, narrow_numpy
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.obstacles import make_obstacle
from paci_watchdog.core.plan import make_plan
from paci_watchdog.core.settings import WatchdogSettings
from paci_watchdog.core.timing import Timing
from paci_watchdog.tools.scenario import load_scenario

coal = pytest.importorskip("coal")


def _in_ci() -> bool:
    """CI=true (any value but an empty or false one), as CI services set it."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no", "off")


def kernel_unavailable(ready: bool, enabled: bool, ci: bool) -> tuple[str, str] | None:
    """What the kernel tests do without a compiled kernel: None (it is there: run), ("skip", why) only when the
    user turned numba off outside CI, else ("fail", why): numba missing, or importable but not compiling."""
    if ready:
        return None
    if not enabled and not ci:
        return "skip", "numba turned off (PACI_WATCHDOG_NUMBA=0)"
    why = "numba turned off (PACI_WATCHDOG_NUMBA=0) in CI" if not enabled else kernels.compile_error
    return "fail", f"the compiled kernel is unavailable: {why}"


_UNAVAILABLE = kernel_unavailable(kernels.ready(), jit.ENABLED, _in_ci())


@pytest.fixture(autouse=True)
def _compiled_kernel() -> None:
    """Every test here runs with the compiled kernel, fails without it, or skips if numba is off on purpose."""
    if _UNAVAILABLE is not None:
        (pytest.skip if _UNAVAILABLE[0] == "skip" else pytest.fail)(_UNAVAILABLE[1])


@pytest.mark.parametrize("ready, enabled, ci, expected", [
    (True, True, True, None), (True, True, False, None),
    (False, False, False, "skip"),  # the user's choice, outside CI
    (False, False, True, "fail"),  # CI must test the kernel the node ships with
    (False, True, False, "fail"), (False, True, True, "fail"),  # numba meant to run, and it did not
])
def test_missing_kernel_fails_unless_turned_off_outside_ci(ready, enabled, ci, expected):
    got = kernel_unavailable(ready, enabled, ci)
    assert (got and got[0]) == expected

TRUTH_TOL = 1e-7  # the truths agree to about 1e-9 (m); their tolerance, not the bound's


# ------------------------------------------------------------------------------------------ truths

def _point_ellipsoid_distance(y: np.ndarray, semi: np.ndarray) -> np.ndarray:
    """Exact distance (P,) from points y (P, 3) to solid axis-aligned ellipsoids: bisection on the
    Lagrange multiplier t of the closest point a^2 y / (t + a^2) (0 inside)."""
    a2 = semi * semi
    outside = np.sum((y / semi) ** 2, axis=1) > 1.0
    lo = np.zeros(len(y))
    hi = np.linalg.norm(y, axis=1) * semi.max(axis=1) + 1e-30  # F(hi) <= 0 there
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        f = np.sum((semi * y / (mid[:, None] + a2)) ** 2, axis=1) - 1.0
        lo, hi = np.where(f > 0, mid, lo), np.where(f > 0, hi, mid)
    x = a2 * y / (hi[:, None] + a2)
    return np.where(outside, np.linalg.norm(y - x, axis=1), 0.0)


def dense_distance(p0: np.ndarray, p1: np.ndarray, semi: np.ndarray) -> np.ndarray:
    """Segment-ellipsoid distance (P,): the distance to a convex set is convex along the segment,
    so a golden-section search over t in [0, 1] finds its minimum (after a coarse scan)."""
    d = p1 - p0
    grid = np.linspace(0.0, 1.0, 17)
    values = np.stack([_point_ellipsoid_distance(p0 + t * d, semi) for t in grid], axis=1)
    best = values.argmin(axis=1)
    lo, hi = grid[np.maximum(best - 1, 0)], grid[np.minimum(best + 1, len(grid) - 1)]
    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    for _ in range(60):
        m1, m2 = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
        f1 = _point_ellipsoid_distance(p0 + m1[:, None] * d, semi)
        f2 = _point_ellipsoid_distance(p0 + m2[:, None] * d, semi)
        lo, hi = np.where(f1 < f2, lo, m1), np.where(f1 < f2, m2, hi)
    final = _point_ellipsoid_distance(p0 + (0.5 * (lo + hi))[:, None] * d, semi)
    return np.minimum(final, values.min(axis=1))


def coal_distance(p0: np.ndarray, p1: np.ndarray, semi: np.ndarray) -> float:
    """coal's distance between a zero-radius capsule (the segment) and the ellipsoid (0 when they meet)."""
    return _capsule_distance(p0, p1, 0.0, np.eye(3), np.zeros(3), semi)


# -------------------------------------------------------------------------------------- strategies

_coordinate = st.floats(-2.0, 2.0, allow_nan=False)
_point = st.tuples(_coordinate, _coordinate, _coordinate)
# semi-axes: ordinary, tiny (a needle or a point) and very flat ones
_semi_axis = st.one_of(st.floats(0.02, 1.5), st.floats(1e-7, 1e-3))


@st.composite
def segment_and_ellipsoid(draw):
    p0 = np.array(draw(_point))
    if draw(st.booleans()) and draw(st.booleans()):
        p1 = p0.copy()  # zero-length capsule: a sphere
    else:
        p1 = p0 + np.array(draw(_point)) * draw(st.sampled_from([1e-6, 0.05, 0.5, 1.0]))
    semi = np.array([draw(_semi_axis) for _ in range(3)])
    return p0, p1, semi


# (m) the numpy original does the kernel's arithmetic in the kernel's order (no einsum, no matmul: their
# summation order is numpy's choice), so the two agree to the bit; comparisons with another algorithm (refining
# every pair, the exact reference) keep this much for rounding, which flat ellipsoids amplify
NOT_LOOSER = 1e-8


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(segment_and_ellipsoid(), min_size=1, max_size=25), st.sampled_from([0, 1, 2, 4]),
       st.sampled_from([np.inf, 0.0, 0.05, 0.3]))
def test_kernel_bound_never_exceeds_the_true_distance(cases, iterations, need):
    p0, p1, semi = (np.array([c[i] for c in cases]) for i in range(3))
    needs = np.full(len(cases), need)
    kernel = kernels.segment_ellipsoid_lower_bound(p0, p1, semi, iterations, needs)
    numpy_bound = narrow_numpy.segment_ellipsoid_lower_bound_numpy(p0, p1, semi, iterations, needs)
    dense = dense_distance(p0, p1, semi)
    truth = np.array([coal_distance(*c) for c in cases])
    scale = 1.0 + np.abs(np.concatenate([p0, p1], axis=1)).max(axis=1)
    assert np.all(np.abs(dense - truth) <= 1e-6 * scale), (dense, truth)  # the two truths agree
    assert np.all(kernel <= np.minimum(dense, truth) + TRUTH_TOL * scale), (kernel, dense, truth)
    # (b) the numpy original's bound, to the bit (the same candidates, the same arithmetic)
    np.testing.assert_array_equal(kernel, numpy_bound)


def test_kernel_decides_contact_like_the_truth_where_numpy_is_exact():
    """Many random pairs at once, degenerate ones included: where the numpy bound is exact, a capsule of
    radius r is reported in contact by the kernel exactly when the true distance is <= r."""
    rng = np.random.default_rng(7)
    count = 4000
    p0 = rng.uniform(-1.5, 1.5, (count, 3))
    p1 = p0 + rng.normal(size=(count, 3)) * rng.choice([0.0, 1e-6, 0.3, 1.0], (count, 1))
    semi = np.where(rng.random((count, 3)) < 0.15, rng.uniform(1e-7, 1e-3, (count, 3)),
                    rng.uniform(0.02, 1.0, (count, 3)))
    need = np.full(count, np.inf)
    kernel = kernels.segment_ellipsoid_lower_bound(p0, p1, semi, 2, need)
    reference = narrow_numpy.segment_ellipsoid_lower_bound_numpy(p0, p1, semi, 2, need)
    truth = dense_distance(p0, p1, semi)
    assert np.all(kernel <= truth + TRUTH_TOL)
    np.testing.assert_array_equal(kernel, reference)  # so never a different contact decision from numpy's
    radius = rng.uniform(0.0, 0.3, count)
    # and where numpy's bound is exact, the kernel's decision is the truth's
    exact = np.abs(reference - truth) <= 1e-6
    assert exact.sum() > count // 10  # the comparison is about something
    decided = exact & (np.abs(truth - radius) > 1e-5)  # away from the tie
    assert np.array_equal((kernel - radius <= 0)[decided], (truth - radius <= 0)[decided])


def test_contact_is_nonpositive_and_a_point_inside_is_found():
    inside = kernels.segment_ellipsoid_lower_bound(np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 0.0]]),
                                                   np.array([[1e-7, 1e-7, 1e-7]]), 2)
    crossing = kernels.segment_ellipsoid_lower_bound(np.array([[-1.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.0]]),
                                                     np.array([[0.5, 1e-6, 0.5]]), 2)
    assert inside[0] <= 0.0 and crossing[0] <= 0.0


# ------------------------------------------------------------------------------------------- (c)

def _verdicts(sweep, obstacles, timing, compiled: bool):
    """The conservative check through the compiled kernel (asserting it was used) or the numpy original."""
    if not compiled:
        return conservative.check_obstacles_numpy(sweep, obstacles, timing)
    assert kernels.check(sweep, obstacles, timing.occupancy_terms(sweep.window_start), conservative.REFINE_BAND,
                         conservative.MAX_ROWS) is not None, kernels.dispatch_error
    return conservative.check_obstacles(sweep, obstacles, timing)


def _assert_same_decisions(compiled, numpy_verdicts, where):
    for got, ref in zip(compiled, numpy_verdicts, strict=True):
        assert got.collision == ref.collision, where
        assert got.first_collision_time == ref.first_collision_time, where
        assert got.at_risk_segments == ref.at_risk_segments, where
        assert np.array_equal(got.colliding_slabs, ref.colliding_slabs), where
        assert np.array_equal(got.colliding_slab_index, ref.colliding_slab_index), where
        assert got.min_separation == ref.min_separation, where
        np.testing.assert_array_equal(got.timeline, ref.timeline, err_msg=str(where))  # to the bit


def _corpus_sweeps(corpus_files):
    """(scenario, its sweep, whole-window timing) per labelled scenario."""
    for path in corpus_files:
        scenario = load_scenario(str(path))
        sweep = conservative.build_sweep(scenario.robot, scenario.plan, WatchdogSettings())
        yield scenario, sweep, Timing.whole_window(scenario.plan.window)


def test_corpus_decisions_are_those_of_the_numpy_path(corpus_files, labels):
    missed = {"numpy": set(), "kernel": set()}
    for scenario, sweep, timing in _corpus_sweeps(corpus_files):
        ref = _verdicts(sweep, scenario.obstacles, timing, compiled=False)
        got = _verdicts(sweep, scenario.obstacles, timing, compiled=True)
        _assert_same_decisions(got, ref, scenario.name)
        for label in labels[scenario.name]:
            index = [o.id for o in scenario.obstacles].index(label["id"])
            for name, verdicts in (("numpy", ref), ("kernel", got)):
                if label["collision"] and not verdicts[index].collision:
                    missed[name].add((scenario.name, label["id"]))
    assert missed["kernel"] <= missed["numpy"]
    # the version-1 families (normal, time_shift, standing, static_robot) are judged with zero misses
    version_1 = ("_normal", "_time_shift", "_standing", "_static_robot")
    assert not [m for m in missed["kernel"] if m[0].endswith(version_1)]


def _refine_every_pair(rows, sep, refined, listed, lo, hi, found) -> None:
    """The numpy path's best-first step replaced by refining every unrefined pair within the horizon."""
    s, c = np.nonzero(listed[lo:hi] & ~refined[lo:hi])
    s = s + lo
    if len(s):
        sep[s, c] = rows.refined(s, c, sep[s, c])
        refined[s, c] = True


def test_best_first_gives_the_minimum_of_refining_every_pair(corpus_files, monkeypatch):
    """Best first leaves out only pairs that cannot lower an obstacle's minimum: an obstacle without contact has
    the smallest separation that refining every pair within the horizon gives, in both paths."""
    compared = 0
    for scenario, sweep, timing in _corpus_sweeps(corpus_files):
        pruned = _verdicts(sweep, scenario.obstacles, timing, compiled=True)
        numpy_pruned = _verdicts(sweep, scenario.obstacles, timing, compiled=False)
        with monkeypatch.context() as patch:
            patch.setattr(narrow_numpy, "_refine_best_first", _refine_every_pair)
            every = _verdicts(sweep, scenario.obstacles, timing, compiled=False)
        for got, ref, exhaustive in zip(pruned, numpy_pruned, every, strict=True):
            assert got.collision == exhaustive.collision, scenario.name
            if not exhaustive.collision and exhaustive.min_separation < sweep.settings.distance_horizon:
                compared += 1
                assert ref.min_separation == exhaustive.min_separation, scenario.name
                assert abs(got.min_separation - exhaustive.min_separation) <= NOT_LOOSER, scenario.name
    assert compared >= 20  # enough obstacles near the robot without contact to mean something


def _random_timing(rng, window) -> Timing:
    """Nominal or measured timing at a random instant: late, early, slow, with tolerance."""
    w0, w1 = window
    now = float(rng.uniform(w0 - 0.5, w1 + 0.2))
    if rng.random() < 0.3:
        return Timing.nominal(now, window)
    progress = float(np.clip(now - rng.uniform(-0.2, 0.8), w0, w1))
    spread = float(rng.choice([0.0, 0.05, 0.3]))
    return Timing(now, progress - spread, progress, float(rng.choice([0.5, 0.8, 1.0])),
                  float(rng.choice([0.0, 0.1])), now - float(rng.choice([0.0, 0.02])))


def _random_obstacle(rng, name: str, duration: float):
    """A person, a pole, a near-point or a pancake; standing (one sample), still, or walking, resized per step."""
    shape = rng.integers(4)
    samples = 1 if shape == 0 else int(rng.integers(2, 30))
    times = np.sort(rng.uniform(-0.5, duration + 0.5, samples)) if samples > 1 else np.array([rng.uniform(0, duration)])
    times = np.unique(times)
    start, velocity = rng.uniform(-1.2, 1.2, 3), rng.uniform(-1.0, 1.0, 3) * (shape != 1)
    positions = start + velocity * (times - times[0])[:, None]
    sizes = rng.choice([0.3, 0.02, 1e-4, 1.5], 3)
    extents = sizes * rng.uniform(0.5, 1.5, (len(times), 3)) if rng.random() < 0.5 else None
    return make_obstacle(name, *sizes, times, positions, growth_rate=float(rng.choice([0.0, 0.05, 0.5])),
                         roll=float(rng.uniform(-1, 1)), extents=extents)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(st.integers(0, 2**31 - 1))
def test_random_plans_people_and_timing_give_the_numpy_decisions(ur5, seed):
    """Random plans (spline pieces, approach), random obstacles (degenerate ones included) and random
    timing models: the compiled check gives the numpy original's rows, bounds and decisions."""
    rng = np.random.default_rng(seed)
    points = int(rng.integers(2, 40))
    t = np.linspace(0.0, 3.0, points)
    q = np.array([0.0, -1.2, 1.4, -1.0, -1.57, 0.0]) + rng.uniform(0.2, 1.2, 6) * np.sin(
        2 * np.pi * t[:, None] / 3.0 + rng.uniform(0, np.pi, 6))
    velocities = rng.uniform(-0.5, 0.5, q.shape) if rng.random() < 0.5 else None
    initial = q[0] + rng.uniform(-0.3, 0.3, 6) if rng.random() < 0.5 else None
    plan = make_plan(ur5, ur5.joint_names, t + float(rng.choice([0.0, 0.4])), q, velocities=velocities,
                     initial_positions=initial)
    people = [_random_obstacle(rng, f"p{i}", 3.0) for i in range(int(rng.integers(1, 6)))]
    settings_ = WatchdogSettings(safety_margin=float(rng.choice([0.0, 0.05])))
    sweep = conservative.build_sweep(ur5, plan, settings_)
    timing = _random_timing(rng, plan.window)
    ref = _verdicts(sweep, people, timing, compiled=False)
    got = _verdicts(sweep, people, timing, compiled=True)
    _assert_same_decisions(got, ref, seed)


@st.composite
def polyline(draw):
    """Positions with runs of standing samples, vertical steps and tiny steps around the 1e-12 m threshold."""
    count = draw(st.integers(1, 12))
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    points = [rng.normal(size=3)]
    for _ in range(count - 1):
        kind = draw(st.sampled_from(["move", "stand", "vertical", "tiny"]))
        step = {"move": rng.normal(size=3), "stand": np.zeros(3), "vertical": np.array([0.0, 0.0, rng.normal()]),
                "tiny": rng.normal(size=3) * draw(st.sampled_from([1e-13, 1e-12, 1e-11]))}[kind]
        points.append(points[-1] + step)
    return np.array(points)


@settings(max_examples=300, deadline=None)
@given(polyline(), st.one_of(st.just(0.0), st.floats(-10.0, 10.0)))
def test_compiled_frames_are_the_numpy_frames(positions, roll):
    """The compiled check computes each obstacle's intrinsic frames itself: they must be the numpy
    original's (segment_frames, tested against the semantics in test_geometry.py), bit for bit."""
    from paci_watchdog.core.obstacles import segment_frames

    expected = segment_frames(positions, roll)
    got = kernels.segment_frames(positions, roll)
    assert got.shape == expected.shape
    assert np.array_equal(got, expected), np.abs(got - expected).max()


def test_buffers_grow_to_what_a_check_needs(ur5, monkeypatch):
    """A check needing more rows than the kernel's buffers hold is judged again with larger ones, and
    gives the numpy result, not a truncated one."""
    t = np.linspace(0.0, 3.0, 30)
    plan = make_plan(ur5, ur5.joint_names, t, np.zeros((30, 6)) + np.linspace(0, 1.5, 30)[:, None])
    sweep = conservative.build_sweep(ur5, plan, WatchdogSettings())
    people = [make_obstacle(f"p{i}", 0.5, 1.7, 0.4, [0.0, 1.5, 3.0], [[0.4 * i - 0.8, 0.3, 0.8]] * 3)
              for i in range(4)]
    monkeypatch.setattr(kernels._workspace, "capacity", (3, 1, 1))
    timing = Timing.whole_window(plan.window)
    got = _verdicts(sweep, people, timing, compiled=True)
    assert min(kernels._workspace.capacity) > 1 and kernels._workspace.capacity[0] > 3  # it had to grow
    _assert_same_decisions(got, _verdicts(sweep, people, timing, compiled=False), "grown")
    assert any(v.collision for v in got) and sum(len(v.rows) for v in got) > 3


@pytest.mark.parametrize("limit, message", [(100, "pairs checked"), (300, "looked at closely"), (10**7, None)])
def test_both_paths_refuse_the_same_oversized_checks(ur5, monkeypatch, limit, message):
    """Past MAX_ROWS the check is refused (fail safe), by the kernel as by the numpy original: one obstacle
    needing too many pairs, or all together too many rows (here 3 x 203 slabs, every slab near each)."""
    t = np.linspace(0.0, 3.0, 30)
    plan = make_plan(ur5, ur5.joint_names, t, np.zeros((30, 6)) + np.linspace(0, 1.5, 30)[:, None])
    sweep = conservative.build_sweep(ur5, plan, WatchdogSettings())
    assert len(sweep.slab_start) == 203
    people = [make_obstacle(f"p{i}", 0.5, 1.7, 0.4, [0.0, 3.0], [[0.4 * i - 0.8, 0.5, 0.8]] * 2) for i in range(3)]
    monkeypatch.setattr(conservative, "MAX_ROWS", limit)
    timing = Timing.whole_window(plan.window)
    errors = []
    for compiled in (False, True):
        try:
            _verdicts(sweep, people, timing, compiled)
            errors.append(None)
        except InputError as exc:
            errors.append(str(exc))
    assert errors[0] == errors[1]
    assert (errors[0] is None) == (message is None) and (message is None or message in errors[0]), errors[0]


def test_read_only_and_strided_inputs_take_the_compiled_path(ur5):
    t = np.linspace(0.0, 2.0, 20)
    plan = make_plan(ur5, ur5.joint_names, t, np.zeros((20, 6)) + np.linspace(0, 1, 20)[:, None])
    sweep = conservative.build_sweep(ur5, plan, WatchdogSettings())
    person = make_obstacle("p", 0.4, 1.7, 0.3, np.arange(0.0, 2.01, 0.1),
                           np.column_stack([np.linspace(-1, 1, 21), np.full(21, 0.3), np.full(21, 0.8)]))
    timing = Timing.whole_window(plan.window)
    before = _verdicts(sweep, [person], timing, compiled=True)
    for name in ("a", "b", "radius", "sphere_centre", "sphere_radius", "half_axis", "slab_start", "robot_centre"):
        getattr(sweep, name).setflags(write=False)
    sweep.kernel_inputs = None
    sweep.a = np.repeat(sweep.a, 2, axis=0)[::2]  # a strided view
    again = _verdicts(sweep, [person], timing, compiled=True)
    assert kernels.dispatch_error is None, kernels.dispatch_error
    _assert_same_decisions(again, before, "read-only")


# ---------------------------------------------------------------------------------------- start-up

def _immutable(path: Path, on: bool) -> bool:
    """chattr +i: not even root may create files there (root ignores permission bits)."""
    done = subprocess.run(["chattr", "+i" if on else "-i", str(path)], capture_output=True)
    return done.returncode == 0


@pytest.mark.parametrize("home_writable", [True, False], ids=["user-cache", "temporary-cache"])
def test_read_only_package_still_caches_the_kernel(tmp_path, home_writable):
    """A read-only install (as from a system package): the kernel compiles once into the user's cache
    directory, or a private temporary one when the home is read-only too, and the next process loads
    it from there instead of compiling."""
    if shutil.which("chattr") is None:
        pytest.skip("chattr not available")
    installed = tmp_path / "pkg" / "paci_watchdog"
    shutil.copytree(Path(kernels.__file__).parents[1], installed, ignore=shutil.ignore_patterns("__pycache__"))
    package = installed / "check"  # the kernel's own folder: numba would cache beside it
    home, temporary = tmp_path / "home", tmp_path / "tmp"
    home.mkdir()
    temporary.mkdir()
    locked = [package] + ([] if home_writable else [home])
    probe = textwrap.dedent("""
        import numba
        from paci_watchdog.check import kernel_check, kernels
        assert kernels.ready(), kernels.compile_error
        stats = kernel_check._check_kernel.stats
        print(stats.cache_path, sum(stats.cache_hits.values()))
    """)
    env = {"PATH": os.environ.get("PATH", ""), "HOME": str(home), "TMPDIR": str(temporary),
           "PYTHONPATH": str(tmp_path / "pkg")}
    try:
        if not all(_immutable(p, True) for p in locked):
            pytest.skip("cannot make a directory immutable here")
        runs = [subprocess.run([sys.executable, "-c", probe], env=env, cwd=tmp_path, capture_output=True, text=True,
                               timeout=600)
                for _ in range(2)]
    finally:
        for p in locked:
            _immutable(p, False)
    for run in runs:
        assert run.returncode == 0, run.stderr
    (first_path, first_hits), (second_path, second_hits) = (run.stdout.split() for run in runs)
    expected = home if home_writable else temporary
    assert first_path == second_path and first_path.startswith(str(expected)), first_path
    assert int(first_hits) == 0 and int(second_hits) == 1  # compiled once, then loaded from the cache
    assert not (package / "__pycache__").exists()


def test_first_check_does_not_wait_for_a_cold_compilation(tmp_path):
    """What the node relies on: with the warm-up started and an empty cache, checks answer at once
    (numpy path) while the kernel compiles in the background, and use the kernel once it is ready."""
    probe = textwrap.dedent("""
        import sys, time
        from bench.timing import person, smooth_plan
        from paci_watchdog.check import kernels
        from paci_watchdog.tools.scenario import cached_robot
        from paci_watchdog.check.watchdog import Watchdog
        robot = cached_robot("ur5", None, ())
        dog = Watchdog(robot)
        dog.set_plan(smooth_plan(robot))
        thread = kernels.start_warm_up()
        start = time.perf_counter()
        first = dog.check([person(0.3)])
        waited = time.perf_counter() - start
        assert not kernels.ready(wait=False), "the cold compilation finished before the first check"
        thread.join(timeout=300)
        assert kernels.ready(wait=False), kernels.compile_error
        after = dog.check([person(0.3)])
        assert first.collision and after.collision and first.at_risk_segments == after.at_risk_segments
        print(f"{waited:.3f} {kernels.compile_seconds:.3f}")
    """)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    run = subprocess.run([sys.executable, "-c", probe], env=env, cwd=Path(__file__).resolve().parents[2],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    waited, compiled = map(float, run.stdout.split())
    assert waited < 0.25 * compiled, (waited, compiled)  # the check did not wait for the compilation


def test_temporary_cache_directory_is_private(tmp_path, monkeypatch):
    """A loaded cache is code: the fallback directory in /tmp is used only when it is ours and private."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    path = jit._private_cache_dir()
    assert path == str(tmp_path / f"paci_watchdog-numba-{os.getuid()}") and jit._private_cache_dir() == path
    assert stat.S_IMODE(os.stat(path).st_mode) & 0o077 == 0
    os.chmod(path, 0o777)  # as if prepared by someone else for everyone
    other = jit._private_cache_dir()
    assert other != path and stat.S_IMODE(os.stat(other).st_mode) & 0o077 == 0


def test_a_cached_kernel_is_compiled_again_when_a_module_it_calls_changes(tmp_path):
    """The compiled check (kernel_check) calls kernel_geometry's helpers; numba stamps a cached function with
    its own file only, and would load the old helpers compiled in after kernel_geometry.py alone changed.
    Two small kernel modules the same way, each process a fresh registry: the caller's result follows the
    callee's edit (truth: 1 + 2 + 2), and its cache is loaded when nothing changed."""
    (tmp_path / "callee_mod.py").write_text(textwrap.dedent("""
        from paci_watchdog.check.jit import jit

        @jit
        def step(x):
            return x + 1.0
    """))
    (tmp_path / "caller_mod.py").write_text(textwrap.dedent("""
        from paci_watchdog.check.jit import entry
        from callee_mod import step

        @entry(lambda numba: numba.types.float64(numba.types.float64))
        def twice(x):
            return step(step(x))
    """))
    probe = textwrap.dedent("""
        import numba
        import caller_mod
        from paci_watchdog.check import jit
        jit.compile_pending(numba)
        print(caller_mod.twice(1.0), sum(caller_mod.twice.stats.cache_hits.values()))
    """)
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}  # numba's default: beside the modules
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), str(Path(kernels.__file__).parents[2])])

    def run() -> tuple[float, int]:
        done = subprocess.run([sys.executable, "-P", "-c", probe], env=env, cwd=tmp_path, capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        value, hits = done.stdout.split()
        return float(value), int(hits)

    assert run() == (3.0, 0)  # compiled
    assert run() == (3.0, 1)  # loaded from the cache
    callee = tmp_path / "callee_mod.py"
    callee.write_text(callee.read_text().replace("x + 1.0", "x + 2.0"))
    assert run() == (5.0, 0)  # the caller's file unchanged, its cached code stale: compiled again
    assert run() == (5.0, 1)


# ------------------------------------------------------- the whole check against the truth, degenerate sweeps

def _synthetic_sweep(rng, settings_: WatchdogSettings) -> conservative.ConservativeSweep:
    """A sweep of static capsules per slab drawn at random, degenerate ones included (zero length: a sphere;
    zero radius: a segment), with the derived spheres and blocks computed as build_sweep documents them."""
    slabs, capsules = int(rng.integers(1, 60)), int(rng.integers(1, 6))
    start = np.cumsum(rng.uniform(0.01, 0.1, slabs)) - 0.05
    end = start + rng.uniform(0.01, 0.1, slabs)
    end[:-1] = np.minimum(end[:-1], start[1:])
    start[1:] = end[:-1]
    a = rng.uniform(-0.8, 0.8, (slabs, capsules, 3)) + np.array([0.0, 0.0, 0.6])
    b = a + rng.normal(size=(slabs, capsules, 3)) * rng.choice([0.0, 0.0, 0.05, 0.4], (slabs, capsules, 1))
    radius = rng.choice([0.0, 0.02, 0.08], (slabs, capsules))
    centre = 0.5 * (a + b)
    sphere_radius = 0.5 * np.linalg.norm(b - a, axis=-1) + radius
    robot_centre = 0.5 * (centre.min(axis=1) + centre.max(axis=1))
    robot_radius = (np.linalg.norm(centre - robot_centre[:, None, :], axis=-1) + sphere_radius).max(axis=1)
    sweep = conservative.ConservativeSweep(
        start, end, np.arange(slabs) // 4 - (1 if rng.random() < 0.5 else 0), a, b, radius, centre, sphere_radius,
        np.zeros(slabs), 0.5 * (b - a), robot_centre, robot_radius, np.concatenate([start, end[-1:]]), settings_)
    conservative._add_blocks(sweep)
    return sweep


def _random_spec(rng) -> dict:
    """An obstacle in the scenario format (for the reference's own reading of it): standing, still or moving,
    a person, a pole, a needle or a pancake, resized per sample, rolled, growing."""
    samples = int(rng.choice([1, 2, 5, 20]))
    times = np.cumsum(rng.uniform(0.02, 0.5, samples)) - 0.3
    start, velocity = rng.uniform(-1.0, 1.0, 3) + np.array([0.0, 0.0, 0.6]), rng.uniform(-1.5, 1.5, 3)
    if rng.random() < 0.3:
        velocity[:] = 0.0
    positions = start + velocity * (times - times[0])[:, None]
    size = {k: float(v) for k, v in zip(("depth", "width", "height"), rng.choice([0.3, 0.6, 1e-3, 1e-4, 1.2], 3),
                                        strict=True)}
    spec = {"id": "o", "size": size, "growth_rate": float(rng.choice([0.0, 0.1, 0.5])),
            "roll": float(rng.uniform(-1.5, 1.5)),
            "samples": [{"t": float(t), "position": [float(x) for x in p]} for t, p in zip(times, positions,
                                                                                           strict=True)]}
    if rng.random() < 0.5:
        for sample in spec["samples"]:
            sample["size"] = {k: float(v * rng.uniform(0.3, 2.0)) for k, v in size.items()}
    return spec


def _capsule_distance(p0, p1, radius, rotation, centre, semi) -> float:
    """coal's distance between a capsule and an ellipsoid (0 when they meet)."""
    d = p1 - p0
    length = float(np.linalg.norm(d))
    z = d / length if length > 0 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    request.gjk_tolerance = 1e-10
    request.gjk_max_iterations = 1000
    coal.distance(coal.Capsule(float(radius), length), coal.Transform3s(np.column_stack([x, np.cross(z, x), z]),
                                                                        0.5 * (p0 + p1)),
                  coal.Ellipsoid(*map(float, semi)), coal.Transform3s(rotation, centre), request, result)
    return max(float(result.min_distance), 0.0)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1))
def test_whole_check_never_exceeds_the_true_distance_on_degenerate_sweeps(seed):
    """The compiled check's every row: its separation bound is at most the true (coal) distance between
    the row's capsules and the obstacle as the reference reads it, at instants across the row's wall
    interval; rows of true contact are flagged; and the numpy original gives the same rows."""
    from bench import reference  # the benchmarks' independent reading of the scenario semantics

    rng = np.random.default_rng(seed)
    sweep = _synthetic_sweep(rng, WatchdogSettings(safety_margin=0.0))
    spec = _random_spec(rng)
    truth = reference.obstacle_of(spec)
    size = spec["size"]
    obstacle = make_obstacle("o", size["width"], size["height"], size["depth"],
                             [s["t"] for s in spec["samples"]], [s["position"] for s in spec["samples"]],
                             growth_rate=spec["growth_rate"], roll=spec["roll"],
                             extents=[[s.get("size", size)[k] for k in ("depth", "width", "height")]
                                      for s in spec["samples"]])
    window = (float(sweep.slab_start[0]), float(sweep.slab_end[-1]))
    timing = _random_timing(rng, window) if rng.random() < 0.5 else Timing.whole_window(window)
    got = _verdicts(sweep, [obstacle], timing, compiled=True)
    _assert_same_decisions(got, _verdicts(sweep, [obstacle], timing, compiled=False), seed)
    verdict = got[0]
    for (t0, t1, bound), slab in zip(verdict.rows, verdict.row_slab, strict=True):
        instants = np.unique(np.clip(np.array([t0, t1, 0.5 * (t0 + t1), *rng.uniform(t0, t1, 2)]), -1e3, 1e3))
        rotation, centre, semi = truth.at(instants)
        for r, c, s in zip(rotation, centre, semi, strict=True):
            distance = min(_capsule_distance(sweep.a[slab, i], sweep.b[slab, i], sweep.radius[slab, i], r, c, s)
                           for i in range(sweep.a.shape[1]))
            assert bound <= distance + 1e-6, (seed, t0, t1, slab, bound, distance)
            if distance == 0.0:
                assert verdict.collision and bound <= 0.0


@pytest.mark.parametrize("numbering", ["increasing", "decreasing"])
def test_a_block_inside_the_obstacle_flags_every_segment_of_its_slabs(numbering):
    """An obstacle containing the whole robot: every block is inside it, so every segment is at risk, whatever
    order the slabs' segment numbers come in (build_sweep numbers them in time order; a contained block's
    first and last slab then bound them, which a decreasing numbering would have turned into empty ranges
    and a contact without a segment)."""
    rng = np.random.default_rng(3)
    sweep = _synthetic_sweep(rng, WatchdogSettings(safety_margin=0.0))
    n = len(sweep.slab_start)
    sweep.slab_segment = np.arange(n) // 4 if numbering == "increasing" else (n - 1 - np.arange(n)) // 4
    window = (float(sweep.slab_start[0]), float(sweep.slab_end[-1]))
    everything = make_obstacle("big", 8.0, 8.0, 8.0, [window[0]], [[0.0, 0.0, 0.6]])
    timing = Timing.whole_window(window)
    got, ref = (_verdicts(sweep, [everything], timing, compiled=c)[0] for c in (True, False))
    assert len(got.inside) > 0  # blocks settled as inside, not rows
    assert got.collision and ref.collision
    assert got.at_risk_segments == ref.at_risk_segments == sorted(set(sweep.slab_segment.tolist()))


def test_diagnostics_tell_which_check_runs(monkeypatch):
    """`kernels.state()` (the node's "check" diagnostic): compiled once loaded, else numpy and why."""
    assert kernels.ready()
    assert kernels.state() == "compiled"
    monkeypatch.setattr(kernels, "dispatch_error", "TypeError('float32')")
    assert kernels.state() == "compiled (a call it could not take went to numpy: TypeError('float32'))"
    monkeypatch.setattr(kernels, "_ready", type(kernels._ready)())  # not loaded
    monkeypatch.setattr(kernels, "compile_error", "disabled by PACI_WATCHDOG_NUMBA")
    assert kernels.state() == "numpy (compiled kernel unavailable: disabled by PACI_WATCHDOG_NUMBA)"
    monkeypatch.setattr(kernels, "compile_error", None)
    assert kernels.state() == "numpy (compiled kernel not loaded)"
