"""The conservative sweep's build (conservative.build_sweep) against independent computations.

(a) every field equals the build as it was before it was vectorised (kept here as `_reference_sweep`:
    Bernstein ranges by `_coordinate_range`, FK by `RobotModel.joint_placements`, the subdivision
    from `Plan.positions_at`), to rounding, for linear, cubic and quintic pieces, approach segments,
    resting pieces, every robot fixture and the labelled corpus: the same subdivision, the same bounds;
(b) the capsule ends are pinocchio's own forward kinematics at each slab's mid configuration;
(c) the building blocks: unit-interval coefficients, subdivision and Bernstein conversion against
    their definitions, capsule_ends against joint_placements, and passes of any number of slabs
    giving the same sweep.
"""

from __future__ import annotations

from math import comb
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from paci_watchdog.check import conservative
from paci_watchdog.core.model import RobotModel, load_robot
from paci_watchdog.core.plan import BERNSTEIN, DEGREE, Plan, bernstein, make_plan, subdivide
from paci_watchdog.core.settings import WatchdogSettings
from paci_watchdog.tools.scenario import load_scenario

URDF = Path(__file__).resolve().parents[1] / "urdf"
FIELDS = ("slab_start", "slab_end", "slab_segment", "a", "b", "radius", "sphere_centre", "sphere_radius",
          "motion_bound", "half_axis", "robot_centre", "robot_radius", "boundaries", "block_first", "block_count",
          "block_centre", "block_radius", "block_start", "block_end")
TOLERANCE = 1e-12


# Taylor shift of a polynomial to s0: d_k = sum_j C(j, k) s0^(j-k) c_j, as one gather of powers of s0
SHIFT_BINOMIAL = np.array([[comb(j, k) if j >= k else 0.0 for j in range(DEGREE + 1)] for k in range(DEGREE + 1)])
SHIFT_POWER = np.array([[max(j - k, 0) for j in range(DEGREE + 1)] for k in range(DEGREE + 1)])


