"""A seeded scenario generator (format version 3), labelled by the exact reference.

usage: .venv/bin/python -m bench.generate [OUT_DIR] [--count 200] [--seed 1] [--jobs 2]
       .venv/bin/python -m bench.generate out/gen_arms --count 200 --seed 31 --arms new --families all
       .venv/bin/python -m bench.generate --live [OUT_DIR] [--count 36]      (default out/generated_live)
       .venv/bin/python -m bench.generate --advice [OUT_DIR] [--count 100] [--seed 30]  (default out/generated_advice)
Families, in turn (the name's last word, as in test/scenarios):
- version 1: `normal` (people, arms and objects walking straight or curved or reaching through a point the
  robot passes, at that time or aimed beside it), `time_shift` (the same, 1-3 s early or late),
  `standing` (obstacles standing or swaying near the path), `static_robot` (the robot holds one pose);
- version 2: `spline` (points with consistent velocities, or velocities and accelerations: cubic or
  quintic segments), `overshoot` (few points whose velocities are inconsistent with them, so the
  executed polynomial leaves the waypoints' hull; obstacles aimed at the overshooting pose),
  `approach` (initial_positions away from point 0, points[0].t > 0; obstacles aimed at the approach or
  later), `short_horizon` (predictions of 0-0.5 s, a single sample included, held after their end), `sizes`
  (a size on every sample, growing, shrinking or pulsing);
- version 3: `moving` (the approach from a moving start: robot.initial_velocities, half the time
  initial_accelerations, as a plan replacing a running one starts; obstacles mostly aimed at the approach),
  `wrap` (the same with the continuous joints' initial_positions whole turns away from points[0], some
  near half a turn, so the controller's wrap-around decides which way the joint goes; only on arms with
  continuous joints: on another arm's turn the next such arm takes it, `moving` when there is none).
--families: a comma-separated list, `all` (versions 1-3) or the default (versions 1-2, as before).
--arms (or --robots): comma-separated models, `new` for the example-robot-data arms of issue 29
(NEW_ARMS: kinova, bravo7_no_ee, ur10, ur3, z1, xarm7, talos_arm), in turn.
Robots UR5 and Panda alternate (--live: UR5 only by default, the robot tools/live_cell.py runs). Most
obstacles are aimed at a point of the robot's executed path (a good share collide), the rest beside it.
--live writes scenarios with an `execution` block (start_delay 0-0.6 s, speed_scale 0.7-1.0) in every
family (plus `plain`), named ..._exec, labelled in executed wall time like test/scenarios/live.
--advice writes the crossing family (issue 30), named ..._advice as test/scenarios/advice: UR5 and Panda in turn,
one or two crossers (three or four late in the plan on a stop's turn; a person of person size, a torso, a forearm or
a hand, sizes +-15 %, 0.3-1.6 m/s, growing 0-0.05 m/s, most in view from t = 0) on straight lines through the arm's
path at the time the plan run at 1, 0.75, 0.5 or 0.25 is there, and advice.json: per ladder scale clear, min
distance and first contact, and the safe speed scale, from the exact reference (reference.label_scales); the answers
in MIX's proportions (issue 30's hidden set), each scenario drawn (at most 12 times) until its labels give the answer
its turn asks for (a 20 ms screen first).
"""


from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import yaml

from bench.reference import LADDER, continuous_of, family, label_data, label_scales, load_robot, motion_of

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "out" / "generated"
OUT_LIVE = REPO / "out" / "generated_live"
OUT_ADVICE = REPO / "out" / "generated_advice"
ARMS = {"ur5": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
                "wrist_3_joint"],
        "panda": [f"panda_joint{i}" for i in range(1, 8)],
        "ur10": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
                 "wrist_3_joint"],
        "kinova": [f"j2s6s200_joint_{i}" for i in range(1, 7)], "bravo7_no_ee": [f"joint{i}" for i in range(1, 7)],
        "z1": [f"joint{i}" for i in range(1, 7)], "xarm7": [f"joint{i}" for i in range(1, 8)],
        "talos_arm": [f"arm_left_{i}_joint" for i in range(2, 8)]}
ARMS["ur3"] = ARMS["ur10"]
NEW_ARMS = ("kinova", "bravo7_no_ee", "ur10", "ur3", "z1", "xarm7", "talos_arm")  # issue 29; continuous: the first 2
FIXED = {"panda": {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}, "z1": {"jointGripper": -0.5},
         "talos_arm": {"gripper_left_joint": -0.5}}  # the rest: none (neutral)
