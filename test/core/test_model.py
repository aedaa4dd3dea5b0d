"""Robot model: coordinates (continuous, mimic, derivative map), FK against pinocchio, motion bounds, capsules.

The synthetic URDFs in test/urdf cover what the example robots do not: prismatic chains, unaligned axes,
mimic joints and continuous joints. Truth is always independent of the code under test: pinocchio's own FK,
dense FK over random configuration pairs, and mesh vertices read straight from the mesh files.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel, load_robot
from paci_watchdog.core.plan import make_plan

from ..conftest import capsule_segments

URDF = Path(__file__).resolve().parents[1] / "urdf"
FIXTURES = ["prismatic_chain", "unaligned", "mimic", "continuous"]


@pytest.fixture(scope="module", params=FIXTURES)
def synthetic(request) -> RobotModel:
    return load_robot(urdf=str(URDF / f"{request.param}.urdf"))


def _fixture(name: str) -> RobotModel:
    return load_robot(urdf=str(URDF / f"{name}.urdf"))


@pytest.fixture(params=FIXTURES + ["ur5", "panda"])
def any_robot(request) -> RobotModel:
    if request.param in ("ur5", "panda"):
        return request.getfixturevalue(request.param)
    return _fixture(request.param)


def _random_coords(robot: RobotModel, rng: np.random.Generator, count: int, beyond: float = 0.5) -> np.ndarray:
    """Consistent coordinates (mimic followers follow) up to `beyond` outside the limits; continuous in +-2pi."""
    lo = np.where(np.isfinite(robot.coord_lower), robot.coord_lower - beyond, -2 * np.pi)
    hi = np.where(np.isfinite(robot.coord_upper), robot.coord_upper + beyond, 2 * np.pi)
    free = [n for n in robot.joint_names if n not in robot.mimic]
    idx = [robot.idx_q[n] for n in free]
    return robot.configurations(free, rng.uniform(lo[idx], hi[idx], size=(count, len(free))))


# ------------------------------------------------------------------ loading
@pytest.mark.parametrize("name,ncoord,nq,kinds", [
    ("prismatic_chain", 5, 5, "PRPRP"),
    ("unaligned", 4, 4, "RPRR"),
    ("mimic", 5, 5, "RRRPP"),
    ("continuous", 5, 9, "CCRCC"),
])
def test_each_synthetic_urdf_loads_with_one_coordinate_per_joint(name, ncoord, nq, kinds):
    robot = _fixture(name)
    assert robot.ncoord == ncoord and robot.model.nq == nq
    assert sorted(robot.idx_q.values()) == list(range(ncoord))
    assert robot.joint_q_index.tolist() == [robot.idx_q[n] for n in robot.joint_names]
    assert robot.neutral.shape == (ncoord,)
    assert robot.joint_is_prismatic.tolist() == [k == "P" for k in kinds]
    assert robot.joint_is_continuous.tolist() == [k == "C" for k in kinds]
    assert len(robot.capsules) == len(robot.collision_model.geometryObjects)
    assert robot.capsule_reach_for(robot.neutral, robot.neutral).shape == (robot.model.njoints, len(robot.capsules))


def test_unaligned_axes_really_are_unaligned():
    robot = _fixture("unaligned")
    shorts = [robot.model.joints[i].shortname() for i in range(1, robot.model.njoints)]
    assert shorts == ["JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned",
                      "JointModelRevoluteUnaligned", "JointModelRevoluteUnaligned"]


def test_pinocchio_mimic_joints_are_refused_with_a_hint(panda):
    model = pin.buildModelFromXML(panda.urdf_xml, mimic=True)  # (pinocchio cannot build mimic chains)
    with pytest.raises(InputError, match="mimic=True"):
        RobotModel(model, None, "panda-mimic")


def test_a_robot_whose_loader_edits_its_collision_model_still_loads():
    """example-robot-data's panda_collision loader replaces each cylinder and its two end spheres from the URDF
    with one capsule, by design: fewer geometries than <collision> elements is the loader's model, not a URDF
    the parser could not read (that check is for URDFs loaded here: test_fail_safe_scope)."""
    robot = load_robot("panda_collision")
    assert len(robot.capsules) == len(robot.collision_model.geometryObjects) == 19
    assert len(robot.collision_model.geometryObjects) < robot.urdf_xml.count("<collision")


# ---------------------------------------------------------------------- FK
def test_batched_fk_matches_pinocchio_on_random_coordinates(any_robot):
    robot = any_robot
    rng = np.random.default_rng(11)
    coords = _random_coords(robot, rng, 25)
    q = robot.to_pinocchio_q(coords)
    assert q.shape == (25, robot.model.nq)
    rot, pos = robot.joint_placements(coords)
    a, b = capsule_segments(robot, coords)
    data = robot.model.createData()
    for k in range(len(q)):
        pin.forwardKinematics(robot.model, data, q[k])
        np.testing.assert_allclose(pos[k], [data.oMi[j].translation for j in range(robot.model.njoints)], atol=1e-10)
        np.testing.assert_allclose(rot[k], [data.oMi[j].rotation for j in range(robot.model.njoints)], atol=1e-10)
        frames = [data.oMi[int(j)] for j in robot.capsule_joint]
        np.testing.assert_allclose(a[k], [f.act(p) for f, p in zip(frames, robot.capsule_a, strict=True)], atol=1e-10)
        np.testing.assert_allclose(b[k], [f.act(p) for f, p in zip(frames, robot.capsule_b, strict=True)], atol=1e-10)


def test_to_pinocchio_q_is_the_identity_without_continuous_joints(ur5, panda):
    rng = np.random.default_rng(12)
    for robot in (ur5, panda):
        coords = rng.normal(size=(4, robot.ncoord))
        np.testing.assert_array_equal(robot.to_pinocchio_q(coords), coords)
        np.testing.assert_array_equal(robot.neutral, pin.neutral(robot.model))


def test_continuous_joints_are_cos_sin_in_pinocchio_and_wrap_in_fk():
    robot = _fixture("continuous")
    angles = np.array([[0.3, -2.0, 0.5, 3.5, -7.0]])
    q = robot.to_pinocchio_q(angles)[0]
    iq = robot.model.joints[robot.model.getJointId("spin_y")].idx_q
    np.testing.assert_allclose(q[iq:iq + 2], [np.cos(3.5), np.sin(3.5)])
    np.testing.assert_allclose(robot.to_pinocchio_q(robot.neutral[None])[0], pin.neutral(robot.model))
    assert np.isinf(robot.coord_lower[robot.joint_is_continuous]).all()
    # a turn by 2 pi is the same pose; the coordinate itself is never wrapped
    continuous = np.zeros(robot.ncoord, dtype=bool)
    continuous[robot.joint_q_index] = robot.joint_is_continuous
    turned = angles + 2 * np.pi * continuous
    np.testing.assert_allclose(robot.joint_placements(turned)[1], robot.joint_placements(angles)[1], atol=1e-12)
    names = ["spin_z", "spin_x", "bend", "spin_y", "spin_skew"]
    plan = make_plan(robot, names, [0.0, 1.0], [[3.0, 3.0, 0.3, 3.0, 3.0], [3.4, 3.4, 0.3, 3.4, 3.4]])
    assert plan.q[:, robot.idx_q["spin_z"]].tolist() == [3.0, 3.4]
    mid = plan.interpolate(np.array([0.5]))
    assert mid[0, robot.idx_q["spin_z"]] == pytest.approx(3.2)  # through pi, not the long way round


def test_wrong_coordinate_width_is_an_error_not_a_guess():
    robot = _fixture("continuous")
    with pytest.raises(InputError, match=r"expected \(points, 5\)"):
        robot.joint_placements(pin.neutral(robot.model)[None])


# -------------------------------------------------------------------- mimic
def test_mimic_followers_follow_their_leader_and_chains_compose():
    robot = _fixture("mimic")
    q = robot.configurations(["shoulder", "finger_left"], np.array([[0.4, 0.03], [-1.0, 0.01]]))
    elbow = -0.5 * q[:, robot.idx_q["shoulder"]] + 0.1
    np.testing.assert_allclose(q[:, robot.idx_q["elbow"]], elbow)
    np.testing.assert_allclose(q[:, robot.idx_q["wrist"]], 4.0 * elbow - 0.3)  # wrist mimics elbow
    np.testing.assert_allclose(q[:, robot.idx_q["finger_right"]], [0.03, 0.01])
    np.testing.assert_allclose(robot.neutral[robot.idx_q["elbow"]], 0.1)  # neutral respects the offset
    assert robot.mimic["wrist"].leader == "shoulder"
    # fingers open symmetrically about the palm
    _, pos = robot.joint_placements(q)
    palm = pos[:, robot.model.getJointId("wrist")]
    left, right = pos[:, robot.model.getJointId("finger_left")], pos[:, robot.model.getJointId("finger_right")]
    np.testing.assert_allclose(np.linalg.norm(left - right, axis=1), [0.06, 0.02], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(left - palm, axis=1), np.linalg.norm(right - palm, axis=1))


def test_a_follower_value_is_accepted_only_if_it_agrees_with_its_leader():
    robot = _fixture("mimic")
    ok = robot.configurations(["shoulder", "elbow"], np.array([[0.4, -0.1]]))
    assert ok[0, robot.idx_q["elbow"]] == pytest.approx(-0.1)
    with pytest.raises(InputError, match=r"'elbow' mimics 'shoulder'.*plan gives"):
        robot.configurations(["shoulder", "elbow"], np.array([[0.4, 0.0]]))
    with pytest.raises(InputError, match=r"'finger_right' mimics 'finger_left'.*fixed_joints gives"):
        robot.configurations(["shoulder"], np.array([[0.4]]), {"finger_left": 0.02, "finger_right": 0.03})
    with pytest.raises(InputError, match="'finger_right' mimics 'finger_left'"):  # leader at neutral 0
        robot.configurations(["shoulder"], np.array([[0.4]]), {"finger_right": 0.02})
    both = robot.configurations(["shoulder"], np.array([[0.4]]), {"finger_left": 0.02, "finger_right": 0.02})
    assert both[0, robot.idx_q["finger_right"]] == pytest.approx(0.02)


def test_panda_finger_2_mimics_finger_1_and_the_corpus_fixed_joints_still_load(panda):
    assert panda.mimic["panda_finger_joint2"].leader == "panda_finger_joint1"
    arm = [f"panda_joint{i}" for i in range(1, 8)]
    fixed = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
    plan = make_plan(panda, arm, [0.0, 1.0], np.zeros((2, 7)), fixed)
    assert plan.q[0, panda.idx_q["panda_finger_joint2"]] == pytest.approx(0.02)
    with pytest.raises(InputError, match=r"panda_finger_joint2.*panda_finger_joint1"):
        make_plan(panda, arm, [0.0, 1.0], np.zeros((2, 7)), {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.0})


def test_derivative_map_is_linear_and_matches_differences_of_positions():
    robot = _fixture("mimic")
    rng = np.random.default_rng(13)
    names = ["finger_left", "shoulder"]
    fixed = {"finger_left": 0.02}
    x0, x1 = rng.normal(size=(2, 6, 2))
    rate = robot.configurations(names, x1 - x0, fixed, derivative=True)
    np.testing.assert_allclose(rate, robot.configurations(names, x1, fixed) - robot.configurations(names, x0, fixed),
                               atol=1e-12)
    only_arm = robot.configurations(["shoulder"], np.array([[2.0]]), fixed, derivative=True)[0]
    assert only_arm[robot.idx_q["finger_left"]] == 0.0  # a fixed joint does not move
    assert only_arm[robot.idx_q["elbow"]] == pytest.approx(-1.0)  # multiplier, no offset
    assert only_arm[robot.idx_q["wrist"]] == pytest.approx(-4.0)  # 4 * (-0.5) * 2
    with pytest.raises(InputError, match="'elbow' mimics 'shoulder'"):
        robot.configurations(["shoulder", "elbow"], np.array([[2.0, 0.9]]), derivative=True)
    np.testing.assert_array_equal(robot.configurations([], np.zeros((1, 0)), derivative=True), 0.0)


# ------------------------------------------------------------- motion bound
def _body_points(robot: RobotModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Capsule endpoints plus points on each capsule's surface, in its joint frame: (C, V, 3)."""
    u = rng.uniform(0, 1, size=(len(robot.capsules), 30, 1))
    n = rng.normal(size=(len(robot.capsules), 30, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    a, b = robot.capsule_a[:, None], robot.capsule_b[:, None]
    surface = a + u * (b - a) + robot.capsule_radius[:, None, None] * n
    return np.concatenate([a, b, surface], axis=1)


def _max_displacement_excess(robot: RobotModel, q_a: np.ndarray, q_b: np.ndarray, reach: np.ndarray) -> float:
    """Largest (displacement - bound) over all pairs and body points; <= 0 when the bound holds."""
    rng = np.random.default_rng(14)
    local = _body_points(robot, rng)  # (C, V, 3)
    joints = robot.capsule_joint
    worlds = []
    for q in (q_a, q_b):
        rot, pos = robot.joint_placements(q)
        worlds.append(pos[:, joints, None, :] + np.einsum("pcij,cvj->pcvi", rot[:, joints], local))
    displacement = np.linalg.norm(worlds[1] - worlds[0], axis=-1).max(axis=-1)  # (P, C)
    bound = np.abs(q_b - q_a)[:, robot.joint_q_index] @ reach[1:]  # (P, C)
    return float((displacement - bound).max())


def _pairs_in_box(rng, lo, hi, count):
    return rng.uniform(lo, hi, size=(count, len(lo))), rng.uniform(lo, hi, size=(count, len(lo)))


def test_prismatic_travel_is_bounded_by_the_plans_own_range_beyond_the_limits():
    robot = _fixture("prismatic_chain")
    rng = np.random.default_rng(15)
    lo = np.array([-0.4, -3.0, -0.5, -1.5, -0.3])  # every prismatic joint well outside [lower, upper]
    hi = np.array([1.2, 3.0, 0.9, 1.5, 0.6])
    q_a, q_b = _pairs_in_box(rng, lo, hi, 400)
    # pairs at the corners as well: the extremes of the travel
    corners = rng.integers(0, 2, size=(200, 5)).astype(bool)
    q_a = np.vstack([q_a, np.where(corners, hi, lo)])
    q_b = np.vstack([q_b, np.where(rng.permutation(corners), hi, lo)])
    assert _max_displacement_excess(robot, q_a, q_b, robot.capsule_reach_for(lo, hi)) <= 1e-9
    # the limits-based reach is no bound there: the plan's range matters
    limits = robot.capsule_reach_for(robot.coord_lower, robot.coord_upper)
    assert _max_displacement_excess(robot, q_a, q_b, limits) > 0.01


def test_prismatic_joints_with_infinite_limits_are_bounded_by_the_plan_and_an_infinite_range_is_refused():
    base = _fixture("prismatic_chain")
    model = base.model.copy()
    model.lowerPositionLimit[:] = -np.inf
    model.upperPositionLimit[:] = np.inf
    robot = RobotModel(model, base.collision_model, "unbounded", urdf_xml=base.urdf_xml)
    rng = np.random.default_rng(16)
    lo, hi = np.array([0.2, -1.0, 0.4, -0.5, -0.2]), np.array([0.9, 2.0, 1.5, 1.0, 0.4])
    q_a, q_b = _pairs_in_box(rng, lo, hi, 400)
    assert _max_displacement_excess(robot, q_a, q_b, robot.capsule_reach_for(lo, hi)) <= 1e-9
    with pytest.raises(InputError, match="prismatic joint 'telescope'"):
        robot.capsule_reach_for(np.where(np.arange(5) == 2, -np.inf, lo), hi)
    robot.capsule_reach_for(np.where(np.arange(5) == 1, -np.inf, lo), hi)  # revolute ranges do not matter


def test_the_reach_bound_holds_on_every_robot(any_robot):
    robot = any_robot
    rng = np.random.default_rng(17)
    coords = _random_coords(robot, rng, 600)
    q_a, q_b = coords[:300], coords[300:]
    lo, hi = coords.min(axis=0), coords.max(axis=0)
    assert _max_displacement_excess(robot, q_a, q_b, robot.capsule_reach_for(lo, hi)) <= 1e-9
    # and small steps (as in a slab) too: the bound is about the straight line between the two
    q_c = q_a + 0.05 * (q_b - q_a)
    assert _max_displacement_excess(robot, q_a, q_c, robot.capsule_reach_for(lo, hi)) <= 1e-9


def test_uncertainty_radius_weighs_prismatic_rows_in_metres(panda):
    robot = _fixture("prismatic_chain")
    lo, hi = np.array([0.0, -1.0, 0.0, -1.0, 0.0]), np.array([0.3, 1.0, 0.25, 1.0, 0.1])
    reach = robot.capsule_reach_for(lo, hi)
    slider = len(robot.capsules) - 1  # on 'plunge', below all five joints
    only_m = robot.uncertainty_radius(reach, 0.0, 0.01)
    assert only_m[slider] == pytest.approx(0.03)  # three prismatic joints, 1 cm each
    only_rad = robot.uncertainty_radius(reach[1:], 0.1, 0.0)
    np.testing.assert_allclose(only_rad, 0.1 * reach[1:][~robot.joint_is_prismatic].sum(axis=0))
    assert only_m[0] == 0.0 and only_rad[0] == 0.0  # the base does not move
    # against dense FK: coordinates off by at most sigma move each capsule point by at most the radius
    sigma_rad, sigma_m = 0.02, 0.005
    sigma = np.empty(robot.ncoord)
    sigma[robot.joint_q_index] = np.where(robot.joint_is_prismatic, sigma_m, sigma_rad)
    wide = robot.capsule_reach_for(lo - sigma, hi + sigma)
    rng = np.random.default_rng(18)
    q = rng.uniform(lo, hi, size=(500, 5))
    off = q + rng.choice([-1.0, 1.0], size=q.shape) * sigma
    radius = robot.uncertainty_radius(wide, sigma_rad, sigma_m)
    assert _max_displacement_excess(robot, q, off, wide) <= 1e-9
    local = _body_points(robot, rng)
    moved = [pos[:, robot.capsule_joint, None] + np.einsum("pcij,cvj->pcvi", rot[:, robot.capsule_joint], local)
             for rot, pos in (robot.joint_placements(q), robot.joint_placements(off))]
    assert (np.linalg.norm(moved[1] - moved[0], axis=-1).max(axis=(0, 2)) <= radius + 1e-9).all()
    assert panda.joint_is_prismatic.tolist() == [False] * 7 + [True, True]


def test_uncertainty_of_a_mimic_follower_scales_with_its_multiplier():
    robot = _fixture("mimic")
    reach = robot.capsule_reach_for(robot.neutral - 1, robot.neutral + 1)
    tip = [c.name for c in robot.capsules].index("tip_0")
    shoulder, elbow, wrist = (robot.model.getJointId(n) for n in ("shoulder", "elbow", "wrist"))
    assert robot.mimic["wrist"].multiplier == pytest.approx(-2.0)  # 4 * -0.5
    expected = 0.1 * (reach[shoulder, tip] + reach[elbow, tip] + 2.0 * reach[wrist, tip])  # |m| = 0.5 and 2
    assert robot.uncertainty_radius(reach, 0.1, 0.0)[tip] == pytest.approx(expected)


# --------------------------------------------------------- capsule containment
def read_stl(path: str) -> np.ndarray:
    """Vertices (3F, 3) of a binary or ASCII STL file, read directly (independent of assimp/coal)."""
    data = Path(path).read_bytes()
    if len(data) >= 84:
        count = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
        if len(data) == 84 + 50 * count:
            record = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
            return np.frombuffer(data, dtype=record, count=count, offset=84)["v"].reshape(-1, 3).astype(float)
    text = data.decode("ascii", errors="replace")
    number = r"([-+0-9.eE]+)"
    found = re.findall(rf"vertex\s+{number}\s+{number}\s+{number}", text)
    if not found:
        raise ValueError(f"{path}: neither binary STL nor ASCII STL with vertices")
    return np.array(found, dtype=float)


def test_stl_reader_reads_binary_and_ascii_alike(tmp_path):
    tri = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 0], [0, 1, 0], [0, 0, 1.5]]], dtype=np.float32)
    record = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    rows = np.zeros(2, dtype=record)
    rows["v"] = tri
    (tmp_path / "b.stl").write_bytes(b"solid looks ascii but is binary".ljust(80) + np.uint32(2).tobytes()
                                     + rows.tobytes())
    facets = "".join("facet normal 0 0 1\n outer loop\n" + "".join(f"  vertex {x} {y} {z}\n" for x, y, z in t)
                     + " endloop\nendfacet\n" for t in tri)
    (tmp_path / "a.stl").write_text(f"solid t\n{facets}endsolid t\n")
    np.testing.assert_array_equal(read_stl(str(tmp_path / "b.stl")), tri.reshape(-1, 3))
    np.testing.assert_array_equal(read_stl(str(tmp_path / "a.stl")), tri.reshape(-1, 3))


