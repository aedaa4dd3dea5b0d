"""The speed the controller applies (speed_scaling) and the advice, at the session.

Truth for the guarantee is the exact reference (bench/reference.py: pinocchio FK, coal distances) running the
plan at the applied scale, not the product: a robot run at 0.25 while the timing model assumes at least
min_speed_scale = 0.5 reaches a pose later than the model allows, and a hand that waits there is missed.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from sensor_msgs.msg import JointState

from bench import reference
from paci_watchdog.check import kernels
from paci_watchdog.check.advice import NO_SAFE_SCALE
from paci_watchdog.core.obstacles import make_obstacle
from paci_watchdog.core.plan import make_plan
from paci_watchdog.ros.build import obstacles_to_markers, plan_to_msg, to_stamp
from paci_watchdog.ros.decode import Edge
from paci_watchdog.session.advice import AppliedSpeed
from paci_watchdog.session.session import ERROR, OK, WARN, Judgement, SessionConfig, WatchdogSession

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
          "wrist_3_joint"]
HOME = np.array([0.0, -0.6, 1.2, -0.6, 0.0, 0.0])
WRIST_2 = 5  # pinocchio joint index of wrist_2_joint in example-robot-data's UR5
SIZE = 0.15  # m: a hand
T0 = 1_800_000_000 * 1_000_000_000  # the plan's header.stamp (ns)
STEP = 0.05  # s between joint_states (and judgements)
TIMES = np.linspace(0.0, 3.0, 7)  # a 2 rad/s pan, every other joint at HOME
Q = np.column_stack([-1.5 + 2.0 * TIMES, np.repeat(HOME[None, 1:], len(TIMES), axis=0)])
APPLIED = 0.25  # the speed scale the controller applies
TAU_CONTACT = 1.0  # the plan time at which the hand waits where the wrist is: wall time TAU_CONTACT / APPLIED


def _ns(t: float) -> int:
    return T0 + round(t * 1e9)


def _wrist(tau: float) -> np.ndarray:
    """pinocchio's wrist_2 origin at plan time tau (example-robot-data's UR5, not the product's FK)."""
    model = reference.load_robot("ur5").model
    data = model.createData()
    pin.forwardKinematics(model, data, np.array([np.interp(tau, TIMES, Q[:, k]) for k in range(Q.shape[1])]))
    return np.array(data.oMi[WRIST_2].translation)


class SlowCell:
    """A session and the pan, run by a controller at speed scale APPLIED from the stamp; joint_states follow it."""

    def __init__(self, robot, samples: list[tuple[float, np.ndarray]], **config) -> None:
        self.samples = samples
        self.plan = make_plan(robot, JOINTS, TIMES, Q)
        self.session = WatchdogSession(robot, SessionConfig(uncertainty_growth_rate=0.0, min_speed_scale=0.5,
                                                            **{"speed_advice": True, **config}))
        self.edge = Edge(self.session)

    def prediction(self, t: float):
        """The hand's prediction sent at t: from the present on (its position now, then the later samples)."""
        times = np.array([s for s, _ in self.samples])
        points = np.array([p for _, p in self.samples])
        now = [float(np.interp(t, times, points[:, k])) for k in range(3)]
        later = times > t
        obstacle = make_obstacle("hand", SIZE, SIZE, SIZE, [t, *times[later]], [now, *points[later]])
        return obstacles_to_markers([obstacle], T0)

    def joint_states(self, t: float) -> JointState:
        tau = float(np.clip(APPLIED * t, 0.0, TIMES[-1]))
        msg = JointState(name=list(JOINTS), position=[float(np.interp(tau, TIMES, Q[:, k])) for k in range(6)])
        msg.header.stamp = to_stamp(_ns(t))
        return msg

    def run(self, until: float, speed_scaling: bool) -> list[tuple[float, Judgement]]:
        """The plan arrives at its stamp; joint_states (and speed_scaling when told) and a judgement every STEP,
        the prediction sent again every 0.25 s."""
        self.edge.on_joint_states(self.joint_states(0.0), _ns(0.0))
        self.edge.on_obstacles(self.prediction(0.0), _ns(0.0))
        self.edge.on_plan(plan_to_msg(self.plan, T0), _ns(0.0))
        judged = []
        for i, t in enumerate(np.arange(STEP, until, STEP)):
            if speed_scaling:
                self.session.applied_speed.take(APPLIED, _ns(t), self.session.config)
            self.edge.on_joint_states(self.joint_states(t), _ns(t))
            if i % 5 == 4:
                self.edge.on_obstacles(self.prediction(t), _ns(t))
            judged.append((float(t), self.session.judge(_ns(t))))
        return judged

    def truth(self) -> dict:
        data = {"robot": {"model": "ur5"},
                "plan": {"joint_names": JOINTS, "points": [{"t": float(t), "positions": row.tolist()}
                                                           for t, row in zip(TIMES, Q, strict=True)]},
                "obstacles": [{"id": "hand", "size": {"width": SIZE, "height": SIZE, "depth": SIZE},
                               "samples": [{"t": float(t), "position": [float(v) for v in p]}
                                           for t, p in self.samples]}],
                "execution": {"start_delay": 0.0, "speed_scale": APPLIED}}
        return reference.label_data(data)[0]


