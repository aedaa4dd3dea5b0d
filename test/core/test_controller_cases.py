"""The Jazzy joint_trajectory_controller's own sampling tests, ported case by case against the plan code, and a fuzz
of random plans against a transliteration of the controller's sample() (jtc_sample.py, written from the C++).

Source: ros2_controllers, branch jazzy (ed360c97d), joint_trajectory_controller/test/test_trajectory.cpp (cited as
`cpp:LINE`, the line of the TEST or of its `// sample ...` block) and test_trajectory_controller.cpp (`ctrl:LINE`).
Each expected value is the C++ test's own (its literals and formulas), never the plan code's. Every case runs
against the plan code AND the transliteration, so the fuzz's truth is itself held to the C++ expectations.

How the two are mapped: plan time t is controller time stamp + t, the controller receiving the plan at its stamp
(time_before_traj_msg_ = stamp), so the approach runs over [0, points[0].t]. Segment indices: the approach is -1
(the controller's start == end == begin()); inside the plan the segment whose start point the controller
reports; from the last point's time on the controller reports "played out" (start = the last point), the plan
code its last segment, which is the semantics' convention (../shared/scenarios/README.md). Before the plan's
receipt the controller commands nothing (sample() returns false); the plan code holds the start pose.

Not ported: the InterpolationMethod::NONE cases (skip_interpolation, cpp:785; the watchdog assumes the default
spline interpolation) and the deduce_from_derivatives cases on points without positions (cpp:1056, cpp:1109):
the plan code refuses a point without positions rather than deduce them (test below); the velocity-only and
acceleration-only cases (cpp:326, 509, 604) are ported with the positions the C++ test itself deduces.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel, load_robot
from paci_watchdog.core.plan import APPROACH, make_plan, wrapped_start

from . import jtc_sample as jtc

HERE = Path(__file__).resolve().parent
SYNTHETIC = HERE.parents[0] / "urdf" / "continuous.urdf"  # spin_z, spin_x, bend (revolute), spin_y, spin_skew
EPS = 1e-8  # test_trajectory.cpp's own threshold
STAMP = 10 * jtc.NS  # the controller's clock at the plan's stamp (and its receipt)


@pytest.fixture(scope="module")
def synthetic() -> RobotModel:
    return load_robot(urdf=str(SYNTHETIC))


@pytest.fixture(scope="module")
def rrrbot() -> dict[str, RobotModel]:
    return {kind: load_robot(urdf=str(HERE / "urdf" / f"rrrbot_{kind}.urdf")) for kind in ("revolute", "continuous")}


def _rows(values: list | None, count: int) -> list:
    return [None] * count if values is None else values


def project(robot: RobotModel, names: list[str], points: list[dict], start: dict | None):
    """The plan code's plan of `points` ({t, p, v, a}: lists per joint, v / a optional) from `start` ({p, v, a})."""
    start = start or {}
    return make_plan(robot, names, [pt["t"] for pt in points], [pt["p"] for pt in points], None,
                     [pt.get("v") for pt in points], [pt.get("a") for pt in points], start.get("p"),
                     initial_velocities=start.get("v"), initial_accelerations=start.get("a"), wrap_continuous=True)


def controller(points: list[dict], start: dict | None, wrap: list[bool] | None = None):
    """sample(t) of the transliterated controller for the same message, received at its stamp."""
    start = start or {"p": points[0]["p"]}
    msg = [jtc.Point(round(pt["t"] * jtc.NS), list(pt["p"]), list(pt.get("v") or []), list(pt.get("a") or []))
           for pt in points]
    state = jtc.Point(0, list(start["p"]), list(start.get("v") or []), list(start.get("a") or []))

    def sample(t: float) -> jtc.Sample:  # a fresh Trajectory per sample: no dependence on earlier samples
        return jtc.Trajectory(STAMP, state, msg, STAMP, wrap).sample(STAMP + round(t * jtc.NS))

    return sample


