"""Built-in situations on the UR5: the paper's test cases A, B and C (section 3), D, a late controller, and E, a
person crossing in front of a reaching arm, played with the speed advice applied and without it.

Used by the demo, the plots and the tests. Pure core: numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.obstacles import ObstaclePrediction, make_obstacle
from paci_watchdog.core.plan import Plan, make_plan
from paci_watchdog.core.timing import Execution

HOME = np.array([0.0, -0.6, 1.2, -0.6, 0.0, 0.0])  # UR5: shoulder_pan, lift, elbow, wrist 1-3


@dataclass
class Situation:
    name: str
    description: str
    plan: Plan
    obstacles: list[ObstaclePrediction]
    expect_collision: bool
    execution: Execution = field(default_factory=Execution)  # how the simulated controller runs the plan
    on_schedule: bool = True  # judged as the paper does: the robot exactly on schedule (else the timing model)
    # speed advice: None off; True the simulated controller applies ~/safe_speed_scale, False it keeps full speed
    advice_applied: bool | None = None
    expect_contact: bool | None = None  # the executed motion meets the obstacle (None: not computed)


def pan_plan(robot: RobotModel, pan_from: float = -1.0, pan_to: float = 1.0, duration: float = 4.0,
             points: int = 9) -> Plan:
    """The arm swings its shoulder from pan_from to pan_to (rad) over duration seconds."""
    t = np.linspace(0.0, duration, points)
    q = np.repeat(HOME[None, :], points, axis=0)
    q[:, 0] = np.linspace(pan_from, pan_to, points)
    return make_plan(robot, list(robot.joint_names[:6]), t, q)


def forearm_point(robot: RobotModel, plan: Plan, t: float) -> np.ndarray:
    """Midpoint of the forearm (elbow to wrist 1) at plan time t."""
    _, pos = robot.joint_placements(plan.interpolate(np.array([t])))
    elbow, wrist = robot.model.getJointId("elbow_joint"), robot.model.getJointId("wrist_1_joint")
    return 0.5 * (pos[0, elbow] + pos[0, wrist])


def case_a(target: np.ndarray) -> ObstaclePrediction:
    """Case A: the obstacle stands where the arm will be: collision."""
    return make_obstacle("A", 0.3, 0.3, 0.3, [0.0, 4.0], [target, target])


def case_b(target: np.ndarray) -> ObstaclePrediction:
    """Case B: it reaches the arm's path 1.6 s after the arm passed: sweeps cross, times differ."""
    radial = target * np.array([1.0, 1.0, 0.0]) / np.linalg.norm(target[:2])
    return make_obstacle("B", 0.12, 0.12, 0.12, [2.6, 3.6], [target + 1.0 * radial, target])


def case_c(target: np.ndarray) -> ObstaclePrediction:
    """Case C: it walks a curve into the arm's path before the arm gets there: collision."""
    angles = np.linspace(np.pi, np.pi / 2, 11)
    arc = target + 0.8 * np.column_stack([1 + np.cos(angles), -np.sin(angles) + 1, np.zeros(11)])
    arc[-1] = target
    path = np.vstack([arc, target])  # then it waits there for the arm
    return make_obstacle("C", 0.3, 0.3, 0.3, np.append(np.linspace(0.5, 1.5, 11), 3.0), path)


def case_late(robot: RobotModel, plan: Plan) -> ObstaclePrediction:
    """Case D: a person steps, at 2.0 s, to where the forearm is at 1.2 s: on time the arm has
    passed, but a controller running 0.8 s late meets them."""
    target = forearm_point(robot, plan, 1.2)
    return make_obstacle("D", 0.15, 0.15, 0.15, [1.6, 2.0], [target + np.array([0.0, 0.0, 1.5]), target])


FOLDED = np.array([0.0, -1.4, 2.4, -1.0, 0.0, 0.0])  # UR5: the wrist 0.28 m out in front of the base
EXTENDED = np.array([0.0, -0.3, 0.6, -0.3, 0.0, 0.0])  # the wrist 0.78 m out
WALKWAY_X = 0.95  # m: the person walks along +y this far in front of the base (0.2 m radius: from 0.75 on)
PERSON = 0.4  # m across (a sphere: a person's torso as the demo's other situations size one)
WALK_SPEED = 1.2  # m/s
PASSES_AT = 2.7  # s: the person's centre passes y = 0 as the full-speed arm reaches into the walkway
# E is judged on schedule as A-C are (the controller runs exactly the scale it applies), with a short change time:
# this controller applies the advice on receipt, in the demo's process. Under the default timing model
# (min_speed_scale 0.5, speed_change_time 0.2 s) every moving scale is flagged for this walking person and the
# advice is 0 (stop) until they have passed: docs/advice.md, "The demo situation".
ADVICE_PARAMETERS = {"speed_advice": True, "speed_change_time": 0.05}


def reach_plan(robot: RobotModel, duration: float = 3.0, points: int = 9) -> Plan:
    """The arm reaches straight out in front of it, from FOLDED to EXTENDED over duration seconds."""
    t = np.linspace(0.0, duration, points)
    q = FOLDED + np.linspace(0.0, 1.0, points)[:, None] * (EXTENDED - FOLDED)
    return make_plan(robot, list(robot.joint_names[:6]), t, q)


def case_crossing() -> ObstaclePrediction:
    """Case E: a person walks along the walkway in front of the robot at WALK_SPEED, passing the arm's line
    (y = 0) at PASSES_AT, just as the arm at full speed reaches into the walkway: at half its speed the arm gets
    there after the person has passed (the exact reference labels both: test_situations_advice.py)."""
    times = np.array([-4.0, 20.0])
    positions = np.column_stack([np.full(2, WALKWAY_X), WALK_SPEED * (times - PASSES_AT), np.full(2, 0.15)])
    return make_obstacle("E", PERSON, PERSON, PERSON, times, positions)


def crossing_situations(robot: RobotModel) -> list[Situation]:
    """E twice: the controller applying the node's ~/safe_speed_scale, and at full speed (the advice ignored)."""
    plan, person = reach_plan(robot), case_crossing()
    what = "a person crosses in front of the reaching arm"
    return [Situation("E_speed_advice", f"{what}; the controller applies the speed advice", plan, [person], True,
                      advice_applied=True, expect_contact=False),
            Situation("E_without_advice", f"{what}; the controller keeps full speed", plan, [person], True,
                      advice_applied=False, expect_contact=True)]


def paper_situations(robot: RobotModel) -> list[Situation]:
    """The paper's three situations on one swinging UR5 plan, and one with a late controller."""
    plan = pan_plan(robot)
    target = forearm_point(robot, plan, 2.0)
    return [
        Situation("A_collision", "a person stands in the arm's path", plan, [case_a(target)], True),
        Situation("B_different_times", "a person crosses the arm's path after the arm has passed", plan,
                  [case_b(target)], False),
        Situation("C_collision_after_curve", "a person walks a curve into the arm's path", plan,
                  [case_c(target)], True),
        Situation("D_late_controller", "the controller starts 0.8 s late; a person steps where the arm "
                  "would already have passed", plan, [case_late(robot, plan)], True, Execution(start_delay=0.8),
                  on_schedule=False),
    ]
