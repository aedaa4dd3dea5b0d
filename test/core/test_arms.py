"""Every example-robot-data arm with 1-dof joints the watchdog was never tested on: the loader (joint kinds from the
URDF, continuous joints included; FK against pinocchio) and the conservative bound (every collision-geometry point,
read from the mesh files by the test's own readers or from the primitives' sizes, inside its capsule), as
test_model.py does for the UR5 and the Panda. A root that is not fixed keeps its one-line refusal.

Truth is independent of the code under test: the URDF XML parsed here, pinocchio's own FK, STL and COLLADA files
read here (COLLADA: the vertices its triangles use, in metres by its <unit>, its coordinates as given: the loader
does not apply <up_axis> either, and a file with node transforms is not read but failed).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel, load_robot
from paci_watchdog.core.plan import make_plan

from ..conftest import capsule_segments
from .test_model import read_stl

# example-robot-data name -> the arm's joints (None: all of the model's); baxter's left arm, tiago's arm
ARMS: dict[str, list[str] | None] = {
    "ur10": None, "ur3": None, "xarm7": None, "kinova": None, "z1": None, "talos_arm": None, "bravo7_no_ee": None,
    "bravo7_gripper": None,
    "baxter": ["left_s0", "left_s1", "left_e0", "left_e1", "left_w0", "left_w1", "left_w2"],
    "tiago": [f"arm_{i}_joint" for i in range(1, 8)],
}
CONTINUOUS = {"kinova": {"j2s6s200_joint_1", "j2s6s200_joint_4", "j2s6s200_joint_6"},
              "bravo7_no_ee": {"joint1", "joint4", "joint6"}, "bravo7_gripper": {"joint1", "joint4", "joint6"},
              "tiago": {"wheel_left_joint", "wheel_right_joint"}}


@pytest.fixture(scope="module", params=sorted(ARMS))
def arm(request) -> RobotModel:
    from paci_watchdog.tools.scenario import cached_robot

    return cached_robot(request.param, None, ())


def _urdf_joint_types(robot: RobotModel) -> dict[str, str]:
    root = ET.fromstring(robot.urdf_xml)
    return {j.get("name"): j.get("type") for j in root.findall("joint")}


def _arm_joints(robot: RobotModel) -> list[str]:
    return ARMS[robot.name] or list(robot.joint_names)


def test_the_arm_loads_with_one_coordinate_per_joint_and_its_urdf_joint_kinds(arm):
    types = _urdf_joint_types(arm)
    movable = [n for n, t in types.items() if t in ("revolute", "continuous", "prismatic")]
    assert sorted(arm.joint_names) == sorted(movable)
    assert arm.ncoord == len(movable)
    assert set(_arm_joints(arm)) <= set(arm.joint_names)
    continuous = {n for n in arm.joint_names if arm.continuous([n])[0]}
    assert continuous == {n for n in movable if types[n] == "continuous"} == CONTINUOUS.get(arm.name, set())


def test_batched_fk_matches_pinocchio_on_the_arm(arm):
    rng = np.random.default_rng(31)
    lo = np.where(np.isfinite(arm.coord_lower), arm.coord_lower, -2 * np.pi)
    hi = np.where(np.isfinite(arm.coord_upper), arm.coord_upper, 2 * np.pi)
    free = [n for n in arm.joint_names if n not in arm.mimic]
    idx = [arm.idx_q[n] for n in free]
    coords = arm.configurations(free, rng.uniform(lo[idx], hi[idx], size=(10, len(free))))
    a, b = capsule_segments(arm, coords)
    data = arm.model.createData()
    for k, q in enumerate(arm.to_pinocchio_q(coords)):
        pin.forwardKinematics(arm.model, data, q)
        frames = [data.oMi[int(j)] for j in arm.capsule_joint]
        np.testing.assert_allclose(a[k], [f.act(p) for f, p in zip(frames, arm.capsule_a, strict=True)], atol=1e-10)
        np.testing.assert_allclose(b[k], [f.act(p) for f, p in zip(frames, arm.capsule_b, strict=True)], atol=1e-10)


def read_dae(path: str) -> np.ndarray:
    """Vertices (V, 3) a COLLADA file's triangles / polylists use, in metres, read directly (not through assimp)."""
    root = ET.parse(path).getroot()
    ns = root.tag.split("}")[0] + "}" if root.tag.startswith("{") else ""
    if any(True for tag in ("matrix", "translate", "rotate", "scale")
           for node in root.iter(f"{ns}node") for el in node.findall(f"{ns}{tag}")
           if tag != "matrix" or np.any(np.array(el.text.split(), float) != np.eye(4).reshape(-1))):
        pytest.fail(f"{path}: node transforms, not read by this test's reader")
    unit = root.find(f"{ns}asset/{ns}unit")
    scale = float(unit.get("meter", 1.0)) if unit is not None else 1.0
    out = []
    for mesh in root.iter(f"{ns}mesh"):
        sources = {s.get("id"): np.array(s.find(f"{ns}float_array").text.split(), float).reshape(-1, 3)
                   for s in mesh.findall(f"{ns}source") if s.find(f"{ns}float_array") is not None}
        vertices = mesh.find(f"{ns}vertices")
        position = next(i.get("source").lstrip("#") for i in vertices.findall(f"{ns}input")
                        if i.get("semantic") == "POSITION")
        points = sources[position]
        for prims in [*mesh.findall(f"{ns}triangles"), *mesh.findall(f"{ns}polylist"), *mesh.findall(f"{ns}polygons")]:
            inputs = prims.findall(f"{ns}input")
            stride = max(int(i.get("offset", 0)) for i in inputs) + 1
            offset = next(int(i.get("offset", 0)) for i in inputs if i.get("semantic") == "VERTEX")
            for p in prims.findall(f"{ns}p"):
                index = np.array(p.text.split(), dtype=int)[offset::stride]
                out.append(points[index])
    if not out:
        pytest.fail(f"{path}: no triangles read")
    return np.vstack(out) * scale


