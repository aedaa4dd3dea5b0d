"""Demo situation E (speed advice) is built honestly: truth from the exact reference (bench/reference.py: pinocchio
FK, coal distances between the collision meshes' convex hulls and the person's ellipsoid, every 2 ms of the
executed motion), not from the watchdog's verdict.

Without advice the executed arm (the plan at full speed) comes into contact; run at the scale the checker advises
offline (check/advice.advise on the situation) it stays clear throughout. The demo's own picture computes the
executed clearance with tools/clearance.py: held here against the reference.
"""

from __future__ import annotations

import numpy as np
import pytest

from bench import reference
from paci_watchdog.check.advice import advise
from paci_watchdog.check.watchdog import Watchdog, WatchdogSettings
from paci_watchdog.core.settings import PARAMETERS
from paci_watchdog.core.timing import Execution
from paci_watchdog.tools import situations
from paci_watchdog.tools.clearance import executed_clearance

LADDER = PARAMETERS["speed_scale_ladder"].default


def _raw(situation, scale: float) -> dict:
    """The situation as a raw scenario (the reference reads nothing of the product), run at `scale`."""
    plan, person = situation.plan, situation.obstacles[0]
    points = situations.FOLDED + np.linspace(0.0, 1.0, len(plan.times))[:, None] * (
        situations.EXTENDED - situations.FOLDED)
    size = {"width": person.width, "height": person.height, "depth": person.depth}
    return {"robot": {"model": "ur5"},
            "plan": {"joint_names": list(plan.joint_names),
                     "points": [{"t": float(t), "positions": q.tolist()}
                                for t, q in zip(plan.times, points, strict=True)]},
            "obstacles": [{"id": person.id, "size": size,
                           "samples": [{"t": float(t), "position": p.tolist()}
                                       for t, p in zip(person.times, person.positions, strict=True)]}],
            "execution": {"start_delay": 0.0, "speed_scale": scale}}


@pytest.fixture(scope="module")
def crossing(ur5):
    with_advice, without = situations.crossing_situations(ur5)
    assert with_advice.plan is not None and without.expect_contact and not with_advice.expect_contact
    return with_advice


def test_without_advice_the_executed_arm_meets_the_person(crossing):
    truth = reference.label_data(_raw(crossing, 1.0))[0]
    assert truth["collision"] and truth["min_distance"] < -0.03, truth


def test_at_the_offline_advice_the_executed_arm_stays_clear(ur5, crossing):
    dog = Watchdog(ur5, WatchdogSettings())
    dog.set_plan(crossing.plan)
    assert dog.check(crossing.obstacles).collision  # the watchdog flags the plan as planned
    advice = advise(dog, crossing.obstacles, LADDER)
    assert 0.0 < advice.safe_speed_scale < 1.0, advice.reason  # a slower moving scale, not a stop
    truth = reference.label_data(_raw(crossing, advice.safe_speed_scale))[0]
    assert not truth["collision"] and truth["min_distance"] > 0.05, truth


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_the_pictures_clearance_is_the_references(ur5, crossing, scale):
    """tools/clearance.py (the demo picture's curve) against the reference's least distance of the same run: the
    reference samples every 2 ms, the picture's curve here every 2 ms too."""
    plan = crossing.plan
    run = Execution(speed_scale=scale)
    wall = np.arange(0.0, run.end(plan.window) + 1e-9, reference.STEP)
    curve = executed_clearance(ur5, plan.positions_at(run.plan_time(wall, plan.window)), wall, crossing.obstacles[0])
    truth = reference.label_data(_raw(crossing, scale))[0]
    assert curve.min() == pytest.approx(truth["min_distance"], abs=1e-4)
    assert (curve.min() <= 0.0) == truth["collision"]
