"""The safety claim's stated rules, checked against truth the product does not compute.

Each test was shown to fail with one bug planted (the timing model dropping the measured lead; an
obstacle that vanishes before its first sample, in the compiled and the numpy check alike; a contact
test `< 0` instead of `<= 0`), which the rest of the suite let through:

* a robot measured ahead of its schedule keeps that lead (docs/methods.md, the timing model:
  tau(t) <= min(p_hi + (t - m), max(w0, t) + lead) + timing_tolerance): truth is a simulated
  controller that starts 0.3-0.5 s before the plan's stamp at full speed, and the exact reference
  (bench/reference.py: pinocchio FK, coal distances) running that controller;
* an obstacle never vanishes: it stands at its first sample before it and at its last after it;
  truth is the exact reference, which holds it there on its own;
* distance 0 is a collision: a sphere touching a link's cylinder, both of sizes a binary float holds
  exactly, at a pose pinocchio places exactly.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from bench import reference
from paci_watchdog.check import conservative, kernels
from paci_watchdog.check.watchdog import Watchdog
from paci_watchdog.core.model import load_robot
from paci_watchdog.core.obstacles import make_obstacle
from paci_watchdog.core.plan import make_plan
from paci_watchdog.core.settings import SessionConfig
from paci_watchdog.core.timing import Timing

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
          "wrist_3_joint"]
HOME = np.array([0.0, -0.6, 1.2, -0.6, 0.0, 0.0])
WRIST_2 = 5  # pinocchio joint index of wrist_2_joint in example-robot-data's UR5: the arm's outermost joint
PAN_SPEED = 2.0  # rad/s for the early robot (the UR5's joints go to 3.14): its wrist moves 1.4 m/s
SIZE = 0.15  # m, a person's hand or a small object: a sphere
CONFIG = SessionConfig()  # the shipped timing_tolerance (0.1 s) and min_speed_scale (0.5)


@pytest.fixture(scope="module", autouse=True)
def compiled_kernel():
    """The compiled check the node ships with must be the one judged here: fail, never skip, without it."""
    assert kernels.ready(wait=True), kernels.state()


# --------------------------------------------------------------------------------------- scenarios
def _swing(speed: float, duration: float = 3.0, start: float = -1.5,
           points: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """A pan at speed rad/s (every other joint at HOME): plan times and positions, linear segments."""
    times = np.linspace(0.0, duration, points)
    q = np.repeat(HOME[None, :], points, axis=0)
    q[:, 0] = start + speed * times
    return times, q


def _joint_origin(times: np.ndarray, q: np.ndarray, tau: float, joint: int = WRIST_2) -> np.ndarray:
    """Where pinocchio (example-robot-data's UR5, not the product's FK) has a joint at plan time tau."""
    model = reference.load_robot("ur5").model
    data = model.createData()
    full = np.array([np.interp(tau, times, q[:, k]) for k in range(q.shape[1])])
    pin.forwardKinematics(model, data, full)
    return np.array(data.oMi[joint].translation)


def _outward(point: np.ndarray) -> np.ndarray:
    """Horizontal unit vector from the base's axis through point: nothing of the arm lies beyond it."""
    radial = np.array([point[0], point[1], 0.0])
    return radial / np.linalg.norm(radial)


def _truth(times: np.ndarray, q: np.ndarray, samples: list[tuple[float, np.ndarray]], start_delay: float = 0.0,
           size: float = SIZE) -> dict:
    """The exact reference's label of one spherical obstacle against the pan (scenario format 2)."""
    data = {"robot": {"model": "ur5"},
            "plan": {"joint_names": JOINTS,
                     "points": [{"t": float(t), "positions": row.tolist()} for t, row in zip(times, q, strict=True)]},
            "obstacles": [{"id": "p", "size": {"width": size, "height": size, "depth": size},
                           "samples": [{"t": float(t), "position": [float(v) for v in p]} for t, p in samples]}],
            "execution": {"start_delay": float(start_delay), "speed_scale": 1.0}}
    return reference.label_data(data)[0]


def _obstacle(samples: list[tuple[float, np.ndarray]], size: float = SIZE):
    return make_obstacle("p", size, size, size, [t for t, _ in samples], [p for _, p in samples])


def _verdicts(dog: Watchdog, obstacle, timing: Timing | None = None) -> dict[str, tuple[bool, float | None, list]]:
    """(collision, first collision time, at-risk segments) from the compiled check and its numpy original."""
    assert dog.plan is not None
    compiled = dog.check([obstacle], timing).obstacles[0]
    numpy = conservative.check_obstacles_numpy(dog.sweep, [obstacle], timing or Timing.whole_window(dog.plan.window))[0]
    return {"compiled": (compiled.collision, compiled.first_collision_time, compiled.at_risk_segments),
            "numpy": (numpy.collision, numpy.first_collision_time, numpy.at_risk_segments)}