def _geometry_points(obj: pin.GeometryObject) -> np.ndarray:
    """Points of one collision geometry in its own frame: the mesh file's (scaled), or on the primitive's surface
    from its size (a cylinder's rims, a sphere's surface, a box's corners)."""
    import coal

    geom = obj.geometry
    if isinstance(geom, coal.Box):
        half = np.asarray(geom.halfSide, dtype=float)
        return np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    if isinstance(geom, coal.Cylinder):
        angle = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
        rim = np.stack([geom.radius * np.cos(angle), geom.radius * np.sin(angle)], axis=1)
        return np.vstack([np.column_stack([rim, np.full(64, z)]) for z in (-geom.halfLength, geom.halfLength)])
    if isinstance(geom, coal.Sphere):
        rng = np.random.default_rng(3)
        d = rng.normal(size=(200, 3))
        return geom.radius * d / np.linalg.norm(d, axis=1, keepdims=True)
    suffix = Path(obj.meshPath).suffix.lower()
    scale = np.asarray(obj.meshScale, dtype=float)
    if suffix == ".stl":
        return read_stl(obj.meshPath) * scale
    if suffix == ".dae":
        return read_dae(obj.meshPath) * scale
    pytest.fail(f"{obj.name}: no independent reader for {suffix} meshes")


def test_every_collision_geometry_point_lies_inside_its_capsule(arm):
    geom, data = arm.collision_model, arm.model.createData()
    gdata = pin.GeometryData(geom)
    points = [_geometry_points(obj) for obj in geom.geometryObjects]
    assert len(points) == len(arm.capsules) > 0
    rng = np.random.default_rng(19)
    free = [n for n in arm.joint_names if n not in arm.mimic]
    lo = np.where(np.isfinite(arm.coord_lower), arm.coord_lower, -2 * np.pi)
    hi = np.where(np.isfinite(arm.coord_upper), arm.coord_upper, 2 * np.pi)
    idx = [arm.idx_q[n] for n in free]
    for coords in arm.configurations(free, rng.uniform(lo[idx], hi[idx], size=(3, len(free)))):
        pin.updateGeometryPlacements(arm.model, data, geom, gdata, arm.to_pinocchio_q(coords[None])[0])
        a, b = capsule_segments(arm, coords[None])
        for c, (obj, local) in enumerate(zip(geom.geometryObjects, points, strict=True)):
            world = local @ np.asarray(gdata.oMg[c].rotation).T + np.asarray(gdata.oMg[c].translation)
            d = b[0, c] - a[0, c]
            u = np.clip((world - a[0, c]) @ d / max(d @ d, 1e-18), 0, 1)
            dist = np.linalg.norm(world - (a[0, c] + u[:, None] * d), axis=1)
            assert dist.max() <= arm.capsule_radius[c] + 1e-9, obj.name
            # and the capsule is not absurdly loose: no wider than the geometry's own bounding box
            assert arm.capsule_radius[c] <= np.linalg.norm(np.ptp(local, axis=0)) + 1e-6, obj.name


def test_a_plan_on_the_arm_wraps_only_its_continuous_joints(arm):
    """The approach's start is moved by whole turns only on the URDF's continuous joints."""
    names = _arm_joints(arm)
    start = np.full(len(names), 0.1)
    target = start + 4.0  # more than pi ahead: a continuous joint starts a turn up, 4 - 2 pi from its target
    plan = make_plan(arm, names, [1.0, 2.0], [target, target], initial_positions=start, wrap_continuous=True)
    got = plan.positions_at(np.array([0.0]))[0, [arm.idx_q[n] for n in names]]
    want = np.where(arm.continuous(names), start + 2 * np.pi, start)
    np.testing.assert_allclose(got, want, atol=1e-12)


@pytest.mark.parametrize("name", ["talos", "anymal", "falcon_bravo7_no_ee"])
def test_a_robot_whose_root_is_not_fixed_is_refused_in_one_line(name):
    with pytest.raises(InputError, match=r"joint 'root_joint' has unsupported type JointModelFreeFlyer") as info:
        load_robot(name)
    assert "\n" not in str(info.value)
