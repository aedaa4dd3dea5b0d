"""Scenarios, simulated controller and executed truth for the live replan and speed-advice cells
(bench/live_replan.py; issues 29 and 30). No ROS here: the truth is computed offline, from what the
simulated controller actually did, with the exact reference's geometry (bench/reference.py, imported).

The controller is a small transliteration of how the Jazzy joint_trajectory_controller samples a plan:
per segment linear, cubic Hermite or quintic by what both ends carry; a new plan replaces the running
one from the controller's commanded state at receipt (positions, velocities and accelerations: open
loop, the simulated robot follows its command exactly) to points[0] at stamp + points[0].time_from_start;
speed scaling advances trajectory time `rate` seconds per second.

Replan scenarios: a UR5 plan A (min-jerk sampled, cubic or quintic) is replaced at `switch_time`, while
the arm moves fast, by a plan B whose first point lies 0.8-1.4 s ahead near where the arm is going, so
that the approach from the moving state overshoots. A hand, predicted from the switch on, moves into
where that moving approach goes (collision) or stays away from it (clear).
Advice scenarios: a UR5 sweep and a person crossing the arm's path at the time the full-speed plan is
there, kept when a slower scale of the ladder lets them pass (per-scale labels from the same truth).

usage: .venv/bin/python -m bench.live_scenarios_replan [--out out/live_replan] [--seed 29]
       [--collide 10] [--clear 6] [--advice 6]     (writes OUT/replan.yaml, OUT/advice.yaml)
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

if __package__ in (None, ""):  # run as a file: the repository root on the path, as `-m` has it
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import yaml

from bench import reference as ref

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
          "wrist_3_joint"]
LADDER = (1.0, 0.75, 0.5, 0.25, 0.0)
CLEAR_MARGIN = 0.10  # m: a run clear by more than this and flagged is a false alarm
HAND = {"width": 0.14, "height": 0.22, "depth": 0.14}  # depth = width: round about the vertical, any heading
PERSON = {"width": 0.5, "height": 1.0, "depth": 0.3}
FOREARM = {"width": 0.12, "height": 0.12, "depth": 0.3}
WARN_ROOM = 0.45  # s from the switch to the first contact at least: a warning 0.3 s ahead leaves the node 0.15 s


# --------------------------------------------------------------------------------- the controller
@dataclass
class Spline:
    """Polynomial pieces in trajectory time: (K,) starts and ends, (K, 6, J) power coefficients, segment index."""

    starts: np.ndarray
    ends: np.ndarray
    coeffs: np.ndarray
    index: np.ndarray

    def state(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations at trajectory time tau (held at rest outside the pieces)."""
        if tau >= self.ends[-1] or tau < self.starts[0]:
            p = self.positions(np.array([tau]))[0]
            return p, np.zeros_like(p), np.zeros_like(p)
        k = max(int(np.searchsorted(self.starts, tau, side="right")) - 1, 0)
        c, s = self.coeffs[k], max(tau - self.starts[k], 0.0)
        powers = s ** np.arange(6)
        p = powers @ c
        v = (np.arange(1, 6) * powers[:5]) @ c[1:]
        a = (np.arange(2, 6) * np.arange(1, 5) * powers[:4]) @ c[2:]
        return p, v, a

    def positions(self, tau: np.ndarray) -> np.ndarray:
        """(P, J) positions at trajectory times tau, held outside the pieces."""
        motion = ref.Motion(self.starts, self.ends, self.coeffs, self.index, float(self.starts[0]),
                            float(self.ends[-1]))
        return motion.positions(np.asarray(tau, dtype=float))

    def segment_at(self, tau: float) -> int:
        k = int(np.clip(np.searchsorted(self.starts, tau, side="right") - 1, 0, len(self.starts) - 1))
        return int(self.index[k])


def _field(point: dict, key: str) -> np.ndarray | None:
    value = point.get(key)
    return None if not value else np.asarray(value, dtype=float)


