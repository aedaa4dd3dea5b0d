"""Both methods on the paper's evaluation cases, and the bounds the conservative method rests on."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from paci_watchdog.check import conservative
from paci_watchdog.check.watchdog import Watchdog, WatchdogSettings, judge
from paci_watchdog.core.obstacles import make_obstacle
from paci_watchdog.core.plan import make_plan
from paci_watchdog.core.timing import Timing
from paci_watchdog.tools.situations import HOME, case_a, case_b, case_c, forearm_point, pan_plan

PAPER = WatchdogSettings(method="paper", resolution=20)
CONSERVATIVE = WatchdogSettings()


@pytest.fixture()
def pan(ur5):
    plan = pan_plan(ur5)
    return plan, forearm_point(ur5, plan, 2.0)


@pytest.mark.parametrize("settings", [PAPER, CONSERVATIVE], ids=["paper", "conservative"])
def test_case_a_spatial_and_temporal_intersection_is_a_collision(ur5, pan, settings):
    plan, target = pan
    verdict, _ = judge(ur5, plan, [case_a(target)], settings)
    hit = verdict.obstacles[0]
    assert hit.collision
    assert hit.first_collision_time <= 2.05
    assert 3 in hit.at_risk_segments or 4 in hit.at_risk_segments  # segments around t = 2 s


@pytest.mark.parametrize("settings", [PAPER, CONSERVATIVE], ids=["paper", "conservative"])
def test_case_b_crossing_at_different_times_is_not_a_collision(ur5, pan, settings):
    plan, target = pan
    verdict, _ = judge(ur5, plan, [case_b(target)], settings)
    assert not verdict.obstacles[0].collision
    if settings.method == "conservative":
        assert verdict.obstacles[0].min_separation > 0.05
    # ... while the same path at the arm's time is a collision: the verdict really is temporal
    shifted = case_b(target)
    early = make_obstacle("B-early", 0.12, 0.12, 0.12, shifted.times - 1.6, shifted.positions)
    verdict, _ = judge(ur5, plan, [early], settings)
    assert verdict.obstacles[0].collision


@pytest.mark.parametrize("settings", [PAPER, CONSERVATIVE], ids=["paper", "conservative"])
def test_case_c_collision_after_a_curve(ur5, pan, settings):
    plan, target = pan
    verdict, _ = judge(ur5, plan, [case_c(target)], settings)
    hit = verdict.obstacles[0]
    assert hit.collision
    assert hit.first_collision_time <= 2.05


def test_sweep_is_cached_per_plan_and_rechecked(ur5, pan):
    plan, target = pan
    dog = Watchdog(ur5)
    dog.set_plan(plan)
    sweep = dog.sweep
    first = dog.check([case_a(target)])
    second = dog.check([case_b(target), case_a(target)])
    assert dog.sweep is sweep
    assert first.obstacles[0].collision and second.obstacles[1].collision and not second.obstacles[0].collision
    # from 3.0 s on, executed segments no longer count: the arm has left the person standing at its
    # 2.0 s pose, but one standing where the arm is at 3.5 s is still ahead
    later = dog.check([case_a(target), case_a(forearm_point(ur5, plan, 3.5))], Timing.nominal(3.0, plan.window))
    full = first.obstacles[0].detail.colliding_slabs
    assert full[:, 1].max() < 3.0 and not later.obstacles[0].collision
    ahead = later.obstacles[1]
    # from 3.0 s on: segment 5 only by its last instant (a boundary counts in both segments, as in the labels)
    assert ahead.collision and ahead.first_collision_time >= 3.0 and set(ahead.at_risk_segments) <= {5, 6, 7}
    assert 6 in ahead.at_risk_segments and 4 not in ahead.at_risk_segments


def _point_segment_distance(points, a, b):
    d = b - a
    u = np.clip((points - a) @ d / max(d @ d, 1e-18), 0, 1)
    return np.linalg.norm(points - (a + u[:, None] * d), axis=1)


@pytest.mark.parametrize("robot_name", ["ur5", "panda"])
def test_interpolation_bound_holds_against_dense_forward_kinematics(robot_name, request):
    robot = request.getfixturevalue(robot_name)
    rng = np.random.default_rng(5)
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    q_a, q_b = rng.uniform(np.maximum(lo, -2), np.minimum(hi, 2), size=(2, robot.model.nq))
    free = [n for n in robot.joint_names if n not in robot.mimic]  # mimic followers follow their leader
    plan = make_plan(robot, free, [0.0, 0.7], np.array([q_a, q_b])[:, [robot.idx_q[n] for n in free]])
    sweep = conservative.build_sweep(robot, plan, WatchdogSettings(interpolation_tolerance=0.03))
    assert sweep.motion_bound.max() <= 0.03 + 1e-12
    motion = sweep.radius - robot.capsule_radius[None, :]
    verts = _joint_frame_vertices(robot)
    for k in range(0, len(sweep.slab_start), 3):
        dense = np.linspace(sweep.slab_start[k], sweep.slab_end[k], 25)
        mid = 0.5 * (sweep.slab_start[k] + sweep.slab_end[k])
        rot, pos = robot.joint_placements(plan.interpolate(np.concatenate([[mid], dense])))
        for c, (joint, local) in enumerate(verts):
            world = pos[:, joint, None, :] + np.einsum("pij,vj->pvi", rot[:, joint], local)
            displacement = np.linalg.norm(world[1:] - world[:1], axis=-1).max()
            assert displacement <= motion[k, c] + 1e-9


def _joint_frame_vertices(robot):
    from paci_watchdog.core.model import geometry_vertices

    return [(int(o.parentJoint), geometry_vertices(o)) for o in robot.collision_model.geometryObjects]


def test_link_inside_a_large_ellipsoid_is_a_collision(ur5, pan):
    plan, _ = pan
    huge = make_obstacle("room", 3.0, 3.0, 3.0, [0.0, 4.0], [[0.1, 0.1, 0.4], [0.1, 0.1, 0.4]])
    verdict, _ = judge(ur5, plan, [huge], CONSERVATIVE)
    assert verdict.obstacles[0].collision
    assert verdict.obstacles[0].first_collision_time == pytest.approx(0.0)
    assert verdict.obstacles[0].at_risk_segments == list(range(plan.segment_count))


def test_static_robot_is_still_checked(ur5):
    q = np.repeat(HOME[None, :], 3, axis=0)
    plan = make_plan(ur5, ur5.joint_names, [0.0, 1.0, 2.0], q)
    target = forearm_point(ur5, plan, 0.0)
    walker = make_obstacle("w", 0.2, 0.2, 0.2, [0.0, 1.5], [target + [1.5, 0, 0], target])
    verdict, _ = judge(ur5, plan, [walker], CONSERVATIVE)
    hit = verdict.obstacles[0]
    assert hit.collision and 0.5 < hit.first_collision_time < 1.5
    assert hit.at_risk_segments[0] in (0, 1)


def test_margins_turn_a_near_miss_into_a_warning(ur5, pan):
    plan, target = pan
    near = make_obstacle("near", 0.2, 0.2, 0.2, [0.0, 4.0], [target + [0, 0, 0.35]] * 2)
    base, _ = judge(ur5, plan, [near], CONSERVATIVE)
    clearance = base.obstacles[0].min_separation
    assert not base.obstacles[0].collision and clearance > 0
    margin, _ = judge(ur5, plan, [near], WatchdogSettings(safety_margin=clearance + 0.01))
    assert margin.obstacles[0].collision
    shaky, _ = judge(ur5, plan, [near], WatchdogSettings(joint_uncertainty=0.2))
    assert shaky.obstacles[0].min_separation < clearance


@pytest.mark.parametrize("shape", ["sphere", "capsule", "cylinder", "box", "ellipsoid"])
def test_primitive_geometries_get_a_containing_capsule(shape):
    import coal

    from paci_watchdog.core.model import capsule_for

    geom = {"sphere": coal.Sphere(0.1), "capsule": coal.Capsule(0.05, 0.3), "cylinder": coal.Cylinder(0.05, 0.3),
            "box": coal.Box(0.1, 0.2, 0.3), "ellipsoid": coal.Ellipsoid(0.05, 0.1, 0.2)}[shape]
    rng = np.random.default_rng(6)
    placement = pin.SE3(pin.exp3(rng.normal(size=3)), rng.normal(size=3))
    obj = pin.GeometryObject("g", 0, placement, geom)
    cap = capsule_for(obj)
    # points filling the shape (rejection sampling in its local box), then placed like the geometry
    geom.computeLocalAABB()
    lo, hi = np.asarray(geom.aabb_local.min_), np.asarray(geom.aabb_local.max_)
    inside = rng.uniform(lo, hi, size=(4000, 3))
    if shape == "sphere":
        inside = inside[np.linalg.norm(inside, axis=1) <= 0.1]
    elif shape in ("capsule", "cylinder"):
        radial = np.linalg.norm(inside[:, :2], axis=1)
        keep = (radial <= 0.05) & (np.abs(inside[:, 2]) <= 0.15)
        if shape == "capsule":
            keep |= np.linalg.norm(inside - np.clip(inside * [0, 0, 1], -0.15, 0.15), axis=1) <= 0.05
        inside = inside[keep]
    elif shape == "ellipsoid":
        inside = inside[((inside / [0.05, 0.1, 0.2]) ** 2).sum(axis=1) <= 1]
    world = inside @ np.asarray(placement.rotation).T + np.asarray(placement.translation)
    assert len(world) > 100
    assert _point_segment_distance(world, cap.a, cap.b).max() <= cap.radius + 1e-9
    if shape in ("sphere", "capsule", "cylinder"):
        assert cap.radius == pytest.approx(0.1 if shape == "sphere" else 0.05)  # exact, not the loose fit