def _geometry_points(obj: pin.GeometryObject) -> np.ndarray:
    """Points of one geometry in its own frame, from the mesh file (scaled) or the primitive's size."""
    import coal

    geom = obj.geometry
    if isinstance(geom, coal.Box):
        half = np.asarray(geom.halfSide, dtype=float)
        return np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    suffix = Path(obj.meshPath).suffix.lower()
    if suffix != ".stl":
        pytest.fail(f"{obj.name}: no independent reader for {suffix} meshes")
    return read_stl(obj.meshPath) * np.asarray(obj.meshScale, dtype=float)


@pytest.mark.parametrize("robot_name", ["ur5", "panda"])
def test_every_mesh_file_vertex_lies_inside_its_capsule(robot_name, request):
    robot = request.getfixturevalue(robot_name)
    geom, data = robot.collision_model, robot.model.createData()
    gdata = pin.GeometryData(geom)
    points = [_geometry_points(obj) for obj in geom.geometryObjects]
    assert sum(len(p) for p in points) > 1000  # the meshes really were read
    rng = np.random.default_rng(19)
    for coords in _random_coords(robot, rng, 5, beyond=0.0):
        pin.updateGeometryPlacements(robot.model, data, geom, gdata, robot.to_pinocchio_q(coords[None])[0])
        a, b = capsule_segments(robot, coords[None])
        for c, (obj, local) in enumerate(zip(geom.geometryObjects, points, strict=True)):
            world = local @ np.asarray(gdata.oMg[c].rotation).T + np.asarray(gdata.oMg[c].translation)
            d = b[0, c] - a[0, c]
            u = np.clip((world - a[0, c]) @ d / max(d @ d, 1e-18), 0, 1)
            dist = np.linalg.norm(world - (a[0, c] + u[:, None] * d), axis=1)
            assert dist.max() <= robot.capsule_radius[c] + 1e-9, obj.name
            assert robot.capsule_radius[c] < 0.2  # and the capsule is not absurdly loose