KINDS = {  # width, height, depth (m), and how often
    "person": ((0.45, 1.7, 0.3), 0.2), "torso": ((0.45, 0.6, 0.3), 0.2), "arm": ((0.12, 0.12, 0.35), 0.25),
    "hand": ((0.1, 0.1, 0.18), 0.15), "object": ((0.1, 0.1, 0.1), 0.2),
}
V1 = ("normal", "time_shift", "standing", "static_robot")
V2 = ("spline", "overshoot", "approach", "short_horizon", "sizes")
V3 = ("moving", "wrap")
FAMILIES = V1 + V2  # the default, as before version 3
ALL_FAMILIES = FAMILIES + V3
LIVE_FAMILIES = FAMILIES + ("plain",)
SAMPLE_DT = 0.1


# ---------------------------------------------------------------------------------------- plans
class Smooth:
    """q(t) = base + sum of sines per joint: positions, velocities and accelerations in closed form."""

    def __init__(self, rng, lo, hi, duration):
        span = hi - lo
        self.base = rng.uniform(lo + 0.35 * span, hi - 0.35 * span)
        self.amp = rng.uniform(0.05, 0.3, size=(2, len(lo))) * np.minimum(span, 2 * np.pi)[None, :] / 2
        self.w = 2 * np.pi * rng.uniform(0.2, 1.0, size=(2, len(lo))) / duration * rng.choice([1, 2], (2, 1))
        self.phase = rng.uniform(0, 2 * np.pi, size=(2, len(lo)))

    def q(self, t):
        t = np.asarray(t, float)[..., None, None]
        return self.base + (self.amp * np.sin(self.w * t + self.phase)).sum(axis=-2)

    def v(self, t):
        t = np.asarray(t, float)[..., None, None]
        return (self.amp * self.w * np.cos(self.w * t + self.phase)).sum(axis=-2)

    def a(self, t):
        t = np.asarray(t, float)[..., None, None]
        return (-self.amp * self.w**2 * np.sin(self.w * t + self.phase)).sum(axis=-2)


def _limits(robot, joints):
    """Each joint's range within [-3, 3]; a continuous joint (cos, sin in pinocchio's limits) has none: [-3, 3]."""
    idx = [robot.model.joints[robot.model.getJointId(j)].idx_q for j in joints]
    wrap = np.array(continuous_of(robot, joints))
    lo = np.where(wrap, -3.0, np.maximum(robot.model.lowerPositionLimit[idx], -3.0))
    hi = np.where(wrap, 3.0, np.minimum(robot.model.upperPositionLimit[idx], 3.0))
    return lo, hi


def _points(times, pos, vel=None, acc=None) -> list[dict]:
    out = []
    for k, t in enumerate(times):
        p = {"t": round(float(t), 6), "positions": [round(float(x), 6) for x in pos[k]]}
        if vel is not None:
            p["velocities"] = [round(float(x), 6) for x in vel[k]]
        if acc is not None:
            p["accelerations"] = [round(float(x), 6) for x in acc[k]]
        out.append(p)
    return out


def _excursion(data) -> tuple[float, float]:
    """Largest excursion (rad) of the executed motion beyond its segments' end positions, and when."""
    motion = motion_of(data)
    best, when = 0.0, 0.0
    for k in range(len(motion.starts)):
        t0, t1 = motion.starts[k], motion.ends[k]
        ts = np.linspace(t0, t1, 50)
        q = motion.positions(ts)
        lo, hi = np.minimum(q[0], q[-1]), np.maximum(q[0], q[-1])
        out = np.maximum(q - hi, lo - q).clip(min=0).max(axis=1)
        if out.max() > best:
            best, when = float(out.max()), float(ts[int(out.argmax())])
    return best, when


