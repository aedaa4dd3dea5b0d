"""A running UR5 plan replaced mid-motion (issue 29): the controller starts the new plan's approach from its moving
state, and the watchdog must judge that approach, not one from rest.

Truth: the controller is the test-side transliteration of the Jazzy joint_trajectory_controller
(test/core/jtc_sample.py), which commands the joint_states the session is fed; where a hand is hit, the exact
reference (bench/reference.py: pinocchio FK, coal distances) says, for the approach from that moving state and for
one from rest. Before the start state was taken from the running plan and the measured velocities, every judgement
after the switch said "the robot is not following the plan" (the at-rest approach lies up to 0.3 rad from the one
run) and the hand was flagged only by failing safe.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from sensor_msgs.msg import JointState

from bench import reference
from paci_watchdog.check import kernels
from paci_watchdog.core.obstacles import make_obstacle
from paci_watchdog.core.plan import APPROACH
from paci_watchdog.ros.build import obstacles_to_markers, plan_msg_from_arrays, to_stamp
from paci_watchdog.ros.decode import Edge
from paci_watchdog.session.session import ERROR, OK, WARN, Judgement, SessionConfig, WatchdogSession
from test.core import jtc_sample as jtc

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
          "wrist_3_joint"]
HOME = np.array([0.0, -0.6, 1.2, -0.6, 0.0, 0.0])
NS = 1_000_000_000
T0 = 1_800_000_000 * NS  # the running plan's header.stamp
STEP = 0.01  # s between joint_states: a 100 Hz joint_state_broadcaster
JUDGE_EVERY = 2  # joint_states between judgements
PREDICT_EVERY = 10  # joint_states between predictions: a 10 Hz predictor
SWITCH = 1.505  # s on the running plan's clock: the new plan arrives (stamp 0: it starts on receipt), between samples
WRIST_2 = 5  # pinocchio joint index of wrist_2_joint in example-robot-data's UR5
SIZE = 0.12  # m: a hand, a sphere
# the running plan: a pan from -2 to 2 rad over 3 s (cubic, 2.09 rad/s at the switch), the other joints at HOME
TIMES_A = np.linspace(0.0, 3.0, 13)
PAN_A, PAN_VA = -2.0 + 2.0 * (1.0 - np.cos(np.pi * TIMES_A / 3.0)), 2.0 * np.pi / 3.0 * np.sin(np.pi * TIMES_A / 3.0)
# the replacing plan: to pan 0.2 (at rest), then back; its first point `first` s ahead of the switch
PAN_B, PAN_VB = np.array([0.2, -0.6, -1.2]), np.array([0.0, -0.8, 0.0])


def _rows(pan: np.ndarray) -> np.ndarray:
    return np.column_stack([pan, np.repeat(HOME[None, 1:], len(pan), axis=0)])


def _velocity_rows(pan_v: np.ndarray) -> np.ndarray:
    return np.column_stack([pan_v, np.zeros((len(pan_v), 5))])


def _points(times: np.ndarray, pan: np.ndarray, pan_v: np.ndarray) -> list[jtc.Point]:
    return [jtc.Point(round(t * NS), list(p), list(v)) for t, p, v in zip(times, _rows(pan), _velocity_rows(pan_v),
                                                                          strict=True)]


def _ns(t: float) -> int:
    return T0 + round(t * NS)


class ReplanCell:
    """The session behind the node's edge; the JTC runs plan A from rest at T0 and plan B from its state at the
    switch (its last command: ideal tracking, so the measured state is the commanded one), /joint_states carrying
    the controller's positions and (optionally) velocities."""

    def __init__(self, robot, first: float, hand: np.ndarray | None, velocities: bool = True) -> None:
        self.first, self.hand, self.velocities = first, hand, velocities
        self.times_b = first + np.array([0.0, 1.0, 2.0])
        self.session = WatchdogSession(robot, SessionConfig(uncertainty_growth_rate=0.0))
        self.edge = Edge(self.session)
        points_a = _points(TIMES_A, PAN_A, PAN_VA)
        self.a = jtc.Trajectory(T0, jtc.Point(0, list(points_a[0].positions)), points_a, stamp=T0)
        self.b: jtc.Trajectory | None = None
        self.commanded: jtc.Point | None = None  # plan A's command at the switch: plan B's start state

    def command(self, t: float) -> jtc.Point:
        """The controller's command at t (plan A's clock), switching to plan B at SWITCH."""
        if t < SWITCH or self.b is None:
            return self.a.sample(_ns(t)).state
        return self.b.sample(_ns(t)).state

    def joint_states(self, t: float) -> JointState:
        state = self.command(t)
        msg = JointState(name=list(JOINTS), position=list(state.positions),
                         velocity=list(state.velocities) if self.velocities else [])
        msg.header.stamp = to_stamp(_ns(t))
        return msg

    def hand_markers(self, t: float):
        """The prediction sent at t: from the switch on the hand, standing still (from now to past plan B's
        end); before it (or without a hand) an empty cell."""
        if self.b is None or self.hand is None:
            return obstacles_to_markers([], _ns(t))
        hand = make_obstacle("hand", SIZE, SIZE, SIZE, [0.0, SWITCH + self.times_b[-1] + 1.0 - t],
                             [self.hand, self.hand])
        return obstacles_to_markers([hand], _ns(t))

    def switch(self) -> None:
        self.commanded = self.a.sample(_ns(SWITCH)).state
        points_b = _points(self.times_b, PAN_B, PAN_VB)
        self.b = jtc.Trajectory(_ns(SWITCH), self.commanded, points_b, stamp=0)
        self.b.sample(_ns(SWITCH))  # the controller's first update after receipt: stamp 0 starts plan B now
        msg = plan_msg_from_arrays(JOINTS, self.times_b, _rows(PAN_B), 0, velocities=_velocity_rows(PAN_VB))
        self.edge.on_plan(msg, _ns(SWITCH))

    def run(self, until: float) -> list[tuple[float, Judgement]]:
        """Plan A at T0, joint_states every STEP; plan B at SWITCH, then the hand (if any) every PREDICT_EVERY
        steps; the judgements after the switch."""
        self.edge.on_joint_states(self.joint_states(0.0), _ns(0.0))
        self.edge.on_plan(plan_msg_from_arrays(JOINTS, TIMES_A, _rows(PAN_A), T0,
                                               velocities=_velocity_rows(PAN_VA)), _ns(0.0))
        self.edge.on_obstacles(self.hand_markers(0.0), _ns(0.0))
        judged = []
        for i, t in enumerate(np.arange(1, round(until / STEP) + 1) * STEP):
            if self.b is None and t > SWITCH:
                self.switch()
                self.edge.on_obstacles(self.hand_markers(SWITCH), _ns(SWITCH))
                judged.append((SWITCH, self.session.judge(_ns(SWITCH))))
            self.edge.on_joint_states(self.joint_states(t), _ns(t))
            if i % PREDICT_EVERY == 0:
                self.edge.on_obstacles(self.hand_markers(t), _ns(t))
            if i % JUDGE_EVERY == 0 and self.b is not None:
                judged.append((float(t), self.session.judge(_ns(t))))
        return judged

    def truth(self, moving: bool) -> dict:
        """The exact reference's label of plan B with the hand: from the controller's state at the switch
        (moving) or from its positions at rest."""
        assert self.commanded is not None and self.hand is not None
        robot = {"model": "ur5", "initial_positions": list(self.commanded.positions)}
        if moving:
            robot |= {"initial_velocities": list(self.commanded.velocities),
                      "initial_accelerations": list(self.commanded.accelerations)}
        data = {"robot": robot,
                "plan": {"joint_names": JOINTS,
                         "points": [{"t": float(t), "positions": p.tolist(), "velocities": v.tolist()}
                                    for t, p, v in zip(self.times_b, _rows(PAN_B), _velocity_rows(PAN_VB),
                                                       strict=True)]},
                "obstacles": [{"id": "hand", "size": {"width": SIZE, "height": SIZE, "depth": SIZE},
                               "samples": [{"t": 0.0, "position": self.hand.tolist()},
                                           {"t": float(self.times_b[-1] + 1.0), "position": self.hand.tolist()}]}]}
        return reference.label_data(data)[0]