def spline_of(points: list[dict], stamp: float = 0.0,
              start: tuple[float, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None) -> Spline:
    """The controller's pieces of a plan stamped at `stamp` (trajectory time); `start` = (time, state) of
    the controller at receipt: the approach (index -1) from that state to points[0], the state's velocities
    and accelerations used where points[0] carries them (the controller's own state has them all)."""
    t = [stamp + float(p["t"]) for p in points]
    pos = [np.asarray(p["positions"], dtype=float) for p in points]
    vel = [_field(p, "velocities") for p in points]
    acc = [_field(p, "accelerations") for p in points]
    starts, ends, coeffs, index = [], [], [], []
    if start is not None and t[0] > start[0]:
        t_r, (p0, v0, a0) = start
        starts.append(t_r)
        ends.append(t[0])
        index.append(-1)
        coeffs.append(ref._segment(p0, None if vel[0] is None else v0, None if acc[0] is None else a0,
                                   pos[0], vel[0], acc[0], t[0] - t_r))
    for i in range(len(points) - 1):
        starts.append(t[i])
        ends.append(t[i + 1])
        index.append(i)
        coeffs.append(ref._segment(pos[i], vel[i], acc[i], pos[i + 1], vel[i + 1], acc[i + 1], t[i + 1] - t[i]))
    return Spline(np.array(starts), np.array(ends), np.array(coeffs), np.array(index))


@dataclass
class Controller:
    """The simulated controller: one spline from wall time 0 on (standing at its start before), trajectory time
    advancing `rate` s per s (speed scaling), a new plan replacing the running one from the commanded state.
    `changes` records (wall t, tau, rate) at every change of rate, for the truth."""

    spline: Spline
    rate: float = 1.0
    changes: list[tuple[float, float, float]] = field(default_factory=list)
    replaced_at: float | None = None

    def __post_init__(self) -> None:
        self.changes = [(0.0, 0.0, self.rate)]

    def tau(self, t: float) -> float:
        return float(self.taus(np.array([t]))[0])

    def taus(self, wall: np.ndarray) -> np.ndarray:
        """Trajectory time at each wall time (0 before the start), from the recorded changes."""
        out = np.zeros(len(wall))
        for t_c, tau_c, rate in self.changes:
            out = np.where(wall >= t_c, tau_c + rate * (wall - t_c), out)
        return np.minimum(out, self.spline.ends[-1])

    def set_rate(self, t: float, rate: float) -> None:
        """Speed scaling from wall time t on (before the start: the rate it starts at)."""
        if rate == self.rate:
            return
        if t <= 0.0:
            self.changes = [(0.0, 0.0, rate)]
        else:
            self.changes.append((t, self.tau(t), rate))
        self.rate = rate

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Commanded positions, velocities, accelerations (per wall second) at wall time t."""
        tau = self.tau(t)
        p, v, a = self.spline.state(tau)
        moving = t >= 0.0 and tau < self.spline.ends[-1] and tau >= self.spline.starts[0]
        scale = self.rate if moving else 0.0
        return p, v * scale, a * scale**2

    def replace(self, t: float, points: list[dict], stamp: float) -> None:
        """A new plan received at wall time t, stamped `stamp` (rate 1: trajectory time is wall time)."""
        self.spline = spline_of(points, stamp, (t, self.state(t)))
        self.replaced_at = t

    def done(self, t: float) -> bool:
        return self.tau(t) >= self.spline.ends[-1]


# ------------------------------------------------------------------------------------------ truth
def executed(robot: ref.Robot, q: np.ndarray, wall: np.ndarray, obstacle: dict) -> dict:
    """Truth of one executed motion: positions q (P, J) at wall times against the obstacle's actual motion."""
    rot, pos = robot.placements(robot.configurations({}, JOINTS, q))
    frames, centres, semi = ref.obstacle_of(obstacle).at(wall)
    contact, best = ref._distances(robot, rot, pos, frames, centres, semi)
    first = float(wall[contact][0]) if contact.any() else None
    return {"collision": bool(contact.any()), "first_collision_time": first, "min_distance": float(best)}


def steps(t0: float, t1: float) -> np.ndarray:
    return t0 + ref.STEP * np.arange(int(np.floor((t1 - t0) / ref.STEP + 1e-9)) + 1)


def replan_truth(robot: ref.Robot, scn: dict, received: float | None = None) -> dict:
    """The executed truth of a replan run whose plan B reached the controller at `received` (default: at the
    switch). The hand exists from the switch on."""
    received = scn["switch_time"] if received is None else received
    plan_a, plan_b = spline_of(scn["plan_a"]["points"]), replan_controller(scn, received).spline
    wall = steps(scn["switch_time"], scn["end_time"])
    q = np.where((wall < received)[:, None], plan_a.positions(wall), plan_b.positions(wall))
    return executed(robot, q, wall, scn["obstacles"][0])


def replan_controller(scn: dict, received: float | None = None) -> Controller:
    """The controller after plan B replaced plan A at `received` (trajectory time = wall time)."""
    ctl = Controller(spline_of(scn["plan_a"]["points"]))
    ctl.replace(scn["switch_time"] if received is None else received, scn["plan_b"]["points"], scn["switch_time"])
    return ctl


def tracking_error(scn: dict) -> float:
    """The largest per-joint distance of the executed motion from every pose of plan B approached from rest
    (what a watchdog assuming the robot at rest could match it with, at any time): above tracking_tolerance
    such a watchdog would call the robot off its plan."""
    ts = scn["switch_time"]
    p = spline_of(scn["plan_a"]["points"]).state(ts)[0]
    wall = np.arange(ts, scn["end_time"], 0.01)
    executed = replan_controller(scn).spline.positions(wall)
    rest = spline_of(scn["plan_b"]["points"], ts, (ts, (p, np.zeros_like(p), np.zeros_like(p)))).positions(wall)
    return float(np.abs(executed[:, None, :] - rest[None, :, :]).max(axis=2).min(axis=1).max())


def scaled_truth(robot: ref.Robot, spline: Spline, obstacle: dict, scale: float) -> dict:
    """The advice semantics: the plan run at a constant speed scale from w0 = 0 (0: standing over [0, w1])."""
    w1 = float(spline.ends[-1])
    wall = steps(0.0, w1 / scale if scale > 0 else w1)
    return executed(robot, spline.positions(np.minimum(scale * wall, w1)), wall, obstacle)


# -------------------------------------------------------------------------------------- generation
def min_jerk_points(q0: np.ndarray, q1: np.ndarray, duration: float, count: int, t0: float,
                    accelerations: bool) -> list[dict]:
    """`count` points of a min-jerk motion q0 -> q1 (rest to rest), exact velocities (and accelerations)."""
    out = []
    for k in range(count):
        x = k / (count - 1)
        d = q1 - q0
        p = q0 + d * (10 * x**3 - 15 * x**4 + 6 * x**5)
        v = d * (30 * x**2 - 60 * x**3 + 30 * x**4) / duration
        a = d * (60 * x - 180 * x**2 + 120 * x**3) / duration**2
        point = {"t": round(t0 + x * duration, 6), "positions": p.round(6).tolist(), "velocities": v.round(6).tolist()}
        if accelerations:
            point["accelerations"] = a.round(6).tolist()
        out.append(point)
    return out


def _pose(rng: np.random.Generator) -> np.ndarray:
    return np.array([rng.uniform(-1.0, 1.0), rng.uniform(-1.9, -1.1), rng.uniform(0.9, 1.8),
                     rng.uniform(-2.0, -1.2), rng.uniform(-1.8, -1.3), rng.uniform(-1.0, 1.0)])


def _sweep(rng: np.random.Generator, start: np.ndarray) -> np.ndarray:
    sign = rng.choice([-1.0, 1.0])
    return start + np.array([sign * rng.uniform(1.4, 2.2), rng.uniform(-0.4, 0.4), rng.uniform(-0.5, 0.5),
                             rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.5, 0.5)])


