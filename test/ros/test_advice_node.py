"""~/safe_speed_scale in-process: its own Context, a peer over DDS on loopback, bounded spins.

Truth by construction, not from the product: a person stands where the wrist is at plan time 0.8 s. While the
measured progress is before it, the plan run at full speed sweeps the wrist through the person (so the advice
is below 1); once the progress is well past it (the pan 1.4 rad beyond), nothing of the rest comes near (1).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from bench import reference
from paci_watchdog.check import kernels
from paci_watchdog.core.obstacles import make_obstacle
from paci_watchdog.core.plan import make_plan
from paci_watchdog.ros import node as wd
from paci_watchdog.ros.build import obstacles_to_markers, plan_to_msg, to_stamp
from paci_watchdog.ros.node import ERROR

from ..ros_harness import Harness

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
          "wrist_3_joint"]
HOME = np.array([0.0, -0.6, 1.2, -0.6, 0.0, 0.0])
TIMES = np.linspace(0.0, 3.0, 7)  # a 2 rad/s pan
Q = np.column_stack([-1.5 + 2.0 * TIMES, np.repeat(HOME[None, 1:], len(TIMES), axis=0)])
CROSSING = 0.8  # plan time at which the wrist is where the person stands
PERSON = 0.3  # m


def _wrist(tau: float) -> np.ndarray:
    """pinocchio's wrist_2 origin at plan time tau (example-robot-data's UR5, not the product's FK)."""
    model = reference.load_robot("ur5").model
    data = model.createData()
    pin.forwardKinematics(model, data, np.array([np.interp(tau, TIMES, Q[:, k]) for k in range(6)]))
    return np.array(data.oMi[5].translation)


@pytest.fixture()
def harness():
    # the re-check timer at 0.1 Hz: each judgement is the one on a snapshot's arrival, paired with its advice
    h = Harness(speed_advice=True, prediction_timeout=5.0, joint_states_timeout=5.0, check_rate=0.1,
                publish_markers=False, uncertainty_growth_rate=0.0)
    h.advice: list[float] = []  # type: ignore[attr-defined]
    h.peer.create_subscription(Float64, "paci_watchdog/safe_speed_scale", lambda m: h.advice.append(m.data),
                               wd.SAFE_SPEED_QOS)
    h.joint_states_pub = h.peer.create_publisher(JointState, "joint_states", wd.JOINT_STATES_QOS)  # type: ignore
    h.wait_connected()
    yield h
    h.close()


def _joint_states(tau: float, stamp_ns: int) -> JointState:
    msg = JointState(name=list(JOINTS), position=[float(np.interp(tau, TIMES, Q[:, k])) for k in range(6)])
    msg.header.stamp = to_stamp(stamp_ns)
    return msg


def _advice_at(h: Harness, tau: float, start_ns: int, person: np.ndarray) -> tuple[float, float]:
    """The robot measured at plan time tau, then a snapshot (judged on arrival): the safe speed scale the topic
    carries for that judgement, and the progress it was judged from."""
    now = h.now_ns()
    h.joint_states_pub.publish(_joint_states(tau, now))  # type: ignore[attr-defined]
    session = h.node.session
    assert h.spin_until(lambda: session.joint_state is not None and session.joint_state.stamp_ns == now, 5.0)
    t = (h.now_ns() - start_ns) * 1e-9
    before = session.snapshots_received
    h.obstacles_pub.publish(obstacles_to_markers([make_obstacle("person", PERSON, PERSON, PERSON, [t, t + 30.0],
                                                                [person, person])], start_ns))
    assert h.spin_until(lambda: session.snapshots_received > before, 5.0)
    judgement = h.node.last_judgement
    assert judgement is not None
    expected = judgement.safe_speed_scale
    assert h.spin_until(lambda: bool(h.advice) and h.advice[-1] == expected, 5.0), (h.advice, judgement)
    progress = session.plan_state.tracker.last  # type: ignore[union-attr]
    return expected, progress.lo


def test_safe_speed_scale_follows_the_progress_and_is_minus_one_on_error(harness, ur5):
    assert kernels.ready(wait=True), kernels.state()
    h = harness
    person = _wrist(CROSSING)
    start = h.now_ns() - 10**9  # stamped a second ago: the robot, measured, runs behind it
    h.joint_states_pub.publish(_joint_states(0.0, h.now_ns()))  # type: ignore[attr-defined]
    h.spin_until(lambda: h.node.session.joint_state is not None, 5.0)
    h.plan_pub.publish(plan_to_msg(make_plan(ur5, JOINTS, TIMES, Q), start))
    assert h.spin_until(lambda: h.node.session.plan_state is not None, 5.0)
    seen = [_advice_at(h, tau, start, person) for tau in np.arange(0.0, 2.45, 0.2)]
    before = [scale for scale, lo in seen if lo <= CROSSING - 0.3]
    after = [scale for scale, lo in seen if lo >= CROSSING + 0.7]
    assert before and after, seen
    assert all(scale < 1.0 for scale in before), seen  # the full-speed run goes through the person
    assert all(scale == 1.0 for scale in after), seen  # the rest of the plan is far from them
    # the robot leaves the plan (measured far from every pose): ERROR, and the advice -1 with the reason
    off = _joint_states(0.0, h.now_ns())
    off.position = [2.5, 0.0, 0.0, 0.0, 0.0, 0.0]
    h.joint_states_pub.publish(off)  # type: ignore[attr-defined]
    session = h.node.session
    assert h.spin_until(lambda: session.joint_state is not None and session.joint_state.positions[0] == 2.5, 5.0)
    t = (h.now_ns() - start) * 1e-9
    h.obstacles_pub.publish(obstacles_to_markers([make_obstacle("person", PERSON, PERSON, PERSON, [t, t + 30.0],
                                                                [person, person])], start))
    judgement = h.settle(lambda j: j.level == ERROR)
    assert h.spin_until(lambda: bool(h.advice) and h.advice[-1] == -1.0, 5.0), h.advice
    assert judgement.safe_speed_scale == -1.0
    assert h.spin_until(lambda: h.last_status() is not None and h.last_status().level == DiagnosticStatus.ERROR, 5.0)
    values = {kv.key: kv.value for kv in h.last_status().values}
    assert values["safe speed scale"].startswith("-1 (cannot judge: the robot is not following the plan"), values