def _coordinate_range(plan: Plan, piece: np.ndarray, t0: np.ndarray, t1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (K, ncoord) lo, hi of every coordinate over [t0, t1] within the given pieces (the build's former
    Plan.coordinate_range, kept here as the reference's).

    The Bernstein coefficients of the piece's polynomial re-parametrised on [t0, t1] contain its
    values (convex hull property), so [min, max] of them contains the range, overshoot included.
    """
    piece = np.asarray(piece, dtype=int)
    s0 = np.asarray(t0, dtype=float) - plan.piece_start[piece]
    h = np.asarray(t1, dtype=float) - np.asarray(t0, dtype=float)
    c = plan.coeffs[piece]  # (K, 6, n)
    powers = s0[:, None] ** np.arange(DEGREE + 1)[None, :]  # (K, 6)
    shift = SHIFT_BINOMIAL[None] * powers[:, SHIFT_POWER]  # (K, 6, 6): C(j, k) s0^(j-k) for j >= k
    e = np.einsum("kij,kjn->kin", shift, c) * (h[:, None] ** np.arange(DEGREE + 1)[None, :])[:, :, None]
    b = np.einsum("ik,nkc->nic", BERNSTEIN, e)  # (K, 6, n) Bernstein control values
    return b.min(axis=1), b.max(axis=1)


def _reference_sweep(robot: RobotModel, plan: Plan, settings: WatchdogSettings) -> dict[str, np.ndarray]:
    """The sweep as build_sweep computed it before (per-slab einsum Bernstein ranges, (K, J, 3, 3) FK)."""
    lo, hi = _coordinate_range(plan, np.arange(len(plan.piece_start)), plan.piece_start, plan.piece_end)
    widen = np.zeros(robot.ncoord)
    widen[robot.joint_q_index[robot.joint_is_prismatic]] = settings.prismatic_uncertainty
    reach = robot.capsule_reach_for(lo.min(axis=0) - widen, hi.max(axis=0) + widen)[1:]
    durations = plan.piece_end - plan.piece_start
    samples = conservative.PATH_SAMPLES
    u = np.linspace(0.0, 1.0, samples + 1)
    t = plan.piece_start[:, None] + durations[:, None] * u[None, :]
    q = plan.positions_at(t.reshape(-1)).reshape(len(durations), samples + 1, -1)[:, :, robot.joint_q_index]
    estimate = 0.5 * (np.abs(np.diff(q, axis=1)).sum(axis=1) @ reach).max(axis=1)
    tol = max(settings.interpolation_tolerance, 1e-6)
    pieces = np.maximum.reduce([np.ones(len(durations)), np.ceil(estimate / tol),
                                np.ceil(durations / max(settings.max_slab_duration, 1e-6))]).astype(np.int64)
    total = int(pieces.sum())
    piece = np.repeat(np.arange(len(pieces)), pieces)
    local = np.arange(total) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    start = plan.piece_start[piece] + durations[piece] * local / pieces[piece]
    end = plan.piece_start[piece] + durations[piece] * (local + 1) / pieces[piece]
    end[np.cumsum(pieces) - 1] = plan.piece_end
    lo, hi = _coordinate_range(plan, piece, start, end)
    rot, pos = robot.joint_placements(0.5 * (lo + hi))
    joints = robot.capsule_joint
    a = pos[:, joints] + np.einsum("pcij,cj->pci", rot[:, joints], robot.capsule_a)
    b = pos[:, joints] + np.einsum("pcij,cj->pci", rot[:, joints], robot.capsule_b)
    motion = 0.5 * ((hi - lo)[:, robot.joint_q_index] @ reach)
    uncertainty = robot.uncertainty_radius(reach, settings.joint_uncertainty, settings.prismatic_uncertainty)
    radius = robot.capsule_radius[None, :] + motion + uncertainty[None, :] + settings.safety_margin
    centre = 0.5 * (a + b)
    sphere_radius = 0.5 * np.linalg.norm(b - a, axis=-1) + radius
    robot_centre = 0.5 * (centre.min(axis=1) + centre.max(axis=1))
    robot_radius = (np.linalg.norm(centre - robot_centre[:, None, :], axis=-1) + sphere_radius).max(axis=1)
    first = np.arange(0, total, conservative.BLOCK)
    count = np.minimum(conservative.BLOCK, total - first)
    block_lo = np.minimum.reduceat(robot_centre - robot_radius[:, None], first, axis=0)
    block_hi = np.maximum.reduceat(robot_centre + robot_radius[:, None], first, axis=0)
    block_centre = 0.5 * (block_lo + block_hi)
    owner = np.repeat(np.arange(len(first)), count)
    block_reach = np.linalg.norm(robot_centre - block_centre[owner], axis=1) + robot_radius
    return {"slab_start": start, "slab_end": end, "slab_segment": plan.piece_segment[piece], "a": a, "b": b,
            "radius": radius, "sphere_centre": centre, "sphere_radius": sphere_radius,
            "motion_bound": motion.max(axis=1), "half_axis": 0.5 * (b - a), "robot_centre": robot_centre,
            "robot_radius": robot_radius, "boundaries": np.concatenate([start, end[-1:]]), "block_first": first,
            "block_count": count, "block_centre": block_centre, "block_radius": np.maximum.reduceat(block_reach, first),
            "block_start": start[first], "block_end": end[first + count - 1]}


def _assert_same_sweep(sweep: conservative.ConservativeSweep, reference: dict[str, np.ndarray], where: str) -> None:
    for name in FIELDS:
        got, want = getattr(sweep, name), reference[name]
        assert got.shape == want.shape, f"{where}: {name} has shape {got.shape}, expected {want.shape}"
        assert got.dtype.kind == want.dtype.kind, f"{where}: {name}"
        np.testing.assert_allclose(got, want, rtol=0, atol=TOLERANCE, err_msg=f"{where}: {name}")
    for name in ("a", "b", "radius", "sphere_centre", "sphere_radius", "half_axis", "robot_centre"):
        assert getattr(sweep, name).flags.c_contiguous, f"{where}: {name} is not C-contiguous"


def _robot(name: str) -> RobotModel:
    from paci_watchdog.tools.scenario import cached_robot

    if name in ("ur5", "panda"):
        return cached_robot(name, None, ())
    return load_robot(urdf=str(URDF / f"{name}.urdf"))


def _plan(robot: RobotModel, kind: str, seed: int, points: int = 12) -> Plan:
    """A random plan of the given polynomial kind over the robot's free joints (mimic followers follow)."""
    rng = np.random.default_rng(seed)
    free = [n for n in robot.joint_names if n not in robot.mimic]
    idx = [robot.idx_q[n] for n in free]
    lo = np.where(np.isfinite(robot.coord_lower), robot.coord_lower, -3.0)[idx]
    hi = np.where(np.isfinite(robot.coord_upper), robot.coord_upper, 3.0)[idx]
    t = np.cumsum(rng.uniform(0.05, 0.6, points)) + (0.4 if kind == "approach" else 0.0)
    t -= 0.0 if kind == "approach" else t[0]
    q = rng.uniform(lo, hi, size=(points, len(free)))
    q[3] = q[2]  # a piece at rest
    velocities = accelerations = initial = None
    if kind in ("cubic", "quintic", "approach"):
        velocities = rng.uniform(-1.0, 1.0, size=q.shape)
        velocities[2:4] = 0.0
    if kind in ("quintic", "approach"):
        accelerations = rng.uniform(-2.0, 2.0, size=q.shape)
        accelerations[2:4] = 0.0
    if kind == "approach":
        initial = rng.uniform(lo, hi)
    return make_plan(robot, free, t, q, velocities=velocities, accelerations=accelerations,
                     initial_positions=initial)


ROBOTS = ["ur5", "panda", "prismatic_chain", "unaligned", "mimic", "continuous"]
KINDS = ["linear", "cubic", "quintic", "approach"]
SETTINGS = [WatchdogSettings(), WatchdogSettings(interpolation_tolerance=0.005, safety_margin=0.03,
                                                 joint_uncertainty=0.01, prismatic_uncertainty=0.004),
            WatchdogSettings(interpolation_tolerance=0.2, max_slab_duration=0.05)]


@pytest.mark.parametrize("robot_name", ROBOTS)
@pytest.mark.parametrize("kind", KINDS)
def test_sweep_is_the_reference_build(robot_name, kind):
    robot = _robot(robot_name)
    for seed, settings in enumerate(SETTINGS):
        plan = _plan(robot, kind, seed)
        _assert_same_sweep(conservative.build_sweep(robot, plan, settings), _reference_sweep(robot, plan, settings),
                           f"{robot_name} {kind} settings {seed}")


def test_corpus_sweeps_are_the_reference_builds(corpus_files):
    settings = WatchdogSettings()
    for path in corpus_files:
        scenario = load_scenario(str(path))
        _assert_same_sweep(conservative.build_sweep(scenario.robot, scenario.plan, settings),
                           _reference_sweep(scenario.robot, scenario.plan, settings), path.stem)


def test_long_plan_is_the_reference_build(ur5):
    """Longer than one pass of slabs (conservative.CHUNK), as the issue's benchmark plans."""
    t = np.arange(1500) * 0.05
    q = np.array([0.0, -1.2, 1.4, -1.0, -1.57, 0.0]) + 0.8 * np.sin(2 * np.pi * t[:, None] / 5.0 + np.arange(6))
    plan = make_plan(ur5, ur5.joint_names, t, q)
    sweep = conservative.build_sweep(ur5, plan, WatchdogSettings())
    assert len(sweep.slab_start) > 2 * conservative.CHUNK
    _assert_same_sweep(sweep, _reference_sweep(ur5, plan, WatchdogSettings()), "1500 waypoints")


@pytest.mark.parametrize("robot_name", ["ur5", "panda"])
def test_capsule_ends_are_pinocchios_fk_at_the_slab_middles(robot_name):
    robot = _robot(robot_name)
    plan = _plan(robot, "quintic", 3)
    sweep = conservative.build_sweep(robot, plan, WatchdogSettings())
    # the slab's middle configuration: the middle of its Bernstein box, computed independently
    piece = plan.piece_at(0.5 * (sweep.slab_start + sweep.slab_end))
    lo, hi = _coordinate_range(plan, piece, sweep.slab_start, sweep.slab_end)
    q = robot.to_pinocchio_q(0.5 * (lo + hi))
    data = robot.model.createData()
    for k in range(0, len(q), max(1, len(q) // 60)):
        pin.forwardKinematics(robot.model, data, q[k])
        frames = [data.oMi[int(j)] for j in robot.capsule_joint]
        np.testing.assert_allclose(sweep.a[k], [f.act(p) for f, p in zip(frames, robot.capsule_a, strict=True)],
                                   atol=1e-10, rtol=0)
        np.testing.assert_allclose(sweep.b[k], [f.act(p) for f, p in zip(frames, robot.capsule_b, strict=True)],
                                   atol=1e-10, rtol=0)


@pytest.mark.parametrize("robot_name", ROBOTS)
def test_capsule_ends_are_joint_placements_transforms(robot_name):
    robot = _robot(robot_name)
    rng = np.random.default_rng(4)
    coords = rng.uniform(-4.0, 4.0, size=(50, robot.ncoord))
    rot, pos = robot.joint_placements(coords)
    joints = robot.capsule_joint
    a, b = robot.capsule_ends(coords.T)
    assert a.shape == b.shape == (3, len(robot.capsules), 50)
    np.testing.assert_allclose(a.T, pos[:, joints] + np.einsum("pcij,cj->pci", rot[:, joints], robot.capsule_a),
                               atol=1e-12, rtol=0)
    np.testing.assert_allclose(b.T, pos[:, joints] + np.einsum("pcij,cj->pci", rot[:, joints], robot.capsule_b),
                               atol=1e-12, rtol=0)
    single_a, single_b = robot.capsule_ends(coords[:1].T)  # one configuration
    np.testing.assert_allclose(single_a, a[:, :, :1], atol=1e-15, rtol=0)
    np.testing.assert_allclose(single_b, b[:, :, :1], atol=1e-15, rtol=0)


def test_passes_of_any_size_build_the_same_sweep(ur5, panda, monkeypatch):
    for robot in (ur5, panda):
        plan = _plan(robot, "quintic", 5, points=30)
        whole = conservative.build_sweep(robot, plan, WatchdogSettings())
        for size in (1, 7, 64):
            monkeypatch.setattr(conservative, "_chunk", lambda _robot, size=size: size)
            parts = conservative.build_sweep(robot, plan, WatchdogSettings())
            for name in FIELDS:
                np.testing.assert_allclose(getattr(parts, name), getattr(whole, name), atol=1e-14, rtol=0,
                                           err_msg=f"{robot.name} passes of {size}: {name}")
        monkeypatch.undo()


def test_passes_keep_products_small(ur5, panda):
    for robot in (ur5, panda):
        step = conservative._chunk(robot)
        assert 64 <= step <= conservative.CHUNK
        assert step * max(robot.fk_product_size, len(robot.capsules) * robot.ncoord) <= \
            conservative.SINGLE_THREAD_PRODUCT


def test_unit_coefficients_are_the_pieces_on_the_unit_interval(ur5):
    plan = _plan(ur5, "approach", 1)
    unit = plan.unit_coefficients()
    assert unit.shape == (DEGREE + 1, ur5.ncoord, len(plan.piece_start)) and unit.flags.c_contiguous
    u = np.linspace(0.0, 1.0, 7)
    for m in range(len(plan.piece_start)):
        t = plan.piece_start[m] + u * (plan.piece_end[m] - plan.piece_start[m])
        s = t - plan.piece_start[m]
        direct = sum(plan.coeffs[m, k][None, :] * s[:, None] ** k for k in range(DEGREE + 1))
        np.testing.assert_allclose(sum(unit[k, :, m][None, :] * u[:, None] ** k for k in range(DEGREE + 1)), direct,
                                   atol=1e-12, rtol=0)


def test_subdivide_and_bernstein_are_their_definitions():
    rng = np.random.default_rng(2)
    unit = rng.normal(size=(DEGREE + 1, 4, 30))
    np.testing.assert_allclose(bernstein(unit), np.einsum("ik,knm->inm", BERNSTEIN, unit), atol=1e-13, rtol=0)
    start, width = rng.uniform(0.0, 0.9, 30), rng.uniform(1e-3, 0.1, 30)
    before = unit.copy()
    shifted = subdivide(unit, start, width)
    np.testing.assert_array_equal(unit, before)  # the input is left alone
    v = np.linspace(0.0, 1.0, 9)
    for m in range(30):
        u = start[m] + width[m] * v
        want = sum(unit[k, :, m][None, :] * u[:, None] ** k for k in range(DEGREE + 1))
        got = sum(shifted[k, :, m][None, :] * v[:, None] ** k for k in range(DEGREE + 1))
        np.testing.assert_allclose(got, want, atol=1e-12, rtol=0)
    # Bernstein control values of the sub-interval contain the polynomial there (convex hull property)
    control = bernstein(shifted)
    dense = np.linspace(0.0, 1.0, 201)
    values = np.einsum("kcm,vk->vcm", shifted, dense[:, None] ** np.arange(DEGREE + 1))
    assert (values >= control.min(axis=0) - 1e-12).all() and (values <= control.max(axis=0) + 1e-12).all()


def test_make_plan_reads_tables_and_rows_alike(ur5):
    """A whole (points, joints) table is converted at once; rows of mixed kinds still row by row."""
    rng = np.random.default_rng(8)
    t = np.linspace(0.0, 2.0, 9)
    q, v, acc = rng.normal(size=(3, 9, 6))
    names = ur5.joint_names
    as_table = make_plan(ur5, names, t, q, velocities=v, accelerations=acc)
    as_lists = make_plan(ur5, names, t.tolist(), q.tolist(), velocities=v.tolist(), accelerations=acc.tolist())
    as_tuples = make_plan(ur5, names, t, tuple(map(tuple, q)), velocities=[tuple(r) for r in v],
                          accelerations=list(acc))
    for plan in (as_lists, as_tuples):
        for name in ("times", "q", "positions", "piece_start", "piece_end", "coeffs", "velocities", "accelerations"):
            np.testing.assert_array_equal(getattr(plan, name), getattr(as_table, name), err_msg=name)
    assert as_table.positions is not q and as_table.velocities is not v  # copies, not the caller's arrays
    # no point carrying any (the message's empty lists), and some carrying them
    none = make_plan(ur5, names, t, q, velocities=[[] for _ in t], accelerations=[[] for _ in t])
    assert none.velocities is None and none.accelerations is None
    np.testing.assert_array_equal(none.coeffs, make_plan(ur5, names, t, q).coeffs)
    some = make_plan(ur5, names, t, q, velocities=[list(r) if i % 2 else [] for i, r in enumerate(v)])
    assert np.isnan(some.velocities[0]).all() and np.array_equal(some.velocities[1], v[1])
    from paci_watchdog.core.errors import InputError

    with pytest.raises(InputError, match="plan point 4 has 5 positions for 6 joint names"):
        make_plan(ur5, names, t, [r[:5] if i == 4 else r for i, r in enumerate(q.tolist())])
    with pytest.raises(InputError, match="plan point 0 has 7 positions for 6 joint names"):
        make_plan(ur5, names, t, np.zeros((9, 7)))
    with pytest.raises(InputError, match="plan has 9 times but 8 position rows"):
        make_plan(ur5, names, t, q[:8])
    with pytest.raises(InputError, match="plan point 3 has a NaN or infinite position"):
        make_plan(ur5, names, t, np.where(np.arange(9)[:, None] == 3, np.inf, q))
    with pytest.raises(InputError, match="plan point 2 has a NaN or infinite value in its velocities"):
        make_plan(ur5, names, t, q, velocities=np.where(np.arange(9)[:, None] == 2, np.nan, v))
    with pytest.raises(InputError, match="plan point 5 velocities are not numeric"):
        make_plan(ur5, names, t, q, velocities=[["x"] * 6 if i == 5 else list(r) for i, r in enumerate(v)])