def _assert_flagged(found: dict, truth: dict) -> None:
    """The claim: the segment of every contact flagged, the first contact reported no later than it is."""
    assert truth["collision"], truth  # the scenario is a collision by the reference, or the test proves nothing
    for path, (collision, first, segments) in found.items():
        assert collision, f"{path}: judged clear; the exact reference has contact at {truth['first_collision_time']} s"
        assert first is not None and first <= truth["first_collision_time"], (path, first, truth)
        assert set(truth["at_risk_segments"]) <= set(segments), (path, segments, truth)


# ------------------------------------------------------------------------ a robot ahead of the stamp
@pytest.mark.parametrize("lead", [0.3, 0.4, 0.5])
@pytest.mark.parametrize("measured_at", [0.0, 0.6, 1.5, 2.4])
def test_a_robot_measured_ahead_keeps_its_lead(lead, measured_at):
    """A controller that started `lead` s before the stamp at full speed is at tau = t + lead at every wall
    time t: the timing model must hold the slab it is in as occupied then (lo <= t <= hi, live)."""
    window = (0.0, 3.0)
    step = 0.02
    slab_start = np.arange(window[0], window[1], step)
    slab_end = slab_start + step
    progress = measured_at + lead
    timing = Timing(measured_at, progress, progress, CONFIG.min_speed_scale, CONFIG.timing_tolerance, measured_at)
    lo, hi, live = timing.occupancy(slab_start, slab_end, window[0])
    wall = measured_at + np.arange(0.0, window[1] - progress, 0.005)  # until it reaches the plan's end
    tau = wall + lead  # the controller, not the model
    slab = np.searchsorted(slab_start, tau, side="right") - 1
    assert live[slab].all(), wall[~live[slab]][:3]
    late = lo[slab] > wall
    assert not late.any(), f"at {wall[late][0]:.3f} s the robot is at plan time {tau[late][0]:.3f}, judged " \
                           f"reachable only from {lo[slab][late][0]:.3f} s"
    assert (wall <= hi[slab]).all()


@pytest.fixture(scope="module")
def early_pan(ur5):
    times, q = _swing(PAN_SPEED)
    dog = Watchdog(ur5)
    dog.set_plan(make_plan(ur5, JOINTS, times, q))
    return times, q, dog


@pytest.mark.parametrize("lead", [0.3, 0.4, 0.5])
@pytest.mark.parametrize("before", [0.1, 0.5, None])
def test_a_person_where_the_early_arm_is_is_flagged(early_pan, lead, before):
    """The wrist reaches its pose of plan time 1.65 s `lead` s early, at wall time 1.65 - lead; a hand reaches
    in there at 4 m/s, stays 40 ms and leaves before the arm would arrive on schedule. Measured `before` s
    before that (None: at the stamp), the robot `lead` ahead: every check must flag it."""
    times, q, dog = early_pan
    tau_contact = 1.65
    wall_contact = tau_contact - lead
    target = _joint_origin(times, q, tau_contact)
    out = _outward(target)
    offsets = np.arange(-6, 7) * 0.05  # a predictor's 50 ms steps
    samples = [(wall_contact + s, target + out * 4.0 * max(abs(s) - 0.02, 0.0)) for s in offsets]
    truth = _truth(times, q, samples, start_delay=-lead)
    measured_at = 0.0 if before is None else wall_contact - before
    progress = measured_at + lead
    timing = Timing(measured_at, progress, progress, CONFIG.min_speed_scale, CONFIG.timing_tolerance, measured_at)
    _assert_flagged(_verdicts(dog, _obstacle(samples), timing), truth)


# ------------------------------------------------------------- an obstacle before its first sample
@pytest.fixture(scope="module")
def pan(ur5):
    times, q = _swing(1.0)
    dog = Watchdog(ur5)
    dog.set_plan(make_plan(ur5, JOINTS, times, q))
    return times, q, dog


@pytest.mark.parametrize("first_sample", [1.6, 2.0, 4.0])
def test_an_obstacle_stands_at_its_first_sample_before_it(pan, first_sample):
    """A prediction starting at `first_sample` (4.0: after the plan's window) where the wrist was at 1.0 s, then
    walking away: before its first sample it stands there, so the wrist passing at 1.0 s meets it."""
    times, q, dog = pan
    target = _joint_origin(times, q, 1.0)
    out = _outward(target)
    samples = [(first_sample, target), (first_sample + 0.5, target + 0.5 * out), (first_sample + 1.0, target + out)]
    _assert_flagged(_verdicts(dog, _obstacle(samples)), _truth(times, q, samples))


