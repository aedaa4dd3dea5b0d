"""Scenario semantics v2 in the core, each against truth computed here independently:
controller polynomials from their boundary conditions, dense forward kinematics from pinocchio,
held and per-step-sized obstacles, and the timing model against simulated late and slow controllers."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from paci_watchdog.check.conservative import build_sweep, check_obstacle
from paci_watchdog.check.watchdog import judge
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.obstacles import make_obstacle
from paci_watchdog.core.plan import APPROACH, make_plan
from paci_watchdog.core.settings import WatchdogSettings
from paci_watchdog.core.timing import Timing

SETTINGS = WatchdogSettings()


def hermite_truth(p0, v0, a0, p1, v1, a1, duration, s):
    """The controller's segment by solving its boundary conditions (not the closed forms under test)."""
    degree = 5 if a0 is not None else (3 if v0 is not None else 1)
    rows, rhs = [], []
    for t, (p, v, a) in ((0.0, (p0, v0, a0)), (duration, (p1, v1, a1))):
        rows.append([t**k for k in range(degree + 1)])
        rhs.append(p)
        if degree >= 3:
            rows.append([k * t ** (k - 1) if k else 0.0 for k in range(degree + 1)])
            rhs.append(v)
        if degree == 5:
            rows.append([k * (k - 1) * t ** (k - 2) if k > 1 else 0.0 for k in range(degree + 1)])
            rhs.append(a)
    coeffs = np.linalg.solve(np.array(rows), np.array(rhs))  # (degree+1, J)
    return np.stack([sum(c * x**k for k, c in enumerate(coeffs)) for x in s])


def random_spline_plan(robot, rng, kind: str, points: int = 4, speed: float = 3.0):
    """A plan whose velocities are deliberately inconsistent with its positions: it overshoots."""
    joints = list(robot.joint_names[:6]) if robot.name == "ur5" else [f"panda_joint{i}" for i in range(1, 8)]
    times = np.cumsum(np.r_[0.0, rng.uniform(0.4, 1.0, points - 1)])
    pos = rng.uniform(-1.0, 1.0, (points, len(joints)))
    vel = rng.uniform(-speed, speed, (points, len(joints)))
    acc = rng.uniform(-10, 10, (points, len(joints))) if kind == "quintic" else None
    fixed = {"panda_finger_joint1": 0.02} if robot.name == "panda" else None
    plan = make_plan(robot, joints, times, pos, fixed, vel, acc)
    return plan, joints, times, pos, vel, acc


@pytest.mark.parametrize("kind", ["cubic", "quintic"])
def test_segments_follow_the_controller_polynomials_through_their_boundary_conditions(ur5, kind):
    rng = np.random.default_rng(7)
    plan, joints, times, pos, vel, acc = random_spline_plan(ur5, rng, kind)
    idx = [ur5.idx_q[n] for n in joints]
    for i in range(len(times) - 1):
        s = np.linspace(0.0, times[i + 1] - times[i], 41)
        truth = hermite_truth(pos[i], vel[i], None if acc is None else acc[i], pos[i + 1], vel[i + 1],
                              None if acc is None else acc[i + 1], times[i + 1] - times[i], s)
        got = plan.positions_at(times[i] + s)[:, idx]
        np.testing.assert_allclose(got, truth, atol=1e-9)
    # and it really leaves the hull of the waypoints (the case the linear bound missed)
    dense = plan.positions_at(np.linspace(times[0], times[-1], 2000))[:, idx]
    assert (dense.max(axis=0) > pos.max(axis=0) + 0.05).any() or (dense.min(axis=0) < pos.min(axis=0) - 0.05).any()


def test_mixed_points_choose_linear_cubic_or_quintic_by_what_both_ends_carry(ur5):
    joints = list(ur5.joint_names[:6])
    pos = np.array([[0.0] * 6, [1.0] * 6, [0.0] * 6, [1.0] * 6])
    vel = [[2.0] * 6, [0.0] * 6, None, [0.0] * 6]  # segment 0 cubic, 1 and 2 linear (an end lacks velocities)
    plan = make_plan(ur5, joints, [0.0, 1.0, 2.0, 3.0], pos, None, vel)
    mid = plan.positions_at(np.array([0.5, 1.5, 2.5]))[:, ur5.idx_q[joints[0]]]
    assert mid[1] == pytest.approx(0.5) and mid[2] == pytest.approx(0.5)
    assert mid[0] == pytest.approx(hermite_truth(0.0, 2.0, None, 1.0, 0.0, None, 1.0, [0.5])[0])
    assert mid[0] != pytest.approx(0.5)