def controller_segment(s: jtc.Sample, count: int) -> int:
    """The controller's reported segment in the plan code's numbering (module docstring)."""
    if s.in_approach:
        return APPROACH
    return min(s.start_index, count - 2)


def check_both(robot, names, points, start, expected, wrap=None):
    """expected: (source, t, position, velocity, acceleration, segment) rows, None where the C++ checks nothing."""
    plan = project(robot, names, points, start)
    sample = controller(points, start, wrap)
    for source, t, p, v, a, segment in expected:
        got = plan.commanded_state(t)
        s = sample(t)
        assert s.ok, source
        for what, want, mine, theirs in (("position", p, got.positions, s.state.positions),
                                         ("velocity", v, got.velocities, s.state.velocities),
                                         ("acceleration", a, got.accelerations, s.state.accelerations)):
            if want is None:
                continue
            np.testing.assert_allclose(mine, want, atol=EPS, err_msg=f"{source} {what} (plan code)")
            np.testing.assert_allclose(theirs, want, atol=EPS, err_msg=f"{source} {what} (transliteration)")
        np.testing.assert_allclose(plan.positions_at(np.array([t]))[0, [robot.idx_q[n] for n in names]],
                                   got.positions, atol=1e-12, err_msg=source)
        if segment is not None:
            assert int(plan.segment_at(np.array([t]))[0]) == segment, f"{source} segment (plan code)"
            assert controller_segment(s, len(points)) == segment, f"{source} segment (transliteration)"


# ---------------------------------------------------------------------------------------------- test_trajectory.cpp
def test_sample_trajectory_positions(synthetic):
    """cpp:82: positions only, the state before the trajectory at 0: linear approach and segments, held past the end."""
    points = [{"t": 1.0, "p": [1.0]}, {"t": 2.0, "p": [2.0]}, {"t": 3.0, "p": [3.0]}]
    check_both(synthetic, ["bend"], points, {"p": [0.0]}, [
        ("cpp:116 at the trajectory's start", 0.0, [0.0], [1.0], [0.0], APPROACH),
        ("cpp:136 0.5 s after", 0.5, [0.5], [1.0], [0.0], APPROACH),
        ("cpp:150 1 s after (point 0: segment 0 starts)", 1.0, [1.0], [1.0], [0.0], 0),
        ("cpp:163 1.5 s after", 1.5, [1.5], None, None, 0),
        ("cpp:175 2.5 s after", 2.5, [2.5], None, None, 1),
        ("cpp:185 3 s after (the end)", 3.0, [3.0], None, None, 1),
        ("cpp:194 past the points", 3.125, [3.0], None, None, 1),
        ("cpp:205 long past the points", 30.0, [3.0], None, None, 1),
    ])


def test_before_the_trajectory_the_controller_commands_nothing_and_the_plan_holds_the_start(synthetic):
    """cpp:127: sample() before the state's time returns false; the plan code holds the start pose then."""
    points = [{"t": 1.0, "p": [1.0]}, {"t": 2.0, "p": [2.0]}]
    assert not controller(points, {"p": [0.0]})(-0.5).ok
    plan = project(synthetic, ["bend"], points, {"p": [0.0]})
    assert plan.positions_at(np.array([-0.5]))[0, synthetic.idx_q["bend"]] == 0.0


def test_interpolation_pos_vel(synthetic):
    """cpp:218: x^3 - 2x from its ends' positions and velocities (the end's acceleration ignored: cubic)."""
    points = [{"t": 1.0, "p": [0.0], "v": [-2.0]}, {"t": 3.0, "p": [4.0], "v": [10.0], "a": [0.0]}]
    mid = 1.0 + math.sqrt(2.0)
    check_both(synthetic, ["bend"], points, None, [
        ("cpp:240 at the start", 1.0, [0.0], [-2.0], [0.0], 0),
        ("cpp:250 mid-segment zero crossing", mid, [0.0], [4.0], [6.0 * math.sqrt(2.0)], 0),
        # cpp:261 calls interpolate_between_points at the end itself: the polynomial's end (sample() reports the
        # point there), so it is compared a nanosecond before
        ("cpp:261 at the end", 3.0 - 1e-9, [4.0], [10.0], [12.0], 0),
    ])