@pytest.fixture(scope="module")
def slow_hand(ur5):
    """A hand waits out of reach, reaches in at 4 m/s where the wrist is at plan time TAU_CONTACT, stays 40 ms at
    wall time TAU_CONTACT / APPLIED and leaves: long after a robot at min_speed_scale 0.5 would have passed. The
    samples, and the reference's label of the plan run at APPLIED (a collision, or the test proves nothing)."""
    contact = TAU_CONTACT / APPLIED
    target = _wrist(TAU_CONTACT)
    out = np.array([target[0], target[1], 0.0]) / np.linalg.norm(target[:2])  # nothing of the arm is beyond it
    samples = [(contact + s, target + out * 4.0 * max(abs(s) - 0.02, 0.0)) for s in np.arange(-6, 7) * 0.05]
    samples.insert(0, (0.0, samples[0][1]))  # standing out of reach from the present on (a prediction starts now)
    truth = SlowCell(ur5, samples).truth()
    assert truth["collision"], truth
    return samples, truth


def test_an_applied_scale_below_min_speed_scale_keeps_the_guarantee(ur5, slow_hand):
    """speed_scaling says 0.25: every judgement until the contact warns, no later than the contact, with the
    segments the reference finds; the rate bound is said in the diagnostics."""
    assert kernels.ready(wait=True), kernels.state()
    samples, truth = slow_hand
    judged = SlowCell(ur5, samples).run(truth["first_collision_time"], speed_scaling=True)
    assert judged
    for t, j in judged:
        assert j.level == WARN, f"at {t:.2f} s, {truth['first_collision_time'] - t:.2f} s before contact: {j}"
        assert t + j.time_to_collision <= truth["first_collision_time"] + 1e-9, (t, j, truth)
        assert set(truth["at_risk_segments"]) <= set(j.at_risk_segments), (t, j, truth)
        assert j.values["speed scaling (applied)"] == "0.25 (slowest in effect 0.25)"


def test_without_speed_scaling_the_min_speed_scale_model_misses_the_slow_robot(ur5, slow_hand):
    """Why the topic is needed: judged with min_speed_scale 0.5 alone (as without speed_scaling), checks after
    the first second say clear for the same cell (outside the claim, stated in the README)."""
    samples, truth = slow_hand
    judged = SlowCell(ur5, samples).run(truth["first_collision_time"], speed_scaling=False)
    assert any(j.level == OK for t, j in judged if t > 1.0)


# ------------------------------------------------------------ applied factor: what it cannot vouch for
def _config(**values) -> SessionConfig:
    return SessionConfig(**{"joint_states_timeout": 0.5, "speed_change_time": 0.2, "speed_advice": True, **values})


def test_a_replaced_factor_stays_in_effect_for_the_change_time():
    applied, cfg = AppliedSpeed(), _config()
    assert applied.lowest(0, cfg) is None  # never heard: the model as before
    assert applied.take(0.25, 0, cfg) and not applied.take(0.25, 10**8, cfg)  # judged when it changes only
    assert applied.take(1.0, 2 * 10**8, cfg)
    assert applied.lowest(3 * 10**8, cfg) == 0.25  # the robot may keep 0.25 for speed_change_time
    assert applied.lowest(4 * 10**8, cfg) == 0.25  # 0.2 s after the change: the edge still counts
    applied.take(1.0, 4 * 10**8 + 1, cfg)
    assert applied.lowest(5 * 10**8, cfg) == 1.0
    assert applied.slowed_since(3 * 10**8) and not applied.slowed_since(5 * 10**8)