def _plan(rng, robot, name: str, fam: str) -> tuple[dict, dict, float | None]:
    """(robot spec, plan, a trajectory time worth aiming at or None) for one family."""
    joints = ARMS[name]
    lo, hi = _limits(robot, joints)
    spec = {"model": name, "fixed_joints": dict(FIXED.get(name, {}))}
    if fam == "overshoot":
        for _ in range(20):  # until the polynomial clearly leaves the waypoints' hull
            count, duration = int(rng.integers(3, 7)), float(rng.uniform(2.0, 5.0))
            f = Smooth(rng, lo, hi, duration)
            t = np.linspace(0.0, duration, count)
            pos = f.q(t)
            slope = np.gradient(pos, t, axis=0)
            vel = slope * rng.uniform(1.5, 3.0) + rng.normal(0, 0.5, size=slope.shape) * rng.choice([-1, 1],
                                                                                                  slope.shape)
            if rng.random() < 0.5:
                vel[0] = vel[-1] = 0.0  # at rest at both ends
            acc = rng.normal(0, 1.0, size=pos.shape) if rng.random() < 0.4 else None
            plan = {"joint_names": joints, "points": _points(t, pos, vel, acc)}
            amount, when = _excursion({"robot": spec, "plan": plan})
            if amount > 0.15:
                break
        return spec, plan, when
    count = int(np.clip(np.round(np.exp(rng.uniform(np.log(5), np.log(120)))), 5, 120))
    duration = float(rng.uniform(2.0, 6.0))
    if fam == "spline":
        count = int(rng.integers(3, 12))
    t = np.linspace(0.0, duration, count)
    f = Smooth(rng, lo, hi, duration)
    if fam == "static_robot":
        pos = np.repeat(f.q(0.0)[None, :], count, axis=0)
        return spec, {"joint_names": joints, "points": _points(t, pos)}, None
    kind = {"spline": rng.choice(["cubic", "quintic"]), "normal": "linear", "time_shift": "linear",
            "standing": "linear"}.get(fam, rng.choice(["linear", "cubic", "quintic"], p=[0.3, 0.3, 0.4]))
    aim = None
    if fam in V3:  # mostly polynomial: a moving start shapes only a cubic or quintic approach
        kind = rng.choice(["linear", "cubic", "quintic"], p=[0.1, 0.4, 0.5])
        return spec, *_moving_start(rng, robot, spec, joints, f, t, lo, hi, str(kind), fam == "wrap")
    if fam == "approach":
        t0 = float(rng.uniform(0.6, 1.5))
        t = t0 + t
        f.phase = f.phase - f.w * t0  # same shape, shifted to start at t0
        offset = rng.uniform(0.3, 0.9, len(joints)) * rng.choice([-1, 1], len(joints)) * (rng.random(len(joints)) < 0.6)
        offset[int(rng.integers(len(joints)))] = rng.uniform(0.4, 0.9) * rng.choice([-1, 1])
        spec["initial_positions"] = [round(float(x), 6) for x in np.clip(f.q(t0) + offset, lo, hi)]
        aim = float(rng.uniform(0.2, 0.9) * t0) if rng.random() < 0.5 else None
    pos = f.q(t)
    vel = f.v(t) if kind in ("cubic", "quintic") else None
    acc = f.a(t) if kind == "quintic" else None
    if fam == "approach" and vel is not None and rng.random() < 0.5:
        vel[0] = 0.0  # the plan starts at rest, as a planner's output does
        if acc is not None:
            acc[0] = 0.0
    return spec, {"joint_names": joints, "points": _points(t, pos, vel, acc)}, aim


def _moving_start(rng, robot, spec: dict, joints: list[str], f: Smooth, t: np.ndarray, lo, hi, kind: str,
                  wrap: bool) -> tuple[dict, float | None]:
    """Version 3: the approach (points[0].t > 0) from a moving start, wrapped continuous joints when `wrap`: the
    start lies off the plan (as a replaced plan's commanded state does), moving at up to 1 rad/s, half the time
    accelerating; points[0] moving too (a plan that replaces a running one) or at rest. (plan, aim or None)."""
    t0 = float(rng.uniform(0.6, 1.5))
    t = t0 + t
    f.phase = f.phase - f.w * t0  # same shape, shifted to start at t0
    offset = rng.uniform(0.1, 0.8, len(joints)) * rng.choice([-1, 1], len(joints)) * (rng.random(len(joints)) < 0.7)
    start = np.clip(f.q(t0) + offset, lo, hi)
    if wrap:  # continuous joints: up to 2 turns away, some near half a turn off points[0] (which way is the wrap's)
        turn = np.array(continuous_of(robot, joints))
        d = np.where(rng.random(len(joints)) < 0.4, rng.uniform(2.5, 3.1, len(joints)), rng.uniform(0.0, 2.5,
                                                                                                 len(joints)))
        d *= rng.choice([-1, 1], len(joints))
        k = rng.choice([-2, -1, 1, 2], len(joints))
        start = np.where(turn, f.q(t0) + d + 2 * np.pi * k, start)
    spec["initial_positions"] = [round(float(x), 6) for x in start]
    spec["initial_velocities"] = [round(float(x), 6) for x in rng.uniform(-1.5, 1.5, len(joints))]
    if rng.random() < 0.5:
        spec["initial_accelerations"] = [round(float(x), 6) for x in rng.normal(0.0, 1.0, len(joints))]
    pos = f.q(t)
    vel = f.v(t) if kind in ("cubic", "quintic") else None
    acc = f.a(t) if kind == "quintic" else None
    if vel is not None and rng.random() < 0.3:
        vel[0] = 0.0  # points[0] at rest, as a planner's output from a standstill
        if acc is not None:
            acc[0] = 0.0
    aim = float(rng.uniform(0.3, 0.9) * t0) if rng.random() < 0.8 else None  # the approach, where the start matters
    return {"joint_names": joints, "points": _points(t, pos, vel, acc)}, aim