def test_interpolation_pos_vel_accel(synthetic):
    """cpp:272: x(x-1)(x-2)(x-3)(x-4) from its ends' positions, velocities and accelerations (quintic)."""
    points = [{"t": 1.0, "p": [0.0], "v": [24.0], "a": [-100.0]}, {"t": 3.0, "p": [0.0], "v": [4.0], "a": [0.0]}]
    check_both(synthetic, ["bend"], points, None, [
        ("cpp:294 at the start", 1.0, [0.0], [24.0], [-100.0], 0),
        ("cpp:304 mid-segment zero crossing", 2.0, [0.0], [-6.0], [10.0], 0),
        ("cpp:315 at the end", 3.0, [0.0], [4.0], [0.0], 0),
    ])


def _velocity_case_points() -> list[dict]:
    """cpp:326's points (velocities 1, 2, 1 at 1, 2, 3 s) with the positions the test deduces (its
    position_first_seg etc.: 0 + (0 + 1)/2, then + (1 + 2)/2, then + (2 + 1)/2)."""
    p1 = 0.0 + (0.0 + 1.0) / 2 * 1.0
    p2 = p1 + (1.0 + 2.0) / 2 * 1.0
    p3 = p2 + (2.0 + 1.0) / 2 * 1.0
    return [{"t": 1.0, "p": [p1], "v": [1.0]}, {"t": 2.0, "p": [p2], "v": [2.0]}, {"t": 3.0, "p": [p3], "v": [1.0]}]


def test_sample_trajectory_velocity_with_interpolation(synthetic):
    """cpp:326: cubic segments from a state with velocity 0."""
    points = _velocity_case_points()
    p1, p2, p3 = (pt["p"][0] for pt in points)
    check_both(synthetic, ["bend"], points, {"p": [0.0], "v": [0.0]}, [
        ("cpp:366 at the start", 0.0, [0.0], [0.0], [1.0 / 1.0], APPROACH),
        ("cpp:386 0.5 s after", 0.5, [0.0 + (0.0 + ((0.0 + 1.0) / 2 - 0.0) / 2) * 0.5], [0.5], [1.0], APPROACH),
        ("cpp:405 1 s after", 1.0, [p1], [1.0], [2.0 - 1.0 / 1.0], 0),
        ("cpp:422 1.5 s after", 1.5, [p1 + (1.0 + ((1.0 + 2.0) / 2 - 1.0) / 2) * 0.5], [1.5], [2.0 - 1.0], 0),
        ("cpp:441 2 s after", 2.0, [p2], [2.0], [1.0 - 2.0 / 1.0], 1),
        ("cpp:458 2.5 s after", 2.5, [p2 + (2.0 + ((2.0 + 1.0) / 2 - 2.0) / 2) * 0.5], [1.5], [1.0 - 2.0], 1),
        ("cpp:477 3 s after (the goal: no acceleration)", 3.0, [p3], [1.0], [0.0], 1),
        ("cpp:493 past the points", 3.125, [p3], [1.0], [0.0], 1),
    ])


def test_sample_trajectory_velocity_with_interpolation_strange_without_vel(synthetic):
    """cpp:509: the state has no velocities, points[0] has: zeros (the default start state, at rest)."""
    points = _velocity_case_points()
    check_both(synthetic, ["bend"], points, {"p": [0.0]}, [
        ("cpp:548 at the start", 0.0, [0.0], [0.0], [1.0], APPROACH),
        ("cpp:569 0.5 s after", 0.5, [0.0 + (0.0 + ((0.0 + 1.0) / 2 - 0.0) / 2) * 0.5], [0.5], [1.0], APPROACH),
        ("cpp:588 1 s after", 1.0, [points[0]["p"][0]], [1.0], [1.0], 0),
    ])


