"""A seeded scenario generator with the shared corpus's semantics, labelled by the exact reference.

usage: .venv/bin/python bench/generate.py OUT_DIR [--count 200] [--seed 1]
Robots UR5 and Panda; random smooth plans (2 to 200 waypoints, 2-8 s); people, arms and objects
walking straight or curved, standing or reaching; most of them aimed at a point the robot passes,
at the same time (likely contact) or shifted in time (sweeps cross, times differ).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reference import label_loaded  # noqa: E402

from paci_watchdog.scenario import cached_robot, parse_scenario  # noqa: E402

ARMS = {"ur5": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
                "wrist_3_joint"],
        "panda": [f"panda_joint{i}" for i in range(1, 8)]}
FIXED = {"ur5": {}, "panda": {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}}
KINDS = {  # width, height, depth (m)
    "person": (0.45, 1.7, 0.3), "arm": (0.12, 0.12, 0.4), "hand": (0.1, 0.1, 0.18), "object": (0.3, 0.3, 0.3),
}


def _plan(rng, robot, name):
    joints = ARMS[name]
    idx = [robot.idx_q[j] for j in joints]
    lo = np.maximum(robot.model.lowerPositionLimit[idx], -3.0)
    hi = np.minimum(robot.model.upperPositionLimit[idx], 3.0)
    count = int(np.clip(np.round(np.exp(rng.uniform(np.log(2), np.log(200)))), 2, 200))
    duration = float(rng.uniform(2.0, 8.0))
    t = np.linspace(0.0, duration, count)
    vias = rng.uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo), size=(4, len(joints)))
    s = np.linspace(0, 1, 4)
    dense = np.column_stack([np.interp(t / duration, s, vias[:, j]) for j in range(len(joints))])
    smooth = dense + 0.15 * np.sin(2 * np.pi * t[:, None] / duration * rng.uniform(0.5, 2.0, len(joints)))
    return t, np.clip(smooth, lo, hi), joints


def _robot_point(robot, name, times, q, joints, t):
    """A point on the robot at time t (a random joint origin past the shoulder)."""
    import pinocchio as pin

    full = robot.neutral.copy()
    for k, v in FIXED[name].items():
        full[robot.idx_q[k]] = v
    seg = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
    a = (t - times[seg]) / (times[seg + 1] - times[seg])
    full[[robot.idx_q[j] for j in joints]] = q[seg] * (1 - a) + q[seg + 1] * a
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, full)
    joint = int(np.random.default_rng(int(t * 1000)).integers(2, len(joints) + 1))
    return np.array(data.oMi[joint].translation)


def _obstacle(rng, i, robot, name, times, q, joints):
    kind = str(rng.choice(list(KINDS), p=[0.45, 0.2, 0.15, 0.2]))
    width, height, depth = KINDS[kind]
    duration = times[-1]
    t_meet = float(rng.uniform(0.1, 0.9) * duration)
    target = _robot_point(robot, name, times, q, joints, t_meet)
    if kind == "person":
        target[2] = 0.85 if rng.random() < 0.7 else target[2]
    mode = str(rng.choice(["straight", "curved", "standing", "reaching"], p=[0.4, 0.25, 0.15, 0.2]))
    timing = str(rng.choice(["same", "shifted", "miss"], p=[0.4, 0.3, 0.3]))
    shift = {"same": 0.0, "shifted": float(rng.choice([-1, 1]) * rng.uniform(1.0, 3.0)), "miss": 0.0}[timing]
    away = rng.normal(size=3) * np.array([1, 1, 0.2])
    away *= rng.uniform(0.5, 1.3) / max(np.linalg.norm(away), 1e-9)
    aim = target + (away if timing == "miss" else rng.normal(size=3) * 0.03)
    speed = float(rng.uniform(0.3, 1.5))
    t0 = max(0.0, t_meet + shift - rng.uniform(1.0, 3.0))
    t1 = min(duration + 0.5, t_meet + shift + rng.uniform(0.5, 2.0))
    ts = np.round(np.arange(t0, t1 + 1e-9, 0.1), 3)
    if len(ts) < 2:
        ts = np.array([t0, t0 + 0.1])
    tau = ts - (t_meet + shift)
    heading = rng.uniform(0, 2 * np.pi)
    direction = np.array([np.cos(heading), np.sin(heading), 0.0])
    if mode == "straight":
        pos = aim + np.outer(tau * speed, direction)
    elif mode == "curved":
        radius = rng.uniform(0.8, 2.0)
        ang = tau * speed / radius
        side = np.cross([0, 0, 1.0], direction)
        pos = aim + radius * (np.outer(np.sin(ang), direction) + np.outer(1 - np.cos(ang), side))
    elif mode == "standing":
        pos = np.repeat(aim[None, :], len(ts), axis=0)
    else:  # reaching: moves in towards the aim point and back out
        out = aim + 0.7 * direction
        w = np.clip(1.0 - np.abs(tau) / max(np.abs(tau).max(), 1e-6), 0, 1)
        pos = out + np.outer(w, aim - out)
    return {"id": f"{kind}_{i}", "size": {"width": width, "height": height, "depth": depth},
            "growth_rate": float(rng.choice([0.0, 0.02, 0.05, 0.1])), "roll": float(round(rng.normal(0, 0.15), 4)),
            "samples": [{"t": float(t), "position": [round(float(v), 5) for v in p]} for t, p in zip(ts, pos,
                                                                                                      strict=True)]}


def generate(out: Path, count: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    out.mkdir(parents=True, exist_ok=True)
    labels = {}
    for k in range(count):
        name = "ur5" if k % 2 == 0 else "panda"
        robot = cached_robot(name, None, ())
        times, q, joints = _plan(rng, robot, name)
        scenario_name = f"gen_{seed}_{k:04d}_{name}"
        data = {"name": scenario_name, "robot": {"model": name, "fixed_joints": FIXED[name]},
                "plan": {"joint_names": joints, "points": [{"t": round(float(t), 6),
                                                            "positions": [round(float(v), 6) for v in row]}
                                                           for t, row in zip(times, q, strict=True)]},
                "obstacles": [_obstacle(rng, i, robot, name, times, q, joints) for i in range(int(rng.integers(1, 4)))]}
        (out / f"{scenario_name}.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
        labels[scenario_name] = label_loaded(parse_scenario(data, scenario_name))
    (out / "labels.json").write_text(json.dumps(labels, indent=1))
    return labels


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--count", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    start = time.perf_counter()
    labels = generate(Path(args.out), args.count, args.seed)
    obstacles = [o for v in labels.values() for o in v]
    hits = sum(o["collision"] for o in obstacles)
    print(f"{len(labels)} scenarios, {len(obstacles)} obstacles, {hits} labelled collisions, "
          f"{sum(not o['collision'] and o['min_distance'] > 0.05 for o in obstacles)} clear; "
          f"{time.perf_counter() - start:.0f} s -> {args.out}")


if __name__ == "__main__":
    main()