def _wrist(q: np.ndarray) -> np.ndarray:
    """pinocchio's wrist_2 origin at q (example-robot-data's UR5, not the product's FK)."""
    model = reference.load_robot("ur5").model
    data = model.createData()
    pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
    return np.array(data.oMi[WRIST_2].translation)


def _overshoot_hand(robot, first: float) -> np.ndarray:
    """Where the wrist is at the far end of the moving approach's overshoot (the largest pan it commands), moved
    a further 0.1 rad along the pan: the at-rest approach stops at pan 0.2, 0.2-0.35 rad short of it."""
    cell = ReplanCell(robot, first, None)
    cell.run(SWITCH + STEP)
    assert cell.b is not None
    poses = np.array([cell.b.sample(_ns(SWITCH + t)).state.positions for t in np.arange(0.0, first, STEP)])
    apex = poses[int(np.argmax(poses[:, 0]))].copy()
    assert apex[0] > PAN_B[0] + 0.1, apex  # the approach from the moving state overshoots
    apex[0] += 0.1
    return _wrist(apex)


@pytest.mark.parametrize("velocities", [True, False])
@pytest.mark.parametrize("first", [0.8, 1.1, 1.4])
def test_a_replan_mid_motion_is_tracked_and_the_hand_where_its_approach_goes_is_flagged(ur5, first, velocities):
    """joint_states follow the approach the controller runs from its moving state: never an ERROR; the hand
    standing where that approach overshoots (but where an approach from rest never goes) is flagged, in the
    approach, no later than the reference's first contact, at every judgement before it. Without velocities in
    joint_states the measured start is at rest and the running plan's command alone gives the moving one."""
    assert kernels.ready(wait=True), kernels.state()
    hand = _overshoot_hand(ur5, first)
    cell = ReplanCell(ur5, first, hand, velocities=velocities)
    judged = cell.run(SWITCH + first + 1.0)
    moving, at_rest = cell.truth(moving=True), cell.truth(moving=False)
    assert moving["collision"] and APPROACH in moving["at_risk_segments"], moving
    assert not at_rest["collision"], at_rest  # the hand is where only the moving approach goes
    assert [(t, j.message) for t, j in judged if j.level == ERROR] == []
    contact = SWITCH + moving["first_collision_time"]
    before = [(t, j) for t, j in judged if t < contact]
    assert before
    for t, j in before:
        assert j.level == WARN, (t, j.message)
        assert APPROACH in j.at_risk_segments, (t, j.at_risk_segments)
        assert t + j.time_to_collision <= contact + 1e-9, (t, j.time_to_collision, contact)