def test_velocities_of_the_wrong_length_are_an_error_naming_the_point(ur5):
    joints = list(ur5.joint_names[:6])
    with pytest.raises(InputError, match="plan point 1 has 5 velocities for 6 joint names"):
        make_plan(ur5, joints, [0.0, 1.0], np.zeros((2, 6)), None, [[0.0] * 6, [0.0] * 5])
    with pytest.raises(InputError, match="plan point 0 has a NaN or infinite value in its accelerations"):
        make_plan(ur5, joints, [0.0, 1.0], np.zeros((2, 6)), None, [[0.0] * 6] * 2, [[np.nan] * 6, [0.0] * 6])


def _pin_capsule_points(robot, q: np.ndarray, along: int = 5) -> np.ndarray:
    """Points on every capsule axis (T, C, along, 3) at configurations q, by pinocchio's own FK."""
    data = robot.model.createData()
    lin = np.linspace(0.0, 1.0, along)
    out = np.empty((len(q), len(robot.capsules), along, 3))
    for i, qi in enumerate(robot.to_pinocchio_q(q)):
        pin.forwardKinematics(robot.model, data, qi)
        for c, cap in enumerate(robot.capsules):
            placement = data.oMi[cap.joint]
            a = placement.rotation @ cap.a + placement.translation
            b = placement.rotation @ cap.b + placement.translation
            out[i, c] = a[None, :] * (1 - lin[:, None]) + b[None, :] * lin[:, None]
    return out


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    u = np.clip(np.einsum("...i,...i", p - a, d) / np.maximum(np.einsum("...i,...i", d, d), 1e-18), 0.0, 1.0)
    return np.linalg.norm(p - (a + u[..., None] * d), axis=-1)


@pytest.mark.parametrize("kind", ["cubic", "quintic"])
@pytest.mark.parametrize("robot_name", ["ur5", "panda"])
def test_slab_capsules_contain_the_robot_all_along_the_overshooting_polynomial(robot_name, kind, request):
    robot = request.getfixturevalue(robot_name)
    rng = np.random.default_rng(11)
    plan, joints, times, pos, vel, acc = random_spline_plan(robot, rng, kind)
    sweep = build_sweep(robot, plan, SETTINGS)
    # dense truth: every 2 ms, the configurations from the boundary conditions, FK by pinocchio
    t = np.arange(times[0], times[-1], 0.002)
    q = plan.q[0][None, :].repeat(len(t), axis=0)
    idx = [robot.idx_q[n] for n in joints]
    for i in range(len(times) - 1):
        sel = (t >= times[i]) & (t <= times[i + 1])
        q[np.ix_(sel, idx)] = hermite_truth(pos[i], vel[i], None if acc is None else acc[i], pos[i + 1], vel[i + 1],
                                            None if acc is None else acc[i + 1], times[i + 1] - times[i],
                                            t[sel] - times[i])
    points = _pin_capsule_points(robot, q)  # (T, C, 5, 3)
    k = np.clip(np.searchsorted(sweep.boundaries, t, side="right") - 1, 0, len(sweep.slab_start) - 1)
    a, b = sweep.a[k][:, :, None, :], sweep.b[k][:, :, None, :]
    slack = sweep.radius[k][:, :, None] - robot.capsule_radius[None, :, None]
    distance = _segment_distance(points, a, b)
    assert (distance <= slack + 1e-9).all(), float((distance - slack).max())


def test_the_approach_from_the_start_state_is_segment_minus_one(ur5):
    joints = list(ur5.joint_names[:6])
    start = np.array([1.2, -1.0, 1.0, -1.0, 0.5, 0.0])
    pos = np.array([[0.0, -0.6, 1.2, -0.6, 0.0, 0.0], [0.3, -0.6, 1.2, -0.6, 0.0, 0.0]])
    plan = make_plan(ur5, joints, [1.5, 3.0], pos, None, [[0.0] * 6, [0.0] * 6], None, start)
    assert plan.segments == [APPROACH, 0] and plan.window == (0.0, 3.0)
    np.testing.assert_allclose(plan.positions_at(np.array([0.0]))[0, :6], start)
    # at rest at the start (velocities carried by point 0 -> cubic with zero start velocity)
    np.testing.assert_allclose(plan.positions_at(np.array([0.75]))[0, :6],
                               hermite_truth(start, np.zeros(6), None, pos[0], np.zeros(6), None, 1.5, [0.75])[0])
    # an obstacle where the wrist is 0.3 s into the approach, gone before point 0 is reached
    wrist = _pin_capsule_points(ur5, plan.positions_at(np.array([0.3])))[0, -1, 2]
    person = make_obstacle("p", 0.2, 0.2, 0.2, [0.0, 0.6, 0.7], [wrist, wrist, wrist + [0.0, 0.0, 3.0]])
    verdict, _ = judge(ur5, plan, [person])
    assert verdict.obstacles[0].collision and verdict.obstacles[0].at_risk_segments == [APPROACH]
    assert verdict.obstacles[0].first_collision_time <= 0.3
    # without the start state there is no approach: the window starts at point 0
    plain = make_plan(ur5, joints, [1.5, 3.0], pos)
    assert plain.segments == [0] and plain.window == (1.5, 3.0)


