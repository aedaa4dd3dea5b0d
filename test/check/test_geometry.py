"""Pure-core geometry: Coons patches, normals, obstacle frames, growth, grid keys, segments, FK."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from paci_watchdog.check import kernels, paper
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.obstacles import make_obstacle, segment_frames
from paci_watchdog.core.plan import make_plan
from paci_watchdog.core.settings import WatchdogSettings


def _curve(points: np.ndarray, count: int, bulge: np.ndarray) -> np.ndarray:
    s = np.linspace(0, 1, count)[:, None]
    return points[0] * (1 - s) + points[1] * s + np.sin(np.pi * s) * bulge


def test_coons_patch_reproduces_its_four_curved_boundaries_exactly():
    rng = np.random.default_rng(1)
    m, n = 9, 7
    p00, p10, p01, p11 = rng.normal(size=(4, 3))
    c0 = _curve(np.array([p00, p10]), m, rng.normal(size=3))
    c1 = _curve(np.array([p01, p11]), m, rng.normal(size=3))
    d0 = _curve(np.array([p00, p01]), n, rng.normal(size=3))
    d1 = _curve(np.array([p10, p11]), n, rng.normal(size=3))
    patch = paper.coons_patch(c0, c1, d0, d1)
    assert patch.shape == (m, n, 3)
    np.testing.assert_allclose(patch[:, 0], c0, atol=1e-12)
    np.testing.assert_allclose(patch[:, -1], c1, atol=1e-12)
    np.testing.assert_allclose(patch[0, :], d0, atol=1e-12)
    np.testing.assert_allclose(patch[-1, :], d1, atol=1e-12)
    interior = patch[1:-1, 1:-1]
    bilinear = _bilinear(p00, p10, p01, p11, m, n)[1:-1, 1:-1]
    assert np.abs(interior - bilinear).max() > 1e-3  # curved boundaries really bend the interior


def _bilinear(p00, p10, p01, p11, m, n):
    u = np.linspace(0, 1, m)[:, None, None]
    v = np.linspace(0, 1, n)[None, :, None]
    return (1 - u) * (1 - v) * p00 + u * (1 - v) * p10 + (1 - u) * v * p01 + u * v * p11


def test_coons_patch_is_bilinear_for_straight_boundaries_and_batches():
    rng = np.random.default_rng(2)
    corners = rng.normal(size=(5, 4, 4))  # 5 patches, 4 corners, x y z t
    p00, p10, p01, p11 = corners[:, 0], corners[:, 1], corners[:, 2], corners[:, 3]
    m, n = 8, 8
    line = paper._lines
    patch = paper.coons_patch(line(p00, p10, m), line(p01, p11, m), line(p00, p01, n), line(p10, p11, n))
    for k in range(5):
        np.testing.assert_allclose(patch[k], _bilinear(p00[k], p10[k], p01[k], p11[k], m, n), atol=1e-12)


def test_patch_normal_is_unit_and_perpendicular_to_a_flat_patch():
    m, n = 8, 8
    p00, p10, p01, p11 = (np.array(v, float) for v in ([0, 0, 1], [1, 0, 1], [0, 2, 1], [1, 2, 1]))
    patch = _bilinear(p00, p10, p01, p11, m, n)
    normal = paper.patch_normals(patch)
    np.testing.assert_allclose(np.abs(normal), [0, 0, 1], atol=1e-12)


def test_degenerate_patch_of_a_static_link_still_has_a_unit_normal_perpendicular_to_the_link():
    line = np.array([[0.0, 0, 0], [0, 0, 1.0]])
    patch = np.broadcast_to(_curve(line, 8, np.zeros(3))[None, :, :], (8, 8, 3))
    normal = paper.patch_normals(patch)
    assert np.isclose(np.linalg.norm(normal), 1.0)
    assert abs(normal @ np.array([0, 0, 1.0])) < 1e-12


def test_obstacle_frame_straight_horizontal_path_is_gravity_aligned():
    frames = segment_frames(np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]))
    for f in frames:
        np.testing.assert_allclose(f[:, 0], [1, 0, 0])  # T
        np.testing.assert_allclose(f[:, 1], [0, 1, 0])  # N = z x T
        np.testing.assert_allclose(f[:, 2], [0, 0, 1])  # B = T x N


def test_obstacle_frame_curved_vertical_and_standing_paths():
    frames = segment_frames(np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [1, 1, 0], [1, 1, 1]]))
    np.testing.assert_allclose(frames[1][:, 0], [0, 1, 0])
    np.testing.assert_allclose(frames[1][:, 1], [-1, 0, 0])
    np.testing.assert_allclose(frames[2], frames[1])  # zero-length segment takes the earlier one
    np.testing.assert_allclose(frames[3][:, 0], [0, 0, 1])  # vertical
    np.testing.assert_allclose(frames[3][:, 1], [1, 0, 0])  # N = +x when T is vertical
    np.testing.assert_allclose(frames[3][:, 2], [0, 1, 0])  # B = T x N = z x x
    standing = segment_frames(np.array([[0.0, 0, 0], [0, 0, 0]]))
    np.testing.assert_allclose(standing[0][:, 0], [1, 0, 0])  # never moved: +x
    later = segment_frames(np.array([[0.0, 0, 0], [0, 0, 0], [0, 1, 0]]))
    np.testing.assert_allclose(later[0][:, 0], [0, 1, 0])  # no earlier motion: the later one


@pytest.mark.parametrize("jitter", [5e-10, 1e-9])
def test_a_step_up_to_a_nanometre_is_standing_as_in_the_scenario_semantics(jitter):
    """The semantics (shared tools' semantics.py: a step counts as motion when longer than 1e-9 m) give a
    jittering standing obstacle the +x frame; a 90-degree turn of an elongated ellipsoid would hide it."""
    positions = np.array([[0.0, 0, 0], [0, jitter, 0]])
    for frames in (segment_frames(positions), kernels.segment_frames(positions, 0.0)):
        np.testing.assert_allclose(frames[0][:, 0], [1, 0, 0])
    moved = np.array([[0.0, 0, 0], [0, 2e-9, 0]])
    for frames in (segment_frames(moved), kernels.segment_frames(moved, 0.0)):
        np.testing.assert_allclose(frames[0][:, 0], [0, 1, 0])


def test_roll_rotates_normal_and_binormal_about_the_tangent():
    frames = segment_frames(np.array([[0.0, 0, 0], [1, 0, 0]]), roll=np.pi / 2)
    np.testing.assert_allclose(frames[0][:, 0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(frames[0][:, 1], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(frames[0][:, 2], [0, -1, 0], atol=1e-12)


def test_growth_is_per_semi_axis_from_the_first_sample():
    ob = make_obstacle("o", 0.4, 1.0, 0.2, [1.0, 3.0], [[0, 0, 0], [1, 0, 0]], growth_rate=0.1)
    np.testing.assert_allclose(ob.growth(np.array([0.5, 1.0, 2.0, 3.0])), [0, 0, 0.1, 0.2])
    cloud = paper.obstacle_cloud(ob, WatchdogSettings(grid=0.02, time_step=0.5))
    at_3 = cloud[np.isclose(cloud[:, 3], 3.0)]
    centre = np.array([1.0, 0, 0])
    np.testing.assert_allclose(np.abs(at_3[:, 1] - centre[1]).max(), 0.2 + 0.2, atol=1e-3)  # width/2 + g
    np.testing.assert_allclose(np.abs(at_3[:, 2]).max(), 0.5 + 0.2, atol=1e-3)  # height/2 + g
    assert cloud[:, 3].min() == pytest.approx(1.0) and cloud[:, 3].max() == pytest.approx(3.0)


def test_grid_keys_round_to_the_nearest_cell_and_time_step():
    xyz = np.array([[0.0, 0, 0], [0.009, -0.009, 0.0], [0.011, 0, 0], [0.0, 0, 0]])
    t = np.array([0.0, 0.02, 0.0, 0.03])
    keys, ok = paper.grid_keys(xyz, t, 0.02, 0.05)
    assert ok.all()
    assert keys[0] == keys[1]  # same cell, same time bin
    assert keys[0] != keys[2]  # next cell
    assert keys[0] != keys[3]  # next time bin
    # the key's low _TIME_BITS hold the time bin, offset by half their range
    bins = (keys & ((1 << paper._TIME_BITS) - 1)) - (1 << (paper._TIME_BITS - 1))
    np.testing.assert_allclose(bins * 0.05, [0, 0, 0, 0.05])
    _, far = paper.grid_keys(np.array([[1e4, 0, 0]]), np.array([0.0]), 0.02, 0.05)
    assert not far[0]  # unrepresentable cells are masked, never wrapped onto others


def test_segment_at_and_remaining_segments_follow_the_pieces(ur5):
    plan = make_plan(ur5, ur5.joint_names, [0.0, 1.0, 2.0, 3.0], np.zeros((4, 6)))
    assert plan.segment_at(np.array([0.2, 1.0, 1.5, 2.999, 5.0])).tolist() == [0, 1, 1, 2, 2]
    assert plan.remaining_segments(1.5) == [1, 2] and plan.remaining_segments(9.0) == [2]


@pytest.mark.parametrize("robot_name", ["ur5", "panda"])
def test_batched_fk_matches_pinocchio(robot_name, request):
    robot = request.getfixturevalue(robot_name)
    rng = np.random.default_rng(3)
    q = rng.uniform(robot.model.lowerPositionLimit, robot.model.upperPositionLimit, size=(20, robot.model.nq))
    rot, pos = robot.joint_placements(q)
    data = robot.model.createData()
    for k in range(len(q)):
        pin.forwardKinematics(robot.model, data, q[k])
        for j in range(robot.model.njoints):
            np.testing.assert_allclose(pos[k, j], data.oMi[j].translation, atol=1e-10)
            np.testing.assert_allclose(rot[k, j], data.oMi[j].rotation, atol=1e-10)
    chain = robot.chain_points(q)
    pin.framesForwardKinematics(robot.model, data, q[-1])
    assert len(robot.links) >= 6
    lengths = np.linalg.norm(chain[:, robot.links[:, 1]] - chain[:, robot.links[:, 0]], axis=-1)
    assert (lengths > 1e-6).all()  # degenerate zero-length links are dropped
    revolute = [k for k, (_, child) in enumerate(robot.links)
                if child >= robot.model.njoints or robot.model.joints[int(child)].shortname().startswith("JointModelR")]
    rigid = lengths[:, revolute]
    np.testing.assert_allclose(rigid, rigid[:1].repeat(len(q), axis=0), atol=1e-9)  # links end at revolute joints


def test_plan_maps_joints_by_name_not_position(ur5):
    names = list(reversed(ur5.joint_names))
    positions = np.array([[0.1, 0.2, 0.3, 0.4, 0.5, 0.6], [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]])
    plan = make_plan(ur5, names, [0.0, 1.0], positions)
    assert plan.q[0, ur5.idx_q["wrist_3_joint"]] == pytest.approx(0.1)
    assert plan.q[0, ur5.idx_q["shoulder_pan_joint"]] == pytest.approx(0.6)


def test_missing_joints_take_fixed_values_or_neutral(panda):
    arm = [f"panda_joint{i}" for i in range(1, 7)]
    plan = make_plan(panda, arm, [0.0, 1.0], np.ones((2, 6)), {"panda_finger_joint1": 0.03})
    assert plan.q[0, panda.idx_q["panda_finger_joint1"]] == pytest.approx(0.03)
    assert plan.q[0, panda.idx_q["panda_finger_joint2"]] == pytest.approx(0.03)  # a mimic of finger 1
    assert plan.q[0, panda.idx_q["panda_joint7"]] == pytest.approx(0.0)


@pytest.mark.parametrize("names,times,positions,message", [
    (["shoulder_pan_joint", "nope"], [0, 1], [[0, 0], [0, 0]], "unknown joint names"),
    (["shoulder_pan_joint"], [0, 1], [[0], [0, 0]], "point 1 has 2 positions"),
    (["shoulder_pan_joint"], [0, 1], [[0], [float("nan")]], "NaN"),
    (["shoulder_pan_joint"], [0, 1], [[0], [float("inf")]], "NaN or infinite"),
    (["shoulder_pan_joint"], [0, 1, 1], [[0], [0], [0]], "increase strictly"),
    (["shoulder_pan_joint"], [1, 0], [[0], [0]], "increase strictly"),
    (["shoulder_pan_joint"], [0], [[0]], "at least 2"),
    ([], [0, 1], [[], []], "no joint names"),
    (["shoulder_pan_joint", "shoulder_pan_joint"], [0, 1], [[0, 0], [0, 0]], "duplicate"),
    (["shoulder_pan_joint"], [0, float("nan")], [[0], [0]], "not finite"),
])
def test_bad_plans_are_rejected_with_a_message_naming_the_problem(ur5, names, times, positions, message):
    with pytest.raises(InputError, match=message):
        make_plan(ur5, names, times, positions)


@pytest.mark.parametrize("kwargs,message", [
    ({"width": 0.0}, "width"), ({"height": -1.0}, "height"), ({"depth": float("nan")}, "depth"),
    ({"growth_rate": -0.1}, "growth_rate"), ({"times": [0.0, 0.0]}, "increase"),
    ({"positions": [[0, 0, 0], [0, float("nan"), 0]]}, "NaN"), ({"times": [], "positions": []}, "no samples"),
])
def test_bad_obstacles_are_rejected(kwargs, message):
    args = {"obstacle_id": "o", "width": 0.4, "height": 1.0, "depth": 0.3, "times": [0.0, 1.0],
            "positions": [[0, 0, 0], [1, 0, 0]]}
    args.update(kwargs)
    with pytest.raises(InputError, match=message):
        make_obstacle(**args)