def _centres(robot: ref.Robot, q: np.ndarray) -> np.ndarray:
    """(P, G, 3) world centres of the geometries' bounding spheres."""
    rot, pos = robot.placements(robot.configurations({}, JOINTS, q))
    return np.einsum("pgij,gj->pgi", rot, robot.centres) + pos


def _hand(target: np.ndarray, heading: np.ndarray, speed: float, t_from: float, t_at: float) -> dict:
    """A hand reaching in horizontally at `speed` along `heading` to `target` at t_at, then drawn back the way it
    came for as long (and held there)."""
    start = target - heading * speed * (t_at - t_from)
    return {"id": "hand", "size": dict(HAND), "growth_rate": 0.0,
            "samples": [{"t": round(t, 6), "position": c.round(6).tolist()}
                        for t, c in ((t_from, start), (t_at, target), (2 * t_at - t_from, start))]}


def replan_scenario(robot: ref.Robot, rng: np.random.Generator, collide: bool, name: str) -> dict | None:
    """One replan scenario (None when the draw does not give the case asked for)."""
    quintic = bool(rng.integers(2))
    duration_a = rng.uniform(2.2, 3.0)
    a0 = _pose(rng)
    plan_a = min_jerk_points(a0, _sweep(rng, a0), duration_a, 6, 0.0, quintic)
    ts = round(rng.uniform(0.4, 0.55) * duration_a, 3)
    p, v, _ = spline_of(plan_a).state(ts)
    t0 = round(rng.uniform(0.8, 1.4), 3)
    # half keep going the way the arm moves, half change course (a step aside or back): the approach from the
    # moving state first carries on the old way, more than tracking_tolerance from the one from rest
    course = rng.uniform() < 0.5
    step = np.concatenate([rng.normal(size=3), np.zeros(3)])
    step *= rng.uniform(0.2, 0.4) / np.linalg.norm(step) if course else 0.15 / np.abs(step).max()
    b0 = p + (rng.uniform(-0.2, 0.1) if course else rng.uniform(0.2, 0.5)) * v * t0 + step
    b1 = b0 + np.array([rng.uniform(-1.0, 1.0), rng.uniform(-0.3, 0.3), rng.uniform(-0.4, 0.4), 0.0, 0.0, 0.0])
    duration_b = rng.uniform(1.4, 1.9)
    plan_b = min_jerk_points(b0, b1, duration_b, 5, t0, quintic)
    scn: dict = {"name": name, "robot": {"model": "ur5"}, "quintic": quintic,
           "plan_a": {"joint_names": JOINTS, "points": plan_a}, "switch_time": ts,
           "plan_b": {"joint_names": JOINTS, "points": plan_b}, "end_time": round(ts + t0 + duration_b + 0.3, 3)}
    # the moving approach against the one from rest (what a watchdog assuming the robot at rest checks)
    wall = steps(ts, ts + t0)
    moving = spline_of(plan_b, ts, (ts, spline_of(plan_a).state(ts))).positions(wall)
    rest = spline_of(plan_b, ts, (ts, (p, np.zeros(6), np.zeros(6)))).positions(wall)
    scn["approach_deviation_rad"] = round(float(np.abs(moving - rest).max()), 4)
    scn["course_change"] = bool(course)
    cm, cr = _centres(robot, moving), _centres(robot, rest)
    apart = np.linalg.norm(cm - cr, axis=2)[:, 3:7]  # forearm and wrists
    late = wall >= ts + WARN_ROOM + 0.1
    if not late.any():
        return None
    k, g = np.unravel_index(int(np.argmax(np.where(late[:, None], apart, -1.0))), apart.shape)
    out = cm[k, g + 3] - cr[k, g + 3]  # where the moving approach goes beyond the one from rest
    if np.linalg.norm(out) < 1e-3:
        return None
    out /= np.linalg.norm(out)
    reach = robot.radii[g + 3] + 0.5 * HAND["width"]
    # collision: grazed by the moving approach near its farthest; clear: well beyond it
    target = cm[k, g + 3] + out * (reach + (rng.uniform(-0.05, -0.02) if collide else rng.uniform(0.2, 0.35)))
    heading = -np.append(out[:2], 0.0)
    heading = heading / np.linalg.norm(heading) if np.linalg.norm(heading) > 1e-3 else np.array([1.0, 0.0, 0.0])
    scn["obstacles"] = [_hand(target, heading, rng.uniform(0.2, 0.6), ts, float(wall[k]))]
    truth = replan_truth(robot, scn)
    if collide != truth["collision"]:
        return None
    if collide and truth["first_collision_time"] < ts + WARN_ROOM:
        return None  # too soon after the switch for a warning 0.3 s ahead
    if not collide and truth["min_distance"] < CLEAR_MARGIN + 0.05:
        return None
    rest_wall = steps(ts, scn["end_time"])
    at_rest = spline_of(plan_b, ts, (ts, (p, np.zeros(6), np.zeros(6)))).positions(rest_wall)
    scn["truth"] = truth
    scn["at_rest_tracking_error_rad"] = round(tracking_error(scn), 4)
    scn["truth_if_at_rest"] = executed(robot, at_rest, rest_wall, scn["obstacles"][0])
    return scn