def test_sample_trajectory_acceleration_with_interpolation(synthetic):
    """cpp:604: accelerations 1, 2, 1 (velocities and positions as the test deduces them), quintic throughout; the
    state has velocity 0 and no acceleration (zero, as points[0] carries one)."""
    v1 = 0.0 + (0.0 + 1.0) / 2 * 1.0
    p1 = 0.0 + (0.0 + v1) / 2 * 1.0
    v2 = v1 + (1.0 + 2.0) / 2 * 1.0
    p2 = p1 + (v1 + v2) / 2 * 1.0
    v3 = v2 + (2.0 + 1.0) / 2 * 1.0
    p3 = p2 + (v2 + v3) / 2 * 1.0
    points = [{"t": 1.0, "p": [p1], "v": [v1], "a": [1.0]}, {"t": 2.0, "p": [p2], "v": [v2], "a": [2.0]},
              {"t": 3.0, "p": [p3], "v": [v3], "a": [1.0]}]
    check_both(synthetic, ["bend"], points, {"p": [0.0], "v": [0.0]}, [
        ("cpp:644 at the start", 0.0, [0.0], [0.0], [0.0], APPROACH),
        ("cpp:667 1 s after", 1.0, [p1], [v1], [1.0], 0),
        ("cpp:684 2 s after", 2.0, [p2], [v2], [2.0], 1),
        ("cpp:701 3 s after", 3.0, [p3], [v3], [1.0], 1),
        ("cpp:718 past the points", 3.125, [p3], [v3], [1.0], 1),
    ])


def test_fill_point_before_with_same_degree_as_traj(synthetic):
    """cpp:732: points with positions, velocities and accelerations, a state with positions only: a quintic
    approach from velocity and acceleration 0."""
    points = [{"t": 1.0, "p": [1.0], "v": [0.0], "a": [0.0]}, {"t": 2.0, "p": [2.0], "v": [0.0], "a": [0.0]}]
    check_both(synthetic, ["bend"], points, {"p": [0.0]}, [
        ("cpp:771 at the start", 0.0, [0.0], [0.0], [0.0], APPROACH),
        # not in the C++: half-way, the rest-to-rest quintic 10u^3 - 15u^4 + 6u^5 is at one half
        ("cpp:732 half-way (quintic, not linear)", 0.25, [10 * 0.25**3 - 15 * 0.25**4 + 6 * 0.25**5], None, None,
         APPROACH),
    ])


def test_update_trajectory(synthetic):
    """cpp:918: the same message again starts over from the state before it."""
    points = [{"t": 1.0, "p": [1.0]}, {"t": 2.0, "p": [2.0]}, {"t": 3.0, "p": [3.0]}]
    for _ in range(2):
        check_both(synthetic, ["bend"], points, {"p": [0.0]}, [
            ("cpp:970 at the start", 0.0, [0.0], [1.0 - 0.0], [0.0], APPROACH),
            ("cpp:982 1.5 s after", 1.5, [(1.0 + 2.0) / 2], None, None, 0),
        ])


