"""Bag replay reads speed_scaling (std_msgs/Float64) as the node does: a bag recorded next to a controller that
applied a slower scale than min_speed_scale is judged as the node judged it.

The cell is test_advice_session's (a UR5 pan run at 0.25 of its speed, joint_states following it, min_speed_scale
0.5, a hand waiting where the wrist will be later than 0.5 allows). Truth: the exact reference (pinocchio FK, coal
distances) on the executed motion, run at 0.25; the hand is really hit.
"""

from __future__ import annotations

import numpy as np
import pytest
from std_msgs.msg import Float64

from paci_watchdog.check import kernels
from paci_watchdog.ros.build import plan_to_msg
from paci_watchdog.ros.cdr import jazzy_typestore
from paci_watchdog.session.session import OK, WARN, SessionConfig
from paci_watchdog.tools import bag

from ..session import test_advice_session as cell


@pytest.fixture(scope="module")
def recorded(ur5, tmp_path_factory):
    """The truth, and two bags of the same run: with speed_scaling (0.25 every STEP) and without it."""
    contact = cell.TAU_CONTACT / cell.APPLIED
    target = cell._wrist(cell.TAU_CONTACT)
    out = np.array([target[0], target[1], 0.0]) / np.linalg.norm(target[:2])
    samples = [(contact + s, target + out * 4.0 * max(abs(s) - 0.02, 0.0)) for s in np.arange(-6, 7) * 0.05]
    samples.insert(0, (0.0, samples[0][1]))
    slow = cell.SlowCell(ur5, samples)
    truth = slow.truth()
    assert truth["collision"], truth  # the executed motion (the plan at 0.25) really meets the hand
    folder = tmp_path_factory.mktemp("speed_scaling")
    bags = {flag: _write(slow, folder / ("with" if flag else "without"), truth["first_collision_time"], flag)
            for flag in (True, False)}
    return truth, bags


def _write(slow, path, until: float, speed_scaling: bool) -> str:
    """As the cell records it: the plan at its stamp, then every STEP joint_states (and the applied factor), the
    prediction every 0.25 s; the bag's timestamps are the session clock the node would read."""
    store = jazzy_typestore()
    writer = bag._new_bag(path, "mcap")
    conns = {"plan": writer.add_connection("/plan", bag.PLAN_TYPE, typestore=store),
             "obstacles": writer.add_connection("/obstacles", bag.OBSTACLES_TYPE, typestore=store),
             "joint_states": writer.add_connection("/joint_states", bag.JOINT_STATES_TYPE, typestore=store),
             "speed": writer.add_connection("/speed_scaling", bag.SPEED_SCALING_TYPE, typestore=store)}
    messages = [(cell._ns(0.0), "joint_states", slow.joint_states(0.0)),
                (cell._ns(0.0) + 1, "obstacles", slow.prediction(0.0)),
                (cell._ns(0.0) + 2, "plan", plan_to_msg(slow.plan, cell.T0))]
    for i, t in enumerate(np.arange(cell.STEP, until + 1.0, cell.STEP)):
        if speed_scaling:
            messages.append((cell._ns(t), "speed", Float64(data=cell.APPLIED)))
        messages.append((cell._ns(t) + 1, "joint_states", slow.joint_states(t)))
        if i % 5 == 4:
            messages.append((cell._ns(t) + 2, "obstacles", slow.prediction(t)))
    for stamp, name, msg in messages:
        writer.write(conns[name], stamp, bag._serialize(msg))
    writer.close()
    return str(path)


def _verdicts(ur5, path: str, until: float) -> list[tuple[float, bag.ReplayVerdict]]:
    config = SessionConfig(uncertainty_growth_rate=0.0, min_speed_scale=0.5)
    return [((v.stamp_ns - cell.T0) * 1e-9, v) for v in bag.replay(path, ur5, config)
            if cell.STEP / 2 < (v.stamp_ns - cell.T0) * 1e-9 < until]  # from the first factor on


def test_a_replay_with_speed_scaling_flags_the_slow_robot_until_the_contact(ur5, recorded):
    assert kernels.ready(wait=True), kernels.state()
    truth, bags = recorded
    judged = _verdicts(ur5, bags[True], truth["first_collision_time"])
    assert len(judged) > 20
    for t, v in judged:
        assert v.level == WARN, f"at {t:.2f} s, {truth['first_collision_time'] - t:.2f} s before contact: {v}"
        assert t + v.time_to_collision <= truth["first_collision_time"] + 1e-9, (t, v, truth)
        assert set(truth["at_risk_segments"]) <= set(v.at_risk_segments), (t, v, truth)
    assert judged[-1][1].values["speed scaling (applied)"] == "0.25 (slowest in effect 0.25)"
    assert [v.trigger for _, v in judged].count("speed_scaling") == 1  # judged when the factor changed: the first


def test_the_same_bag_without_speed_scaling_is_judged_by_min_speed_scale_alone(ur5, recorded):
    """Why the topic is read: without it the replay (as the node) assumes 0.5 and says clear after the first
    second for the robot that hits the hand."""
    truth, bags = recorded
    judged = _verdicts(ur5, bags[False], truth["first_collision_time"])
    assert any(v.level == OK and v.checked for t, v in judged if t > 1.0)
    assert all("speed scaling (applied)" not in v.values for _, v in judged)


def test_the_cli_reads_speed_scaling_from_the_topic_it_is_given(ur5, recorded, capsys):
    """--speed-scaling-topic names the topic; another name leaves the bag's factor unread (judged as without)."""
    from paci_watchdog.tools import cli

    _truth, bags = recorded
    common = ["replay", bags[True], "--robot-model", "ur5", "--min-speed-scale", "0.5", "--growth-rate", "0.0",
              "--json"]
    cli.main(common)
    read = capsys.readouterr().out
    cli.main([*common, "--speed-scaling-topic", "/elsewhere"])
    unread = capsys.readouterr().out
    assert '"speed scaling (applied)"' not in read  # the JSON carries the timing keys only
    assert read != unread