@pytest.mark.parametrize("last_sample", [0.4, -1.0])
def test_an_obstacle_stands_at_its_last_sample_after_it(pan, last_sample):
    """A prediction that walks to where the wrist will be at 1.0 s and ends there at `last_sample` (-1.0: before
    the plan's window): after its last sample it stands there, so the wrist arriving at 1.0 s meets it."""
    times, q, dog = pan
    target = _joint_origin(times, q, 1.0)
    out = _outward(target)
    samples = [(last_sample - 1.0, target + out), (last_sample - 0.5, target + 0.5 * out), (last_sample, target)]
    _assert_flagged(_verdicts(dog, _obstacle(samples)), _truth(times, q, samples))


# ------------------------------------------------------------------------------- exact tangency
# One link: a cylinder of radius 1/4 from z = 0 to z = 1, its axis 1/2 from the joint's (z): every size a
# binary float holds exactly, so "touching" is distance 0.0, not 1e-17 either way.
TANGENT_URDF = """<robot name="tangent"><link name="base"/><link name="arm"><collision>
<origin xyz="0.5 0 0.5"/><geometry><cylinder radius="0.25" length="1.0"/></geometry></collision></link>
<joint name="swing" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
<limit lower="-3" upper="3" effort="1" velocity="1"/></joint></robot>"""
RADIUS, OBSTACLE_RADIUS = 0.25, 0.25


def _pinocchio_axis(angle: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The collision cylinder's axis ends and radius at a joint angle, placed by pinocchio from the URDF."""
    model = pin.buildModelFromXML(TANGENT_URDF)
    geometry = pin.buildGeomFromUrdfString(model, TANGENT_URDF, pin.COLLISION)
    data = model.createData()
    pin.forwardKinematics(model, data, np.array([angle]))
    obj = geometry.geometryObjects[0]
    placement = data.oMi[obj.parentJoint] * obj.placement
    half = placement.rotation @ np.array([0.0, 0.0, obj.geometry.halfLength])
    return placement.translation - half, placement.translation + half, float(obj.geometry.radius)


def _surface_distance(a: np.ndarray, b: np.ndarray, radius: float, centre: np.ndarray) -> float:
    """Distance between a sphere of OBSTACLE_RADIUS at centre and the capsule a-b of radius (closed form)."""
    s = np.clip(np.dot(centre - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(centre - (a + s * (b - a))) - radius - OBSTACLE_RADIUS)


@pytest.fixture(scope="module")
def tangent_robot():
    return load_robot(urdf=TANGENT_URDF)


@pytest.mark.parametrize("centre", [(1.0, 0.0, 0.5), (0.5, -0.5, 0.25), (0.5, 0.0, 1.5), (0.5, 0.0, -0.5)],
                         ids=["side", "side-y", "top cap", "bottom cap"])
def test_a_sphere_touching_a_standing_link_is_a_collision(tangent_robot, centre):
    """The robot holds its pose; the sphere's surface touches the link's at one point: distance exactly 0."""
    a, b, radius = _pinocchio_axis(0.0)
    assert _surface_distance(a, b, radius, np.array(centre)) == 0.0  # the truth: tangent, exactly
    dog = Watchdog(tangent_robot)
    dog.set_plan(make_plan(tangent_robot, ["swing"], [0.0, 1.0], [[0.0], [0.0]]))
    obstacle = make_obstacle("touching", 2 * OBSTACLE_RADIUS, 2 * OBSTACLE_RADIUS, 2 * OBSTACLE_RADIUS, [0.0],
                             [centre])
    for path, (collision, first, segments) in _verdicts(dog, obstacle).items():
        assert collision and first is not None and first <= 0.0 and segments == [0], (path, collision, first)
    separation = dog.check([obstacle]).min_separation
    assert separation is not None and separation <= 0.0


def test_a_link_that_swings_into_tangency_is_a_collision(tangent_robot):
    """The link swings from -1/2 rad to 1/2 rad and passes 0 at 1 s, where (and only where) it touches the sphere:
    the watchdog must report a contact at or before 1 s, on a segment holding that instant."""
    centre = np.array([1.0, 0.0, 0.5])
    angles = np.linspace(-0.5, 0.5, 201)
    gaps = np.array([_surface_distance(*_pinocchio_axis(angle), centre) for angle in angles])
    assert gaps[100] == 0.0 and (np.delete(gaps, 100) > 0.0).all()  # the truth: one touch, at angle 0
    dog = Watchdog(tangent_robot)
    dog.set_plan(make_plan(tangent_robot, ["swing"], [0.0, 1.0, 2.0], [[-0.5], [0.0], [0.5]]))
    obstacle = make_obstacle("touching", 2 * OBSTACLE_RADIUS, 2 * OBSTACLE_RADIUS, 2 * OBSTACLE_RADIUS, [0.0],
                             [centre])
    for path, (collision, first, segments) in _verdicts(dog, obstacle).items():
        assert collision and first is not None and first <= 1.0, (path, collision, first)
        assert {0, 1} & set(segments), (path, segments)