def advice_scenario(robot: ref.Robot, rng: np.random.Generator, name: str) -> dict | None:
    """A sweep and a person crossing the arm's path when the full-speed plan is there; kept when the plan at
    full speed collides and some slower moving scale of the ladder is clear by CLEAR_MARGIN."""
    duration = rng.uniform(2.4, 3.2)
    q0 = _pose(rng)
    points = min_jerk_points(q0, _sweep(rng, q0), duration, 6, 0.0, bool(rng.integers(2)))
    spline = spline_of(points)
    tx = rng.uniform(0.3, 0.5) * duration
    wall = np.array([tx - 0.05, tx, tx + 0.05])
    c = _centres(robot, spline.positions(wall))
    g = int(rng.choice([4, 5]))  # a wrist
    px, motion = c[1, g], c[2, g] - c[0, g]
    motion[2] = 0.0
    radius = float(np.linalg.norm(px[:2]))
    # a person (torso) where the wrist reaches far enough for them to pass the robot's foot, else a forearm
    person = radius > 0.8 and rng.uniform() < 0.5
    size, clearance = (PERSON, 0.75) if person else (FOREARM, 0.4)
    if np.linalg.norm(motion) < 1e-3 or radius < clearance + 0.05:
        return None
    # a walk through px on a line passing the base axis at `clearance` or more (the robot's foot and shoulder
    # stay clear), mostly in the direction the arm sweeps: a slower arm stays behind them
    radial = np.append(px[:2] / radius, 0.0)
    sweep = np.sign(np.dot(np.cross(radial, motion), [0.0, 0.0, 1.0])) or 1.0
    alpha = rng.uniform(np.arcsin(clearance / radius), np.pi - np.arcsin(clearance / radius))
    direction = sweep * (1.0 if rng.uniform() < 0.8 else -1.0)
    u = np.cos(alpha) * radial + direction * np.sin(alpha) * np.cross([0.0, 0.0, 1.0], radial)
    speed = rng.uniform(1.0, 1.5) if person else rng.uniform(0.5, 1.2)
    at = tx + rng.uniform(-0.3, 0.1)
    samples = [{"t": t, "position": (px + u * speed * (t - at)).round(6).tolist()} for t in (-1.0, 14.0)]
    crosser = {"id": "person" if person else "forearm", "size": dict(size), "growth_rate": 0.0, "samples": samples}
    full = scaled_truth(robot, spline, crosser, 1.0)
    if full["min_distance"] > -0.02:
        return None  # the plan at full speed must meet them
    scales = {"1.0": full, **{str(s): scaled_truth(robot, spline, crosser, s) for s in LADDER[1:]}}
    clear = [s for s in LADDER if not scales[str(s)]["collision"]]
    if not [s for s in (0.75, 0.5, 0.25) if scales[str(s)]["min_distance"] > CLEAR_MARGIN]:
        return None
    return {"name": name, "robot": {"model": "ur5"}, "plan": {"joint_names": JOINTS, "points": points},
            "obstacles": [crosser], "appears_at": -0.5, "scales": scales,
            "safe_speed_scale": clear[0] if clear else -1.0}