def _forearm(robot, plan, t):
    """Middle of the forearm's capsule axis at plan time t (pinocchio FK)."""
    forearm = next(i for i, c in enumerate(robot.capsules) if c.name.startswith("forearm"))
    return _pin_capsule_points(robot, plan.positions_at(np.array([t])))[0, forearm, 2]


@pytest.fixture()
def swing(ur5):
    joints = list(ur5.joint_names[:6])
    q = np.repeat(np.array([[0.0, -0.6, 1.2, -0.6, 0.0, 0.0]]), 9, axis=0)
    q[:, 0] = np.linspace(-1.0, 1.0, 9)
    return make_plan(ur5, joints, np.linspace(0.0, 4.0, 9), q)


def test_a_single_sample_is_a_standing_obstacle_held_to_the_plans_end(ur5, swing):
    target = _forearm(ur5, swing, 3.0)
    person = make_obstacle("p", 0.2, 0.2, 0.2, [0.0], [target])  # predicted now only
    verdict, _ = judge(ur5, swing, [person])
    o = verdict.obstacles[0]
    # the arm reaches it about 3 s later, long after the only sample: held, it is still there
    assert o.collision and 1.0 < o.first_collision_time < 3.0 and {5, 6} <= set(o.at_risk_segments)


def test_a_short_prediction_is_held_at_its_last_sample(ur5, swing):
    target = _forearm(ur5, swing, 3.0)
    far = target + np.array([0.0, 0.0, 1.5])
    # walking towards the arm's future path, predicted 0.3 s ahead only
    person = make_obstacle("p", 0.2, 0.2, 0.2, [0.0, 0.3], [far, target])
    assert np.allclose(person.centre(np.array([3.0]))[0], target)  # stands at its last sample from 0.3 s on
    verdict, _ = judge(ur5, swing, [person])
    assert verdict.obstacles[0].collision and verdict.obstacles[0].first_collision_time > 0.3


def test_per_step_sizes_are_interpolated_not_the_largest_everywhere(ur5, swing):
    point_early, point_late = _forearm(ur5, swing, 1.0), _forearm(ur5, swing, 3.0)
    # an obstacle on the arm's path at 1 s but tiny then, growing large only after the arm has left
    offset = np.array([0.0, 0.0, 0.45])
    person = make_obstacle("p", 0.1, 0.1, 0.1, [0.0, 1.5, 4.0], [point_early + offset] * 3,
                           extents=[[0.1, 0.1, 0.1], [0.1, 0.1, 0.1], [1.5, 1.5, 1.5]])
    verdict, _ = judge(ur5, swing, [person])
    # with its largest size everywhere it would hit the arm as it passes at 1 s
    largest = make_obstacle("p", 1.5, 1.5, 1.5, [0.0, 1.5, 4.0], [point_early + offset] * 3)
    assert judge(ur5, swing, [largest])[0].obstacles[0].first_collision_time < 1.5
    o = verdict.obstacles[0]
    assert not o.collision or o.first_collision_time > 1.5
    assert person.extents_at(np.array([2.75]))[0] == pytest.approx([0.8, 0.8, 0.8])
    del point_late


def _simulated_progress(rng, w0, w1, now):
    """A controller run: starts late, runs at a random speed profile between 0.5 and 1 of planned."""
    delay = rng.uniform(0.0, 0.6)
    t = np.linspace(w0, w0 + 3 * (w1 - w0) + delay + 1.0, 4000)
    speed = np.clip(rng.uniform(0.5, 1.0) + 0.2 * np.sin(rng.uniform(1, 5) * t), 0.5, 1.0)
    speed[t < w0 + delay] = 0.0
    tau = w0 + np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(t))])
    return t, np.minimum(tau, w1)


def test_the_timing_model_covers_late_and_slow_controllers():
    rng = np.random.default_rng(3)
    w0, w1 = 0.0, 4.0
    edges = np.linspace(w0, w1, 201)
    for _ in range(200):
        t, tau = _simulated_progress(rng, w0, w1, 0.0)
        now = rng.uniform(0.0, t[-1] * 0.5)
        p = float(np.interp(now, t, tau))
        timing = Timing(now, p - 0.01, p + 0.01, 0.5, 0.05, now)
        lo, hi, live = timing.occupancy(edges[:-1], edges[1:], w0)
        future = (t >= now) & (tau < w1)
        k = np.clip(np.searchsorted(edges, tau[future], side="right") - 1, 0, 199)
        inside = live[k] & (lo[k] <= t[future] + 1e-9) & (t[future] <= hi[k] + 1e-9)
        assert inside.all(), (now, t[future][~inside][:3], tau[future][~inside][:3])


