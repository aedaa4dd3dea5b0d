"""The safety claim at the session: a controller running ahead of the plan's stamp, followed by /joint_states.

Truth is the exact reference (bench/reference.py: pinocchio FK, coal distances) running the same controller,
not the product. With the timing model dropping the measured lead (the robot judged on schedule although
joint_states show it 0.3-0.5 s ahead) every judgement of this test said "clear".
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from sensor_msgs.msg import JointState

from bench import reference
from paci_watchdog.check import kernels
from paci_watchdog.core.obstacles import make_obstacle
from paci_watchdog.core.plan import make_plan
from paci_watchdog.ros.build import obstacles_to_markers, plan_to_msg, to_stamp
from paci_watchdog.ros.decode import Edge
from paci_watchdog.session.session import WARN, Judgement, SessionConfig, WatchdogSession

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
          "wrist_3_joint"]
HOME = np.array([0.0, -0.6, 1.2, -0.6, 0.0, 0.0])
WRIST_2 = 5  # pinocchio joint index of wrist_2_joint in example-robot-data's UR5
SIZE = 0.15  # m: a hand, a sphere
T0 = 1_800_000_000 * 1_000_000_000  # the plan's header.stamp (ns)
STEP = 0.02  # s between joint_states (and judgements)
PREDICTION_EVERY = 5  # joint_states steps between predictions: a 10 Hz predictor
TIMES = np.linspace(0.0, 3.0, 7)  # the plan: a 2 rad/s pan, every other joint at HOME
Q = np.column_stack([-1.5 + 2.0 * TIMES, np.repeat(HOME[None, 1:], len(TIMES), axis=0)])


def _ns(t: float) -> int:
    return T0 + round(t * 1e9)


class EarlyCell:
    """A session, the pan and a controller that starts it on receipt, `lead` s before its stamp, at full
    speed; the messages as the node's edge decodes and feeds them."""

    def __init__(self, robot, lead: float, obstacle_samples: list[tuple[float, np.ndarray]]) -> None:
        self.times, self.q = TIMES, Q
        self.lead, self.samples = lead, obstacle_samples
        self.plan = make_plan(robot, JOINTS, self.times, self.q)
        self.obstacle = make_obstacle("hand", SIZE, SIZE, SIZE, [t for t, _ in obstacle_samples],
                                      [p for _, p in obstacle_samples])
        self.session = WatchdogSession(robot, SessionConfig(uncertainty_growth_rate=0.0))
        self.edge = Edge(self.session)  # the messages decoded as the node decodes them, fed to the session

    def tau(self, t: float) -> float:
        """The controller: plan time at wall time t (plan clock)."""
        return float(np.clip(t + self.lead, 0.0, self.times[-1]))

    def joint_states(self, t: float) -> JointState:
        msg = JointState(name=list(JOINTS), position=[float(np.interp(self.tau(t), self.times, self.q[:, k]))
                                                      for k in range(len(JOINTS))])
        msg.header.stamp = to_stamp(_ns(t))
        return msg

    def run(self, until: float) -> list[tuple[float, Judgement]]:
        """The plan arrives (and the robot starts) at -lead; joint_states and a judgement every STEP, the same
        prediction again every PREDICTION_EVERY steps."""
        start = -self.lead
        self.edge.on_joint_states(self.joint_states(start), _ns(start))
        self.edge.on_obstacles(obstacles_to_markers([self.obstacle], T0), _ns(start))
        self.edge.on_plan(plan_to_msg(self.plan, T0), _ns(start))
        judged = []
        for i, t in enumerate(np.arange(start + STEP, until, STEP)):
            self.edge.on_joint_states(self.joint_states(t), _ns(t))
            if i % PREDICTION_EVERY == PREDICTION_EVERY - 1:
                self.edge.on_obstacles(obstacles_to_markers([self.obstacle], T0), _ns(t))
            judged.append((float(t), self.session.judge(_ns(t))))
        return judged

    def truth(self) -> dict:
        data = {"robot": {"model": "ur5"},
                "plan": {"joint_names": JOINTS, "points": [{"t": float(t), "positions": row.tolist()}
                                                           for t, row in zip(self.times, self.q, strict=True)]},
                "obstacles": [{"id": "hand", "size": {"width": SIZE, "height": SIZE, "depth": SIZE},
                               "samples": [{"t": float(t), "position": [float(v) for v in p]}
                                           for t, p in self.samples]}],
                "execution": {"start_delay": -self.lead, "speed_scale": 1.0}}
        return reference.label_data(data)[0]


def _wrist(tau: float) -> np.ndarray:
    """pinocchio's wrist_2 origin at plan time tau (example-robot-data's UR5, not the product's FK)."""
    model = reference.load_robot("ur5").model
    data = model.createData()
    pin.forwardKinematics(model, data, np.array([np.interp(tau, TIMES, Q[:, k]) for k in range(Q.shape[1])]))
    return np.array(data.oMi[WRIST_2].translation)


def _early_hand(robot, lead: float) -> tuple[EarlyCell, dict]:
    """The wrist reaches its pose of plan time 1.65 s `lead` s early; a hand reaches in there at 4 m/s, stays
    40 ms and is gone before the arm would arrive on schedule. The cell, and the reference's label."""
    contact = 1.65 - lead
    target = _wrist(1.65)
    out = np.array([target[0], target[1], 0.0]) / np.linalg.norm(target[:2])  # nothing of the arm is beyond it
    samples = [(contact + s, target + out * 4.0 * max(abs(s) - 0.02, 0.0)) for s in np.arange(-6, 7) * 0.05]
    cell = EarlyCell(robot, lead, samples)
    truth = cell.truth()
    assert truth["collision"], truth  # a collision by the reference, or the test proves nothing
    return cell, truth


def _assert_every_judgement_warns(judged: list[tuple[float, Judgement]], truth: dict) -> None:
    assert judged
    for t, j in judged:
        assert j.level == WARN, f"at {t:.2f} s, {truth['first_collision_time'] - t:.2f} s before contact: {j}"
        assert t + j.time_to_collision <= truth["first_collision_time"] + 1e-9, (t, j, truth)
        assert set(truth["at_risk_segments"]) <= set(j.at_risk_segments), (t, j, truth)
        assert j.values["timing"] == "measured (joint_states)"


@pytest.mark.parametrize("lead", [0.3, 0.4, 0.5])
def test_a_hand_where_the_early_arm_is_is_flagged_at_every_check_from_the_stamp(ur5, lead):
    """From the stamp on, joint_states show the robot `lead` s ahead: every judgement until the contact warns,
    with a time to collision no later than the contact."""
    assert kernels.ready(wait=True), kernels.state()
    cell, truth = _early_hand(ur5, lead)
    _assert_every_judgement_warns([(t, j) for t, j in cell.run(truth["first_collision_time"]) if t >= 0.0], truth)


def test_before_the_stamp_a_robot_gaining_its_lead_is_flagged(ur5):
    """The same hand, the controller 0.5 s early from receipt: the checks before the stamp, while the robot is
    still gaining its lead on a schedule that stands at w0, must warn too (README, outside the claim: with joint_states
    the robot is checked from now, since the controller may start before the stamp)."""
    assert kernels.ready(wait=True), kernels.state()
    cell, truth = _early_hand(ur5, 0.5)
    _assert_every_judgement_warns(cell.run(truth["first_collision_time"]), truth)