@pytest.mark.parametrize("source,wrap,start_is_next,expected_turns,robot_kind", [
    ("cpp:994 no_wraparound", [False, False, False], False, [0, 0, 0], "revolute"),
    ("cpp:1008 wraparound_single_joint", [True, False, False], False, [1, 0, 0], "mixed"),
    ("cpp:1022 wraparound_all_joints", [True, True, True], False, [1, 1, 1], "continuous"),
    ("cpp:1036 wraparound_all_joints_no_offset", [True, True, True], True, [0, 0, 0], "continuous"),
])
def test_wraparound_joint(synthetic, rrrbot, source, wrap, start_is_next, expected_turns, robot_kind):
    """cpp:994-1036: the start 0 (or points[0] itself), points[0] at 3 pi / 2: a wrapped joint starts a turn up;
    then the same through make_plan, the joints' kinds taken from their URDF (rrrbot's, or the synthetic arm's
    continuous spin_z and revolute bend for the mixed case)."""
    next_position = [math.pi * 3.0 / 2.0] * 3
    initial = list(next_position) if start_is_next else [0.0] * 3
    want = [initial[j] + 2 * math.pi * expected_turns[j] for j in range(3)]
    theirs = list(initial)
    jtc.wraparound_joint(theirs, next_position, wrap)
    assert theirs == want, source  # EXPECT_EQ in the C++: exact
    assert wrapped_start(np.array(initial), np.array(next_position), np.array(wrap)).tolist() == want, source
    robot, names = (synthetic, ["spin_z", "bend"]) if robot_kind == "mixed" else (rrrbot[robot_kind],
                                                                                   ["joint1", "joint2", "joint3"])
    assert robot.continuous(names).tolist() == wrap[:len(names)]
    n = len(names)
    plan = project(robot, names, [{"t": 1.0, "p": next_position[:n]}, {"t": 2.0, "p": next_position[:n]}],
                   {"p": initial[:n]})
    got = plan.positions_at(np.array([0.0]))[0, [robot.idx_q[name] for name in names]]
    np.testing.assert_allclose(got, want[:n], atol=1e-12, err_msg=source)


def test_the_issue_example_goes_the_short_way_round(synthetic):
    """Issue 29: start 0, points[0] = 3 pi / 2 at t = 1 on a continuous joint: at t = 0.5 the controller is at
    7 pi / 4 (the start wrapped to 2 pi), not 3 pi / 4."""
    points = [{"t": 1.0, "p": [1.5 * math.pi]}, {"t": 2.0, "p": [1.5 * math.pi]}]
    check_both(synthetic, ["spin_z"], points, {"p": [0.0]}, [("issue 29", 0.5, [1.75 * math.pi], None, None,
                                                               APPROACH)], wrap=[True])
    plain = make_plan(synthetic, ["spin_z"], [1.0, 2.0], [[1.5 * math.pi]] * 2, initial_positions=[0.0])
    assert plain.positions_at(np.array([0.5]))[0, synthetic.idx_q["spin_z"]] == pytest.approx(0.75 * math.pi)


@pytest.mark.parametrize("start,target,want", [
    (0.0, math.pi, 0.0),  # exactly pi ahead: the start stays (the way points[0] lies is up)
    (0.0, -math.pi, 0.0),  # exactly pi behind: stays too
    (0.0, 3 * math.pi, 2 * math.pi),  # a turn and a half ahead: one turn up, then pi up
    (0.0, -3 * math.pi, -2 * math.pi),
    (10 * math.pi + 0.1, 0.2, 0.1),  # five turns away
])
def test_wraparound_at_exactly_pi_goes_the_way_the_first_point_lies(start, target, want):
    """trajectory.cpp wraparound_joint's singularity rule, against the transliteration and the arithmetic."""
    theirs = [start]
    jtc.wraparound_joint(theirs, [target], [True])
    mine = wrapped_start(np.array([start]), np.array([target]), np.array([True]))[0]
    assert mine == pytest.approx(want, abs=1e-9) and theirs[0] == pytest.approx(want, abs=1e-9)


def test_a_point_without_positions_is_refused_not_deduced(synthetic):
    """cpp:1056 / cpp:1109 deduce positions from velocities; the plan code refuses such a point (fail safe)."""
    with pytest.raises(InputError, match="plan point 1 has 0 positions"):
        make_plan(synthetic, ["bend"], [1.0, 2.0], [[0.0], []], None, [[1.0], [1.0]])


# -------------------------------------------------------------------------------- test_trajectory_controller.cpp
@pytest.mark.parametrize("kind,source", [("revolute", "ctrl:784 position_error_not_angle_wraparound"),
                                         ("continuous", "ctrl:916 position_error_angle_wraparound")])