def test_nominal_timing_is_the_plan_itself():
    edges = np.linspace(0.0, 2.0, 11)
    lo, hi, live = Timing.whole_window((0.0, 2.0)).occupancy(edges[:-1], edges[1:], 0.0)
    np.testing.assert_allclose(lo, edges[:-1])
    np.testing.assert_allclose(hi, edges[1:])
    assert live.all()
    lo, hi, live = Timing.nominal(1.05, (0.0, 2.0)).occupancy(edges[:-1], edges[1:], 0.0)
    assert live.tolist() == [False] * 5 + [True] * 5 and lo[5] == pytest.approx(1.05)


def test_a_person_the_robot_reaches_late_is_flagged_only_with_the_timing_model(ur5, swing):
    """Nominally the arm has passed when the person arrives; a robot running at half speed meets them."""
    sweep = build_sweep(ur5, swing, SETTINGS)
    target = _forearm(ur5, swing, 1.0)  # the arm is there at 1 s on time, at 2 s at half speed
    person = make_obstacle("p", 0.2, 0.2, 0.2, [2.6, 2.9], [target + [0.0, 0.0, 1.5], target])
    nominal = check_obstacle(sweep, person, Timing.nominal(0.0, swing.window))
    slow = check_obstacle(sweep, person, Timing(0.0, 0.0, 0.0, 0.5, 0.0, 0.0))
    assert not nominal.collision
    assert slow.collision and slow.first_collision_time >= 2.6 and set(slow.at_risk_segments) & {1, 2, 3}


def test_blocks_inside_a_grown_obstacle_give_the_same_verdict_as_a_closer_look(ur5, swing, monkeypatch):
    """The shortcut for robot blocks wholly inside a (grown) obstacle changes no decision."""
    from paci_watchdog.check import conservative

    person = make_obstacle("p", 0.3, 0.3, 0.3, [0.0], [_forearm(ur5, swing, 2.0)], growth_rate=0.8)
    sweep = build_sweep(ur5, swing, SETTINGS)
    timing = Timing.whole_window(swing.window)
    fast = check_obstacle(sweep, person, timing)
    assert fast.collision and len(fast.colliding_slabs)
    occupancy = (*timing.occupancy(sweep.slab_start, sweep.slab_end, 0.0),
                 *timing.occupancy(sweep.block_start, sweep.block_end, 0.0))
    assert len(conservative._rows(sweep, person, timing, occupancy).inside) > 0  # the shortcut is taken
    bounds = conservative._obstacle_bounds

    def never_inside(*args):
        frame, centre, extra, semi, inner = bounds(*args)
        return frame, centre, extra, semi, np.full_like(inner, -np.inf)

    monkeypatch.setattr(conservative, "_obstacle_bounds", never_inside)
    slow = check_obstacle(sweep, person, Timing.whole_window(swing.window))
    assert fast.at_risk_segments == slow.at_risk_segments == list(range(8))
    assert fast.first_collision_time == pytest.approx(slow.first_collision_time)
    assert fast.min_separation <= slow.min_separation


def test_centre_and_extents_in_one_pass_agree_with_the_separate_interpolations():
    rng = np.random.default_rng(5)
    for count in (1, 2, 7):
        times = np.cumsum(rng.uniform(0.05, 0.5, count))
        ob = make_obstacle("p", 0.3, 0.4, 0.5, times, rng.normal(size=(count, 3)),
                           extents=rng.uniform(0.1, 1.0, (count, 3)))
        t = np.concatenate([rng.uniform(times[0] - 1, times[-1] + 1, 50), times])
        centre, extents = ob.centre_and_extents(t)
        np.testing.assert_allclose(centre, ob.centre(t), atol=1e-12)
        np.testing.assert_allclose(extents, ob.extents_at(t), atol=1e-12)


def test_a_measured_robot_is_checked_before_its_plans_stamp_too():
    """The Jazzy controller may start moving at receipt, before a future stamp: with joint_states the
    robot's start slab counts from now; on the nominal schedule only from the window's start."""
    edges = np.linspace(0.0, 1.0, 11)
    lo, _, live = Timing(-0.5, 0.0, 0.0, 0.5, 0.1, -0.5).occupancy(edges[:-1], edges[1:], 0.0)
    assert live[0] and lo[0] == pytest.approx(-0.5)
    lo, _, _ = Timing.nominal(-0.5, (0.0, 1.0)).occupancy(edges[:-1], edges[1:], 0.0)
    assert lo[0] == pytest.approx(0.0)