@pytest.mark.parametrize("factor, why", [(1.5, "faster than planned"), (-0.1, "not a speed scale"),
                                         (math.nan, "not a speed scale")])
def test_a_factor_the_model_cannot_bound_fails_safe(factor, why):
    applied, cfg = AppliedSpeed(), _config()
    applied.take(factor, 0, cfg)
    with pytest.raises(Exception, match=why):
        applied.lowest(10**7, cfg)


def test_speed_scaling_that_stopped_fails_safe_and_advises_minus_one(ur5, slow_hand):
    """A factor heard once and then no more: the robot's rate is unknown, ERROR, safe speed scale -1 with the
    reason in the diagnostics; a fresh factor judges again."""
    samples, _ = slow_hand
    cell = SlowCell(ur5, samples)
    cell.run(0.3, speed_scaling=True)
    cell.edge.on_joint_states(cell.joint_states(1.0), _ns(1.0))
    cell.edge.on_obstacles(cell.prediction(1.0), _ns(1.0))
    j = cell.session.judge(_ns(1.0))
    assert j.level == ERROR and "speed_scaling stopped" in j.message
    assert j.safe_speed_scale == NO_SAFE_SCALE
    assert j.values["safe speed scale"].startswith("-1 (cannot judge: speed_scaling stopped")
    cell.session.applied_speed.take(APPLIED, _ns(1.0), cell.session.config)
    assert cell.session.judge(_ns(1.0)).level == WARN


def test_a_slowed_robot_without_joint_states_fails_safe(ur5, slow_hand):
    """Below 1 and no measured progress: the nominal schedule does not hold (the robot lags it by an amount
    nothing measures), ERROR, never the nominal verdict."""
    samples, _ = slow_hand
    cell = SlowCell(ur5, samples)
    cell.edge.on_obstacles(cell.prediction(0.0), _ns(0.0))
    cell.edge.on_plan(plan_to_msg(cell.plan, T0), _ns(0.0))
    assert cell.session.judge(_ns(0.1)).level != ERROR  # judged on the nominal schedule while nothing slows it
    cell.session.applied_speed.take(APPLIED, _ns(0.2), cell.session.config)
    j = cell.session.judge(_ns(0.3))
    assert j.level == ERROR and "off the nominal schedule" in j.message and j.safe_speed_scale == NO_SAFE_SCALE


def test_no_plan_advises_the_fastest_scale_and_a_checked_plan_follows_the_advice(ur5, slow_hand):
    """Waiting for a plan: nothing to slow for (the ladder's fastest); a judged plan's advice is one of the
    ladder's values or -1, and the diagnostics say it."""
    samples, _ = slow_hand
    cell = SlowCell(ur5, samples)
    idle = cell.session.judge(_ns(0.0))
    assert idle.level == OK and idle.safe_speed_scale == 1.0 and idle.values["safe speed scale"] == "1"
    judged = cell.run(1.0, speed_scaling=True)
    for _, j in judged:
        assert j.safe_speed_scale in (*cell.session.config.speed_scale_ladder, NO_SAFE_SCALE)
        assert j.values["safe speed scale"].split(" ")[0] == f"{j.safe_speed_scale:g}"


def test_with_speed_advice_off_nothing_is_advised_published_or_said(ur5, slow_hand, monkeypatch):
    """speed_advice false (the default): no ~/safe_speed_scale output is due, the diagnostics carry no advice,
    and the ladder is never judged (its cost is not paid)."""
    from paci_watchdog.session import advice as session_advice

    samples, _ = slow_hand
    cell = SlowCell(ur5, samples, speed_advice=False)
    calls = []
    monkeypatch.setattr(session_advice, "advise", lambda *a, **k: calls.append(a))
    judged = cell.run(1.0, speed_scaling=False)
    assert judged
    for _, j in judged:
        assert "safe speed scale" not in j.values
        assert "safe_speed_scale" not in cell.session.due_outputs(j, _ns(1.0))
    assert calls == []
    assert SessionConfig().speed_advice is False