def test_rrrbot_approach_wraps_only_continuous_joints(rrrbot, kind, source):
    """ctrl:784 / ctrl:916 on their own URDFs (test_assets.hpp): from INITIAL_POS_JOINTS (1.1, 2.1, 3.1) to points
    (3.3, 4.4, 6.6) at 0.3 s: at the first point the reference is points[0]; on the continuous robot joint3 (3.5 rad
    to go) starts a turn up and comes down to 6.6, on the revolute one it goes up from 3.1."""
    robot = rrrbot[kind]
    names = ["joint1", "joint2", "joint3"]
    points = [{"t": 0.3, "p": [3.3, 4.4, 6.6]}, {"t": 0.6, "p": [7.7, 8.8, 9.9]},
              {"t": 0.9, "p": [10.10, 11.11, 12.12]}]
    start = {"p": [1.1, 2.1, 3.1], "v": [0.0, 0.0, 0.0], "a": [0.0, 0.0, 0.0]}
    wrap = [kind == "continuous"] * 3
    start3 = 3.1 + 2 * math.pi if kind == "continuous" else 3.1
    check_both(robot, names, points, start, [
        (f"{source} at the first point", 0.3, [3.3, 4.4, 6.6], None, None, 0),
        (f"{source} mid-approach", 0.15, [2.2, 3.25, (start3 + 6.6) / 2], [2.2 / 0.3, 2.3 / 0.3, (6.6 - start3) / 0.3],
         None, APPROACH),
    ], wrap=wrap)


# --------------------------------------------------------------------------------------------------------- fuzz
def _random_plan(rng: np.random.Generator, names_all: list[str]) -> tuple[list[str], list[dict], dict]:
    names = list(rng.permutation(names_all)[: rng.integers(1, len(names_all) + 1)])
    count = int(rng.integers(1, 6))
    first = float(rng.choice([0.0, rng.uniform(0.05, 1.5)], p=[0.25, 0.75]))
    if count == 1 and first == 0.0:
        first = 0.5
    times = first + np.concatenate([[0.0], np.cumsum(rng.uniform(0.1, 1.0, count - 1))])
    times = np.round(times * 1e9) / 1e9  # whole nanoseconds, as a message holds them
    points = []
    for t in times:
        point = {"t": float(t), "p": rng.uniform(-4.0, 4.0, len(names)).tolist()}
        if rng.random() < 0.6:
            point["v"] = rng.uniform(-3.0, 3.0, len(names)).tolist()
        if rng.random() < 0.5:
            point["a"] = rng.uniform(-5.0, 5.0, len(names)).tolist()
        points.append(point)
    start = {"p": rng.uniform(-3 * math.pi, 3 * math.pi, len(names)).tolist()}
    if rng.random() < 0.5:
        start["v"] = rng.uniform(-2.0, 2.0, len(names)).tolist()
    if rng.random() < 0.4:
        start["a"] = rng.uniform(-4.0, 4.0, len(names)).tolist()
    return names, points, start


def _structurally_uninterpolated(points: list[dict], start: dict) -> bool:
    """Whether the controller runs no branch in some segment it executes (the approach when points[0].t > 0),
    from the transliteration's own state before the trajectory."""
    msg = [jtc.Point(0, pt["p"], pt.get("v", []), pt.get("a", [])) for pt in points]
    traj = jtc.Trajectory(STAMP, jtc.Point(0, start["p"], start.get("v", []), start.get("a", [])), msg, STAMP)
    pairs = list(itertools.pairwise(msg))
    if points[0]["t"] > 0:
        pairs.append((traj.state_before_traj_msg, msg[0]))
    return any(jtc.uninterpolated(a, b) for a, b in pairs)