# ------------------------------------------------------------------------------------ obstacles
def _centres(robot, spec, plan, positions) -> np.ndarray:
    """World centres (G, 3) of every collision geometry at plan positions (J,)."""
    rot, pos = robot.placements(robot.configurations(spec, plan["joint_names"], positions[None, :]))
    return np.einsum("gij,gj->gi", rot[0], robot.centres) + pos[0]


def _robot_point(rng, robot, spec, plan, motion, wall: float) -> np.ndarray:
    """The centre of a random moving collision geometry at wall time `wall` of the executed motion."""
    centres = _centres(robot, spec, plan, motion.positions(motion.tau(np.array([wall])))[0])
    moving = [j for j, o in enumerate(robot.geom.geometryObjects) if o.parentJoint >= 2]
    j = int(rng.choice(moving[len(moving) // 3:] if rng.random() < 0.5 else moving))
    return centres[j]


def _overshoot_point(robot, spec, plan, motion, wall: float) -> np.ndarray:
    """Where the executed robot is at `wall` and the straight-line execution of the waypoints is not: the
    geometry displaced most between the two, a little beyond its executed centre."""
    tau = float(motion.tau(np.array([wall]))[0])
    pts = plan["points"]
    t = np.array([p["t"] for p in pts])
    q = np.array([p["positions"] for p in pts])
    linear = np.array([np.interp(tau, t, q[:, j]) for j in range(q.shape[1])])
    executed = _centres(robot, spec, plan, motion.positions(np.array([tau]))[0])
    straight = _centres(robot, spec, plan, linear)
    gap = np.linalg.norm(executed - straight, axis=1)
    j = int(gap.argmax())
    return executed[j] + 0.05 * (executed[j] - straight[j]) / max(gap[j], 1e-9)


def _start_point(robot, spec, plan, motion, wall: float) -> np.ndarray:
    """Where the robot is at `wall` on the approach from its moving start and would not be from a start at rest
    (what a checker assuming rest sees): the geometry displaced most between the two, a little beyond its centre."""
    tau = motion.tau(np.array([wall]))
    rest = {k: v for k, v in spec.items() if k not in ("initial_velocities", "initial_accelerations")}
    still = motion_of({"robot": rest, "plan": plan}, continuous_of(robot, plan["joint_names"]))
    executed = _centres(robot, spec, plan, motion.positions(tau)[0])
    at_rest = _centres(robot, spec, plan, still.positions(tau)[0])
    gap = np.linalg.norm(executed - at_rest, axis=1)
    j = int(gap.argmax())
    return executed[j] + 0.05 * (executed[j] - at_rest[j]) / max(gap[j], 1e-9)


def _obstacle(rng, i: int, fam: str, robot, spec, plan, motion, aim_tau: float | None) -> dict:
    names = list(KINDS)
    kind = str(rng.choice(names, p=[KINDS[k][1] for k in names]))
    if fam in ("overshoot", *V3):  # small: a person would cover both the moving and the resting approach
        kind = str(rng.choice(["object", "hand", "arm"]))
    width, height, depth = KINDS[kind][0]
    start, end = motion.w0, motion.wall_end
    aimed = aim_tau is not None and rng.random() < 0.8
    if aimed:  # at a chosen trajectory time, mapped to wall time
        t_meet = motion.w0 + motion.delay + (aim_tau - motion.w0) / motion.scale if aim_tau > motion.w0 else aim_tau
    else:
        t_meet = float(rng.uniform(start + 0.1 * (end - start), start + 0.9 * (end - start)))
    if fam == "overshoot" and aimed:
        target = _overshoot_point(robot, spec, plan, motion, t_meet)
    elif fam in V3 and aimed:
        target = _start_point(robot, spec, plan, motion, t_meet)
    else:
        target = _robot_point(rng, robot, spec, plan, motion, t_meet)
    if kind == "person" and rng.random() < 0.7:
        target[2] = 0.85
    hit = rng.random() < 0.55
    away = rng.normal(size=3) * np.array([1, 1, 0.3])
    away *= rng.uniform(0.4, 1.2) / max(np.linalg.norm(away), 1e-9)
    aim = target + (rng.normal(size=3) * 0.03 if hit else away)
    shift = float(rng.choice([-1, 1]) * rng.uniform(1.0, 3.0)) if fam == "time_shift" else 0.0
    mode = {"standing": str(rng.choice(["standing", "sway"], p=[0.6, 0.4])),
            "static_robot": str(rng.choice(["straight", "curved", "reaching"])),
            "overshoot": str(rng.choice(["standing", "reaching", "straight"], p=[0.5, 0.3, 0.2]))}.get(
        fam, str(rng.choice(["straight", "curved", "standing", "reaching"], p=[0.4, 0.25, 0.15, 0.2])))
    if fam in V3:  # as overshoot: near the moving approach's own pose
        mode = str(rng.choice(["standing", "reaching", "straight"], p=[0.5, 0.3, 0.2]))
    speed = float(rng.uniform(0.3, 1.5))
    if fam == "short_horizon":
        horizon = 0.0 if rng.random() < 0.3 else float(rng.choice([0.1, 0.2, 0.3, 0.4, 0.5]))
        t0 = float(np.round(rng.uniform(0.0, 0.3) if rng.random() < 0.3 else 0.0, 1))
        ts = np.round(t0 + np.arange(0.0, horizon + 1e-9, SAMPLE_DT), 3)
        tau = ts - ts[-1]  # it ends at the aim point (and is held there)
        speed = float(rng.uniform(0.0, 0.5))
    else:
        ts = np.round(np.arange(0.0, end + SAMPLE_DT + 1e-9, SAMPLE_DT), 3)
        tau = ts - (t_meet + shift)
    heading = rng.uniform(0, 2 * np.pi)
    direction = np.array([np.cos(heading), np.sin(heading), 0.0])
    if mode == "straight" or fam == "short_horizon":
        pos = aim + np.outer(tau * speed, direction)
    elif mode == "curved":
        radius = rng.uniform(0.8, 2.0)
        ang = tau * speed / radius
        side = np.cross([0, 0, 1.0], direction)
        pos = aim + radius * (np.outer(np.sin(ang), direction) + np.outer(1 - np.cos(ang), side))
    elif mode == "standing":
        pos = np.repeat(aim[None, :], len(ts), axis=0)
    elif mode == "sway":
        pos = aim + 0.15 * np.outer(np.sin(2 * np.pi * ts / rng.uniform(1.5, 4.0)), direction)
    else:  # reaching: in towards the aim point and back out
        out = aim + 0.7 * direction
        w = np.clip(1.0 - np.abs(tau) / max(np.abs(tau).max(), 1e-6), 0, 1)
        pos = out + np.outer(w, aim - out)
    samples = [{"t": float(t), "position": [round(float(v), 5) for v in p]} for t, p in zip(ts, pos, strict=True)]
    if fam == "sizes":
        base = np.array([width, height, depth])
        u = (ts - ts[0]) / max(ts[-1] - ts[0], 1e-9)
        shape = str(rng.choice(["grow", "shrink", "pulse"]))
        amount = float(rng.uniform(0.2, 0.8))
        factor = {"grow": 1 + amount * u, "shrink": 1 - 0.6 * amount * u,
                  "pulse": 1 + 0.5 * amount * np.sin(2 * np.pi * u * rng.uniform(1.0, 3.0))}[shape]
        for s, f in zip(samples, factor, strict=True):
            w, h, d = (round(float(x), 4) for x in base * f)
            s["size"] = {"width": w, "height": h, "depth": d}
    return {"id": f"{kind}_{i}", "size": {"width": width, "height": height, "depth": depth},
            "growth_rate": float(rng.choice([0.0, 0.02, 0.05])) if fam != "sizes" else 0.0,
            "roll": float(round(rng.normal(0, 0.15), 4)), "samples": samples}


def scenario(rng, name: str, fam: str, robot_name: str, live: bool) -> dict:
    robot = load_robot(robot_name)
    spec, plan, aim_tau = _plan(rng, robot, robot_name, "normal" if fam == "plain" else fam)
    data = {"name": name, "robot": spec, "plan": plan}
    if live:
        data["execution"] = {"start_delay": round(float(rng.uniform(0.0, 0.6)), 3),
                             "speed_scale": round(float(rng.uniform(0.7, 1.0)), 3)}
    motion = motion_of(data, continuous_of(robot, plan["joint_names"]))  # as labelled: the wrap-around included
    data["obstacles"] = [_obstacle(rng, i, fam, robot, spec, plan, motion, aim_tau)
                         for i in range(int(rng.integers(1, 3)))]
    if not data["robot"]["fixed_joints"]:
        del data["robot"]["fixed_joints"]
    return data


# ------------------------------------------------------------------- crossing family (--advice, issue 30)
CROSSERS = {"person": ((0.45, 1.7, 0.3), 0.2), "torso": ((0.45, 0.6, 0.3), 0.3), "forearm": ((0.12, 0.12, 0.35), 0.25),
            "hand": ((0.1, 0.1, 0.18), 0.25)}  # width, height, depth (m), and how often
AIMS = (1.0, 0.75, 0.5, 0.25)  # the plan run at one of these meets the crosser
# the largest clear ladder scale in issue 30's hidden set of 100: 1.0 in 39, slower 9, stop 10, none 42
MIX = {"full": 39, "slower": 9, "stop": 10, "none": 42}
TRIES = 12  # draws per scenario until its labelled answer is the one its turn in MIX asks for (else the last)
SCREEN_STEP = 0.02  # s: the screen's step; the labels written are the 2 ms ones


def answer(safe: float) -> str:
    """The kind of answer of a safe speed scale, as MIX counts them."""
    return "full" if safe >= 1.0 else "slower" if safe > 0 else "stop" if safe == 0 else "none"


def _crossing_plan(rng, robot, name: str) -> tuple[dict, dict]:
    """A plan of 2-4 s: a smooth multi-joint motion or a rest-to-rest sweep, linear, cubic or quintic points,
    starting at t = 0, later (window from points[0].t) or after an approach from initial_positions."""
    joints = ARMS[name]
    lo, hi = _limits(robot, joints)
    spec = {"model": name, "fixed_joints": dict(FIXED.get(name, {}))}
    count, duration = int(rng.integers(4, 27)), float(rng.uniform(2.0, 4.0))
    x = np.linspace(0.0, 1.0, count)
    if rng.random() < 0.5:
        f = Smooth(rng, lo, hi, duration)
        t = x * duration
        pos, vel, acc = f.q(t), f.v(t), f.a(t)
    else:  # min-jerk from one pose to another, the base joint turning most
        span = hi - lo
        q0 = rng.uniform(lo + 0.25 * span, hi - 0.25 * span)
        step = rng.uniform(-0.5, 0.5, len(joints))
        step[0] = rng.choice([-1, 1]) * rng.uniform(1.0, 2.2)
        d = np.clip(q0 + step, lo, hi)[None, :] - q0
        pos = q0 + d * (10 * x**3 - 15 * x**4 + 6 * x**5)[:, None]
        vel = d * ((30 * x**2 - 60 * x**3 + 30 * x**4) / duration)[:, None]
        acc = d * ((60 * x - 180 * x**2 + 120 * x**3) / duration**2)[:, None]
    kind = rng.choice(["linear", "cubic", "quintic"], p=[0.4, 0.2, 0.4])
    start = str(rng.choice(["zero", "later", "approach"], p=[0.6, 0.2, 0.2]))
    t0 = float(rng.uniform(0.3, 1.2)) if start != "zero" else 0.0
    if start == "approach":
        offset = rng.uniform(0.1, 0.5, len(joints)) * rng.choice([-1, 1], len(joints))
        spec["initial_positions"] = [round(float(v), 6) for v in np.clip(pos[0] + offset, lo, hi)]
    plan = {"joint_names": joints, "points": _points(t0 + x * duration, pos, vel if kind != "linear" else None,
                                                    acc if kind == "quintic" else None)}
    return spec, plan


def _crosser(rng, i: int, robot, spec: dict, plan: dict, motion, scale: float, late: bool = False) -> dict:
    """A person, torso, forearm or hand on a straight line through a point of the arm's path at the wall time the
    plan run at `scale` is there (on it, or passing 0.1-0.5 m beside it), at its own speed and heading; `late`:
    where the arm is in the last part of the plan (far from its start pose, which a stop holds)."""
    names = list(CROSSERS)
    kind = str(rng.choice(names, p=[CROSSERS[k][1] for k in names]))
    width, height, depth = (round(float(v), 3) for v in np.array(CROSSERS[kind][0]) * rng.uniform(0.85, 1.15))
    w0, span = motion.w0, motion.w1 - motion.w0
    tau = w0 + float(rng.uniform(0.6, 0.95) if late else rng.uniform(0.15, 0.85)) * span
    meet = w0 + (tau - w0) / scale
    centres = _centres(robot, spec, plan, motion.positions(np.array([tau]))[0])
    moving = [j for j, o in enumerate(robot.geom.geometryObjects) if o.parentJoint >= 2]
    aim = centres[int(rng.choice(moving[len(moving) // 2:]))]  # the forearm, wrist or hand: what moves most
    # mostly a line that passes the base's axis at `clear` or more (a crossing, not a walk into the robot's foot)
    clear, radius = (0.6 if kind in ("person", "torso") else 0.3), float(np.hypot(*aim[:2]))
    heading = rng.uniform(0, 2 * np.pi)
    if radius > clear + 0.05 and rng.random() < 0.8:
        off = rng.uniform(np.arcsin(clear / radius), np.pi - np.arcsin(clear / radius)) * rng.choice([-1, 1])
        heading = np.arctan2(aim[1], aim[0]) + off
    climb = rng.normal(0, 0.2) if kind in ("forearm", "hand") else 0.0
    direction = np.array([np.cos(heading), np.sin(heading), climb]) / np.hypot(1.0, climb)
    if rng.random() < 0.3:  # beside the path
        side = np.cross(direction, rng.normal(size=3))
        aim = aim + side / max(np.linalg.norm(side), 1e-9) * rng.uniform(0.1, 0.5)
    if kind == "person":
        aim[2] = height / 2  # standing on the floor
    speed = float(rng.uniform(0.5, 1.6) if kind in ("person", "torso") else rng.uniform(0.3, 1.2))
    first = 0.0 if rng.random() < 0.7 else float(np.floor(rng.uniform(0.0, max(meet - 1.0, 0.0)) * 10) / 10)
    ts = np.round(first + np.arange(0.0, w0 + span / min(AIMS) + 0.5 - first, SAMPLE_DT), 3)
    pos = aim + np.outer((ts - meet) * speed, direction)
    return {"id": f"{kind}_{i}", "size": {"width": width, "height": height, "depth": depth},
            "growth_rate": float(rng.choice([0.0, 0.01, 0.02, 0.05], p=[0.45, 0.2, 0.25, 0.1])),
            "roll": float(round(rng.normal(0, 0.1), 4)),
            "samples": [{"t": float(t), "position": [round(float(v), 5) for v in p]} for t, p in zip(ts, pos,
                                                                                                    strict=True)]}


def crossing(job: tuple[int, int, str, str]) -> tuple[dict, dict]:
    """One crossing scenario (seed, index, robot, the answer its turn asks for) and its per-scale labels: draws
    until the labelled answer is the one asked (a 20 ms screen first; at most TRIES; else the last draw)."""
    seed, k, robot_name, want = job
    rng = np.random.default_rng([seed, k])  # per scenario: the same scenarios on any number of jobs
    robot = load_robot(robot_name)
    for _ in range(TRIES):
        spec, plan = _crossing_plan(rng, robot, robot_name)
        data = {"name": f"gen{seed}_{k:04d}_{robot_name}_advice", "robot": spec, "plan": plan}
        motion = motion_of(data, continuous_of(robot, plan["joint_names"]))
        # one or two crossers, each meeting one scale's run; a stop asked for: three or four meeting distinct
        # scales late in the plan
        late = want == "stop"
        aims = rng.choice(AIMS, int(rng.choice([3, 4])), replace=False) if late else rng.choice(AIMS, int(rng.choice(
            [1, 2])))
        data["obstacles"] = [_crosser(rng, i, robot, spec, plan, motion, float(a), late) for i, a in enumerate(aims)]
        if not spec["fixed_joints"]:
            del spec["fixed_joints"]
        if answer(label_scales(data, step=SCREEN_STEP)["safe_speed_scale"]) != want:
            continue
        labels = label_scales(data)
        if answer(labels["safe_speed_scale"]) == want:
            return data, labels
    return data, label_scales(data)


def generate_advice(out: Path, count: int, seed: int, jobs: int = 1) -> dict:
    """Write `count` crossing scenarios (UR5 and Panda in turn) and their per-scale labels (advice.json, the
    format bench/advice.py reads) into `out`; the answers in MIX's proportions, in a seeded order."""
    quota = np.repeat(list(MIX), np.round(np.array(list(MIX.values())) * count / sum(MIX.values())).astype(int))
    order = list(np.random.default_rng(seed).permutation(quota)) + ["full"] * count
    todo = [(seed, k, ("ur5", "panda")[k % 2], str(order[k])) for k in range(count)]
    if jobs > 1 and count > 1:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(jobs) as pool:
            made = pool.map(crossing, todo, chunksize=1)
    else:
        made = [crossing(job) for job in todo]
    out.mkdir(parents=True, exist_ok=True)
    for data, _ in made:
        text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=120)
        (out / f"{data['name']}.yaml").write_text(text)
    labels = {"ladder": list(LADDER), "scenarios": {data["name"]: lab for data, lab in made}}
    (out / "advice.json").write_text(json.dumps(labels, indent=1))
    return labels


def generate(out: Path, count: int, seed: int, live: bool = False, jobs: int = 1,
             robots: tuple[str, ...] | None = None, families: tuple[str, ...] | None = None) -> dict:
    """Write `count` scenarios and their labels.json into `out`; returns the labels."""
    rng = np.random.default_rng(seed)
    robots = robots or (("ur5",) if live else ("ur5", "panda"))
    families = families or (LIVE_FAMILIES if live else FAMILIES)
    unknown = sorted(set(families) - set(ALL_FAMILIES + ("plain",)))
    if unknown:
        raise SystemExit(f"unknown families {unknown}; known: {', '.join(ALL_FAMILIES)}")
    out.mkdir(parents=True, exist_ok=True)
    scenarios = []
    wrappable = [r for r in robots if "wrap" in families and any(continuous_of(load_robot(r), ARMS[r]))]
    for k in range(count):
        fam = families[k % len(families)]
        robot_name = robots[(k // len(families) + k % len(families)) % len(robots)]
        if fam == "wrap" and robot_name not in wrappable:  # the next arm with continuous joints, else `moving`
            robot_name, fam = (wrappable[k // len(families) % len(wrappable)], fam) if wrappable else (robot_name,
                                                                                                      "moving")
        name = f"gen{seed}_{k:04d}_{robot_name}_{fam}" + ("_exec" if live else "")
        scenarios.append(scenario(rng, name, fam, robot_name, live))
    if jobs > 1 and len(scenarios) > 1:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(jobs) as pool:
            found = pool.map(label_data, scenarios, chunksize=1)
    else:
        found = [label_data(d) for d in scenarios]
    labels = {}
    for data, lab in zip(scenarios, found, strict=True):
        text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=120)
        (out / f"{data['name']}.yaml").write_text(text)
        labels[data["name"]] = lab
    (out / "labels.json").write_text(json.dumps(labels, indent=1))
    return labels


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", nargs="?", help=f"output folder (default {OUT} or, with --live, {OUT_LIVE})")
    ap.add_argument("--count", type=int, default=None, help="scenarios (default 200, --live 36)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--live", action="store_true", help="scenarios with an execution block, wall-time labels")
    ap.add_argument("--advice", action="store_true", help="the crossing family and its per-scale labels (advice.json)")
    ap.add_argument("--robots", "--arms", dest="robots", default=None,
                    help=f"comma-separated models of {', '.join(ARMS)}, or `new` ({', '.join(NEW_ARMS)}) "
                         "(default ur5,panda; --live: ur5)")
    ap.add_argument("--families", default=None, help=f"comma-separated families of {', '.join(ALL_FAMILIES)}, or "
                    "`all` (default: versions 1-2; --live: those and plain)")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    args = ap.parse_args()
    if args.advice:
        start = time.perf_counter()
        found = generate_advice(Path(args.out or OUT_ADVICE), 100 if args.count is None else args.count, args.seed,
                                args.jobs)["scenarios"]
        kinds = {kind: sum(answer(v["safe_speed_scale"]) == kind for v in found.values()) for kind in MIX}
        print(f"{len(found)} crossing scenarios, largest clear scale: {kinds}; {time.perf_counter() - start:.0f} s "
              f"-> {args.out or OUT_ADVICE}")
        return
    out = Path(args.out) if args.out else (OUT_LIVE if args.live else OUT)
    count = args.count if args.count is not None else (36 if args.live else 200)
    robots = (NEW_ARMS if args.robots == "new" else tuple(args.robots.split(","))) if args.robots else None
    unknown = sorted(set(robots or ()) - set(ARMS))
    if unknown:
        raise SystemExit(f"unknown arms {unknown}; known: {', '.join(ARMS)}")
    families = (ALL_FAMILIES if args.families == "all" else tuple(args.families.split(","))) if args.families else None
    start = time.perf_counter()
    labels = generate(out, count, args.seed, args.live, args.jobs, robots, families)
    obstacles = [(n, o) for n, v in labels.items() for o in v]
    print(f"{'family':<14} {'scen.':>5} {'obst.':>5} {'collide':>7} {'clear':>5} {'near':>5}")
    for fam in sorted({family(n) for n in labels}):
        mine = [o for n, o in obstacles if family(n) == fam]
        hits = sum(o["collision"] for o in mine)
        clear = sum(not o["collision"] and o["min_distance"] > 0.05 for o in mine)
        print(f"{fam:<14} {sum(family(n) == fam for n in labels):>5} {len(mine):>5} {hits:>7} {clear:>5} "
              f"{len(mine) - hits - clear:>5}")
    hits = sum(o["collision"] for _, o in obstacles)
    clear = sum(not o["collision"] and o["min_distance"] > 0.05 for _, o in obstacles)
    print(f"{len(labels)} scenarios, {len(obstacles)} obstacles, {hits} labelled collisions, {clear} clear; "
          f"{time.perf_counter() - start:.0f} s -> {out}")


if __name__ == "__main__":
    main()