@pytest.mark.parametrize("velocities", [True, False])
def test_a_replan_mid_motion_in_an_empty_cell_is_clear_and_tracked(ur5, velocities):
    """With nobody there: OK at every judgement, the progress measured on the moving approach; also when
    joint_states carry no velocities (the running plan's command gives them)."""
    cell = ReplanCell(ur5, 1.1, None, velocities=velocities)
    judged = cell.run(SWITCH + 2.0)
    assert [(t, j.level, j.message) for t, j in judged if j.level != OK] == []
    tracked = [j.values["timing"] for t, j in judged if "progress (s)" in j.values]
    assert tracked and set(tracked) == {"measured (joint_states)"}


KNOT_TIMES = np.array([0.0, 1.0, 2.0, 3.0])
KNOT_Q = _rows(np.linspace(-1.0, 1.0, 4))


@pytest.mark.parametrize(("offset", "expected"), [(-1e-3, [0, 1]), (0.0, [1]), (1e-3, [1])])
def test_at_a_points_time_the_segment_that_starts_there_is_at_risk(ur5, offset, expected):
    """A hand at the wrist's pose of point 1 (pinocchio's FK), judged on the nominal schedule around point 1's
    time: just before it segments 0 and 1 are at risk; at it (the controller reports segment 1 there, jtc_sample)
    and after it, segment 1 alone."""
    assert kernels.ready(wait=True), kernels.state()
    points = _points(KNOT_TIMES, KNOT_Q[:, 0], np.zeros(4))
    controller = jtc.Trajectory(T0, jtc.Point(0, list(points[0].positions)), [jtc.Point(p.time_from_start,
                                                                                       p.positions) for p in points],
                                stamp=T0)
    assert controller.sample(_ns(1.0)).start_index == 1  # the controller's segment at point 1's time
    session = WatchdogSession(ur5, SessionConfig(uncertainty_growth_rate=0.0))
    edge = Edge(session)
    edge.on_plan(plan_msg_from_arrays(JOINTS, KNOT_TIMES, KNOT_Q, T0), T0)
    now = _ns(1.0 + offset)
    hand = _wrist(KNOT_Q[1])
    edge.on_obstacles(obstacles_to_markers([make_obstacle("hand", 0.1, 0.1, 0.1, [0.0, 5.0], [hand, hand])], now),
                      now)
    judged = session.judge(now)
    assert judged.level == WARN and judged.at_risk_segments == expected, (judged.message, judged.at_risk_segments)


def test_a_segment_the_controller_does_not_interpolate_fails_safe_naming_it(ur5):
    """Accelerations at both ends of segment 1 but no velocities at point 2: the JTC commands position 0 there.
    The session says ERROR naming the segment and flags every segment, the approach included (points[0] ahead)."""
    session = WatchdogSession(ur5, SessionConfig(uncertainty_growth_rate=0.0))
    edge = Edge(session)
    edge.on_joint_states(JointState(name=list(JOINTS), position=list(HOME)), T0)
    times = np.array([0.5, 1.0, 1.5, 2.0])
    velocities = np.zeros((4, 6))
    velocities[2] = np.nan  # a row of NaN: the point carries none
    msg = plan_msg_from_arrays(JOINTS, times, np.repeat(HOME[None, :], 4, axis=0), T0, velocities=velocities,
                               accelerations=np.zeros((4, 6)))
    edge.on_plan(msg, T0)
    edge.on_obstacles(obstacles_to_markers([], T0), T0)
    judged = session.judge(T0 + 1)
    assert judged.level == ERROR
    assert "plan segment 1 (points 1 to 2)" in judged.message and "point 2 has no velocities" in judged.message
    assert judged.at_risk_segments == [APPROACH, 0, 1, 2]