def test_fuzz_random_plans_against_the_transliterated_controller(synthetic):
    """200 random plans (every combination of fields per point and in the start state, continuous and revolute
    joints in random order, starts up to 3 pi away, approaches or none): 0 differences in position, velocity,
    acceleration or segment at random times, at every knot and past the end; and every plan with a segment the
    controller does not interpolate is refused by make_plan, and only those."""
    rng = np.random.default_rng(29)
    names_all = list(synthetic.joint_names)
    refused = compared = samples = 0
    for k in range(200):
        names, points, start = _random_plan(rng, names_all)
        wrap = synthetic.continuous(names).tolist()
        quirk = _structurally_uninterpolated(points, start)
        if quirk:
            with pytest.raises(InputError, match="cannot be executed: both ends carry accelerations"):
                project(synthetic, names, points, start)
            refused += 1
            continue
        plan = project(synthetic, names, points, start)  # refused only for that reason
        sample = controller(points, start, wrap)
        end = points[-1]["t"]
        knots = [pt["t"] for pt in points]
        times = sorted(set(np.round(np.concatenate([rng.uniform(0.0, end + 0.5, 25), knots, [0.0, end + 2.0]]) * 1e9)
                           / 1e9))
        for t in times:
            s = sample(float(t))
            assert s.ok and not s.uninterpolated, (k, t)
            got = plan.commanded_state(float(t))
            scale = 1e-9 * max(1.0, float(np.abs(s.state.positions).max()))
            np.testing.assert_allclose(got.positions, s.state.positions, atol=20 * scale, err_msg=f"plan {k} t {t}")
            np.testing.assert_allclose(got.velocities, s.state.velocities, atol=1e-7, err_msg=f"plan {k} t {t}")
            np.testing.assert_allclose(got.accelerations, s.state.accelerations, atol=1e-6, err_msg=f"plan {k} t {t}")
            assert int(plan.segment_at(np.array([t]))[0]) == controller_segment(s, len(points)), (k, t)
            samples += 1
        compared += 1
    assert refused >= 30 and compared >= 100, (refused, compared)  # both kinds really were exercised
    assert samples > 3000


def test_every_uninterpolated_segment_names_itself(synthetic):
    """Accelerations at both ends, velocities missing at one: refused naming the segment and what it lacks."""
    pts = [[0.0], [1.0], [2.0]]
    with pytest.raises(InputError, match=r"plan segment 1 \(points 1 to 2\) .* point 2 has no velocities"):
        make_plan(synthetic, ["bend"], [0.0, 1.0, 2.0], pts, None, [[0.0], [0.0], None], [None, [0.0], [0.0]])
    with pytest.raises(InputError, match=r"plan segment 0 \(points 0 to 1\) .* point 0 and point 1 have no"):
        make_plan(synthetic, ["bend"], [0.0, 1.0], pts[:2], None, None, [[0.0], [0.0]])
    # the approach: point 0 carries accelerations only, and so does the state (or it has velocities too)
    with pytest.raises(InputError, match=r"the approach \(segment -1.*the start state and point 0 have no velocities"):
        make_plan(synthetic, ["bend"], [1.0, 2.0], pts[:2], None, None, [[1.0], None], [0.0],
                  initial_accelerations=[0.0])
    with pytest.raises(InputError, match=r"the approach \(segment -1.*but point 0 has no velocities"):
        make_plan(synthetic, ["bend"], [1.0, 2.0], pts[:2], None, None, [[1.0], None], [0.0],
                  initial_velocities=[0.3], initial_accelerations=[0.0])
    # a state without velocities before a point 0 with both: zeros, a quintic approach (cpp:732), not refused
    plan = make_plan(synthetic, ["bend"], [1.0, 2.0], pts[:2], None, [[0.0], [0.0]], [[1.0], [1.0]], [0.0],
                     initial_accelerations=[0.5])
    assert plan.commanded_state(0.0).velocities.tolist() == [0.0]
    assert plan.commanded_state(0.0).accelerations.tolist() == [0.5]