def corpus(collide: int, clear: int, advice: int, seed: int, tries: int = 400) -> dict[str, list[dict]]:
    """Deterministic per seed: `collide` + `clear` replan scenarios and `advice` crossing scenarios."""
    robot = ref.load_robot("ur5")
    rng = np.random.default_rng(seed)
    out: dict[str, list[dict]] = {"replan": [], "advice": []}
    for want, n in ((True, collide), (False, clear)):
        got = 0
        for _ in range(tries):
            if got == n:
                break
            name = f"r{seed}_{len(out['replan']):03d}_ur5_replan_{'collide' if want else 'clear'}"
            scn = replan_scenario(robot, rng, want, name)
            if scn is not None:
                out["replan"].append(scn)
                got += 1
    for _ in range(tries):
        if len(out["advice"]) == advice:
            break
        scn = advice_scenario(robot, rng, f"a{seed}_{len(out['advice']):03d}_ur5_advice")
        if scn is not None:
            out["advice"].append(scn)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ref.REPO / "out" / "live_replan")
    ap.add_argument("--seed", type=int, default=29)
    ap.add_argument("--collide", type=int, default=10)
    ap.add_argument("--clear", type=int, default=6)
    ap.add_argument("--advice", type=int, default=6)
    args = ap.parse_args()
    began = time.perf_counter()
    made = corpus(args.collide, args.clear, args.advice, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    for kind, scns in made.items():
        (args.out / f"{kind}.yaml").write_text(yaml.safe_dump(scns, sort_keys=False))
        print(f"{len(scns)} {kind} scenarios -> {args.out / (kind + '.yaml')}")
    print(f"({time.perf_counter() - began:.1f} s)")


if __name__ == "__main__":
    main()
