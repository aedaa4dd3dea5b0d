"""The exact reference, independent of the product: dense time steps, exact convex-hull distances (coal).

Implements scenario format version 2 (test/scenarios/README.md) from the raw YAML, to the letter:
- robot motion as the Jazzy joint_trajectory_controller samples the plan: per segment linear,
  cubic Hermite or quintic by which fields both ends carry, the approach segment (index -1) from
  `robot.initial_positions` at rest when points[0].t > 0;
- joints mapped by name onto the pinocchio model (fixed_joints, else neutral), pinocchio FK;
- the convex hull of every geometry of pinocchio's COLLISION model;
- the solid ellipsoid of each obstacle: centre and per-sample size interpolated linearly, held at
  the first sample before it and the last after it, growing from the first sample's t on, in the
  gravity-aligned motion frame rolled about the direction of motion;
- an `execution` block maps wall time t to trajectory time
  tau = w0 + max(0, t - w0 - start_delay) * speed_scale, the window ending when tau reaches the
  last point; label times are wall times;
- contact where coal's signed distance is <= 0, on 2 ms steps from the window's start.
A key the format does not define where it stands is refused (ValueError), not read as an absent one.
It imports nothing from paci_watchdog, so it can judge it.

usage: .venv/bin/python -m bench.reference FILE.yaml ...       print the labels as JSON
       .venv/bin/python -m bench.reference --check [DIR ...]   compare with DIR/labels.json (default:
                                                               test/scenarios and test/scenarios/live)
       .venv/bin/python -m bench.reference --advice [DIR ...]  per-scale labels (speed advice) against
                                                               DIR/advice.json (default: test/scenarios/advice)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import yaml

STEP = 0.002
EPS = 1e-9  # time tolerance (s) for segment membership and window ends
REPO = Path(__file__).resolve().parents[1]
DEFAULT_DIRS = (REPO / "test" / "scenarios", REPO / "test" / "scenarios" / "live")


# ------------------------------------------------------------------------------------------- robot
@dataclass
class Robot:
    """A pinocchio model, its COLLISION geometry as convex shapes, and bounding spheres for pruning."""

    model: pin.Model
    geom: pin.GeometryModel
    shapes: list  # convex coal shapes in the geometry frames
    centres: np.ndarray  # (G, 3) bounding-sphere centre in the geometry frame
    radii: np.ndarray  # (G,)

    def configurations(self, spec: dict, joint_names: list[str], positions: np.ndarray) -> np.ndarray:
        """Full model configurations (P, nq) for plan positions (P, len(joint_names)), by joint name."""
        base = pin.neutral(self.model).copy()
        for name, value in (spec.get("fixed_joints") or {}).items():
            self._set(base[None, :], name, np.array([float(value)]))
        q = np.repeat(base[None, :], len(positions), axis=0)
        positions = np.asarray(positions, dtype=float)
        for j, name in enumerate(joint_names):
            self._set(q, name, positions[:, j])
        return q

    def _set(self, q: np.ndarray, name: str, angle: np.ndarray) -> None:
        """q[:, joint] = angle; a continuous joint (pinocchio's unbounded revolute, nq=2) as (cos, sin)."""
        joint = self._joint(name)
        if joint.nq == 2 and joint.nv == 1:
            q[:, joint.idx_q], q[:, joint.idx_q + 1] = np.cos(angle), np.sin(angle)
        else:
            q[:, joint.idx_q] = angle

    def _joint(self, name: str):
        if not self.model.existJointName(name):
            raise ValueError(f"joint '{name}' is not in the model")
        joint = self.model.joints[self.model.getJointId(name)]
        if joint.nv != 1 or joint.nq not in (1, 2):
            raise ValueError(f"joint '{name}' has {joint.nq} configuration values; only 1-dof joints")
        return joint

    def placements(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotation (P, G, 3, 3) and translation (P, G, 3) of every geometry (pinocchio FK)."""
        data, gdata = self.model.createData(), pin.GeometryData(self.geom)
        count, ngeom = len(q), len(self.shapes)
        rot, pos = np.empty((count, ngeom, 3, 3)), np.empty((count, ngeom, 3))
        for i, qi in enumerate(q):
            pin.updateGeometryPlacements(self.model, data, self.geom, gdata, qi)
            for j, m in enumerate(gdata.oMg):
                h = m.homogeneous
                rot[i, j], pos[i, j] = h[:3, :3], h[:3, 3]
        return rot, pos


def _convex(geometry) -> tuple[object, np.ndarray]:
    """A convex coal shape for one collision geometry, and points spanning it (for a bounding sphere)."""
    if isinstance(geometry, coal.Box):
        h = np.asarray(geometry.halfSide)
        return geometry, np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
    if isinstance(geometry, coal.Sphere):
        r = geometry.radius
        return geometry, np.vstack([np.eye(3), -np.eye(3)]) * r
    if isinstance(geometry, (coal.Capsule, coal.Cylinder)):
        r, h = geometry.radius, geometry.halfLength
        return geometry, np.array([[x * r, y * r, z * h] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    if isinstance(geometry, coal.Ellipsoid):
        return geometry, np.vstack([np.diag(geometry.radii), -np.diag(geometry.radii)])
    geometry.buildConvexHull(True, "Qt")
    return geometry.convex, np.asarray(geometry.vertices())


@lru_cache(maxsize=8)
def load_robot(model: str | None = None, urdf: str | None = None, package_dirs: tuple[str, ...] = ()) -> Robot:
    """An example-robot-data robot by name, or a URDF file, with its COLLISION model."""
    if urdf is not None:
        dirs = list(package_dirs) + [os.path.dirname(os.path.abspath(urdf))]
        pmodel, geom, _ = pin.buildModelsFromUrdf(urdf, dirs, geometry_types=[pin.COLLISION, pin.VISUAL])
    else:
        import example_robot_data as erd

        loaded = erd.load(model or "ur5")
        pmodel, geom = loaded.model, loaded.collision_model
    shapes, centres, radii = [], [], []
    for obj in geom.geometryObjects:
        shape, pts = _convex(obj.geometry)
        centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        shapes.append(shape)
        centres.append(centre)
        radii.append(float(np.linalg.norm(pts - centre, axis=1).max()))
    return Robot(pmodel, geom, shapes, np.array(centres), np.array(radii))


def robot_of(data: dict, base_dir: str = ".") -> Robot:
    spec = data.get("robot") or {}
    urdf = spec.get("urdf")
    dirs = tuple(d if os.path.isabs(d) else os.path.join(base_dir, d) for d in spec.get("package_dirs", []))
    if urdf is not None and not os.path.isabs(urdf):
        urdf = os.path.join(base_dir, urdf)
    return load_robot(spec.get("model", None if urdf else "ur5"), urdf, dirs)


# -------------------------------------------------------------------------------------- the motion
def _field(point: dict, key: str) -> np.ndarray | None:
    """A point's velocities/accelerations, None when absent or empty (as trajectory_msgs has it)."""
    value = point.get(key)
    return None if value is None or len(value) == 0 else np.asarray(value, dtype=float)


def _segment(p0, v0, a0, p1, v1, a1, duration: float) -> np.ndarray:
    """(6, J) power-series coefficients in s = t - t_start of one controller segment.

    Linear when an end has no velocities; cubic Hermite (positions and velocities at both ends)
    when both have velocities and an end lacks accelerations; quintic (positions, velocities and
    accelerations at both ends) when both have them. Solved from the boundary conditions."""
    c = np.zeros((6, len(p0)))
    c[0] = p0
    T = duration
    if v0 is None or v1 is None:
        c[1] = (p1 - p0) / T
        return c
    c[1] = v0
    if a0 is None or a1 is None:
        # p(T) = p1, p'(T) = v1 for c2, c3
        m = np.array([[T**2, T**3], [2 * T, 3 * T**2]])
        c[2:4] = np.linalg.solve(m, np.vstack([p1 - p0 - v0 * T, v1 - v0]))
        return c
    c[2] = 0.5 * a0
    # p(T) = p1, p'(T) = v1, p''(T) = a1 for c3, c4, c5
    m = np.array([[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]])
    rhs = np.vstack([p1 - p0 - v0 * T - 0.5 * a0 * T**2, v1 - v0 - a0 * T, a1 - a0])
    c[3:6] = np.linalg.solve(m, rhs)
    return c


@dataclass
class Motion:
    """The executed plan: polynomial pieces in trajectory time, and the wall-time mapping."""

    starts: np.ndarray  # (K,) piece start times (trajectory time)
    ends: np.ndarray  # (K,)
    coeffs: np.ndarray  # (K, 6, J)
    index: np.ndarray  # (K,) plan segment index of each piece (-1: the approach)
    w0: float  # window start (trajectory time = wall time)
    w1: float  # last point (trajectory time)
    delay: float = 0.0
    scale: float = 1.0

    @property
    def wall_end(self) -> float:
        return self.w0 + self.delay + (self.w1 - self.w0) / self.scale

    def tau(self, wall: np.ndarray) -> np.ndarray:
        return np.minimum(self.w0 + np.maximum(0.0, wall - self.w0 - self.delay) * self.scale, self.w1)

    def positions(self, tau: np.ndarray) -> np.ndarray:
        """Plan joint positions (P, J) at trajectory times tau (clamped to the window)."""
        tau = np.clip(tau, self.starts[0], self.ends[-1])
        k = np.clip(np.searchsorted(self.starts, tau, side="right") - 1, 0, len(self.starts) - 1)
        s = (tau - self.starts[k])[:, None]
        c = self.coeffs[k]  # (P, 6, J)
        out = c[:, 5]
        for m in range(4, -1, -1):  # Horner
            out = out * s + c[:, m]
        return out

    def segments(self, tau: float) -> list[int]:
        """Plan segments whose closed interval holds trajectory time tau."""
        hit = (self.starts - EPS <= tau) & (tau <= self.ends + EPS)
        return [int(i) for i in self.index[hit]]


def continuous_of(robot: Robot, names: list[str]) -> list[bool]:
    """Per plan joint: a URDF continuous joint (pinocchio's unbounded revolute: RUBX.., RevoluteUnbounded..)."""
    shorts = [robot.model.joints[robot.model.getJointId(n)].shortname() for n in names]
    return ["RUB" in short or "Unbounded" in short for short in shorts]


def _wrapped(start: np.ndarray, target: np.ndarray, wrap: list[bool]) -> np.ndarray:
    """Version 3: a continuous joint's approach start moved by whole turns to within pi of points[0] (at exactly
    pi the way points[0] lies), as the controller's wraparound_joint."""
    out = start.copy()
    for j, w in enumerate(wrap):
        if w:
            d = (target[j] - start[j] + np.pi) % (2 * np.pi) - np.pi
            if abs(abs(d) - np.pi) < 1e-9:
                d = abs(d) if target[j] > start[j] else -abs(d)
            out[j] = target[j] - d
    return out


def motion_of(data: dict, wrap: list[bool] | None = None) -> Motion:
    """wrap: per plan joint, a continuous joint (version 3; None: none)."""
    spec, plan = data.get("robot") or {}, data["plan"]
    pts = plan["points"]
    t = [float(p["t"]) for p in pts]
    pos = [np.asarray(p["positions"], dtype=float) for p in pts]
    vel = [_field(p, "velocities") for p in pts]
    acc = [_field(p, "accelerations") for p in pts]
    starts, ends, coeffs, index = [], [], [], []
    init = spec.get("initial_positions")
    approach = init is not None and t[0] > 0
    if approach:
        p0 = _wrapped(np.asarray(init, dtype=float), pos[0], wrap or [])
        zero = np.zeros_like(p0)
        # version 3: the start state's velocities and accelerations where it has them, else zeros where point 0
        # carries the field
        given_v, given_a = spec.get("initial_velocities"), spec.get("initial_accelerations")
        v0 = np.asarray(given_v, dtype=float) if given_v is not None else (None if vel[0] is None else zero)
        a0 = np.asarray(given_a, dtype=float) if given_a is not None else (None if acc[0] is None else zero)
        starts.append(0.0), ends.append(t[0]), index.append(-1)
        coeffs.append(_segment(p0, v0, a0, pos[0], vel[0], acc[0], t[0]))
    for i in range(len(pts) - 1):
        duration = t[i + 1] - t[i]
        if duration <= 0:
            continue  # an empty segment: never sampled
        starts.append(t[i]), ends.append(t[i + 1]), index.append(i)
        coeffs.append(_segment(pos[i], vel[i], acc[i], pos[i + 1], vel[i + 1], acc[i + 1], duration))
    if not coeffs:  # a single point: the robot stands there
        c = np.zeros((6, len(pos[0])))
        c[0] = pos[0]
        starts, ends, coeffs, index = [t[0]], [t[0]], [c], [0]
    ex = data.get("execution") or {}
    return Motion(np.array(starts), np.array(ends), np.array(coeffs), np.array(index),
                  0.0 if approach else t[0], t[-1], float(ex.get("start_delay", 0.0)),
                  float(ex.get("speed_scale", 1.0)))


# ---------------------------------------------------------------------------------- the obstacles
def _frame(tangent: np.ndarray, roll: float) -> np.ndarray:
    """Columns T, N, B: N = normalize(z x T) (+x when T is vertical), B = T x N, N and B rolled about T."""
    n = np.cross([0.0, 0.0, 1.0], tangent)
    n = np.array([1.0, 0.0, 0.0]) if np.linalg.norm(n) < 1e-9 else n / np.linalg.norm(n)
    b = np.cross(tangent, n)
    c, s = np.cos(roll), np.sin(roll)
    return np.column_stack([tangent, c * n + s * b, -s * n + c * b])


@dataclass
class Obstacle:
    id: str
    times: np.ndarray  # (S,)
    centres: np.ndarray  # (S, 3)
    extents: np.ndarray  # (S, 3) full depth, width, height per sample
    growth_rate: float
    frames: np.ndarray  # (max(S-1, 1), 3, 3) the frame on each sample segment

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rotation (P, 3, 3), centre (P, 3) and semi-axes (P, 3) at times t (held outside the samples)."""
        ts = self.times
        if len(ts) == 1:
            i = np.zeros(len(t), dtype=int)
            a = np.zeros(len(t))
            nxt = i
        else:
            tc = np.clip(t, ts[0], ts[-1])
            i = np.clip(np.searchsorted(ts, tc, side="right") - 1, 0, len(ts) - 2)
            span = ts[i + 1] - ts[i]
            a = np.where(span > 0, (tc - ts[i]) / np.where(span > 0, span, 1.0), 0.0)
            nxt = i + 1
        a2 = a[:, None]
        centre = (1 - a2) * self.centres[i] + a2 * self.centres[nxt]
        extent = (1 - a2) * self.extents[i] + a2 * self.extents[nxt]
        semi = extent / 2 + self.growth_rate * np.maximum(0.0, t - ts[0])[:, None]
        return self.frames[i], centre, semi


def obstacle_of(spec: dict) -> Obstacle:
    size = spec["size"]
    width, height = float(size["width"]), float(size["height"])
    base = np.array([float(size.get("depth", min(width, height))), width, height])
    samples = spec["samples"]
    ts = np.array([float(s["t"]) for s in samples])
    cs = np.array([[float(v) for v in s["position"]] for s in samples])
    ext = []
    for s in samples:
        own = s.get("size") or {}
        ext.append([float(own.get(k, base[j])) for j, k in enumerate(("depth", "width", "height"))])
    roll = float(spec.get("roll", 0.0))
    # the frame of each sample segment: its own direction, else the nearest earlier moving segment,
    # then the nearest later one, else +x
    seg = np.diff(cs, axis=0)
    moving = [j for j in range(len(seg)) if np.linalg.norm(seg[j]) > 1e-9]
    frames = []
    for i in range(max(len(seg), 1)):
        earlier = [j for j in moving if j <= i]
        later = [j for j in moving if j > i]
        src = earlier[-1] if earlier else (later[0] if later else None)
        tangent = np.array([1.0, 0.0, 0.0]) if src is None else seg[src] / np.linalg.norm(seg[src])
        frames.append(_frame(tangent, roll))
    return Obstacle(str(spec["id"]), ts, cs, np.array(ext), float(spec.get("growth_rate", 0.0)), np.array(frames))


# ------------------------------------------------------------------------------------------ labels
def _distances(robot: Robot, rot, pos, frames, centres, semi) -> tuple[np.ndarray, float]:
    """Contact per step and the least signed distance, exactly (coal), pruned by bounding spheres."""
    spheres = np.einsum("pgij,gj->pgi", rot, robot.centres) + pos
    lower = np.linalg.norm(spheres - centres[:, None, :], axis=2) - robot.radii[None, :] - semi.max(axis=1)[:, None]
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    best = float("inf")
    contact = np.zeros(len(centres), dtype=bool)
    ngeom = lower.shape[1]
    ellipsoids = {}
    for flat in np.argsort(lower, axis=None):
        i, j = divmod(int(flat), ngeom)
        bound = lower[i, j]
        if bound > 0.0 and bound > best:
            break  # no remaining pair can touch or beat the best distance
        if contact[i] and bound > best:
            continue
        if i not in ellipsoids:
            ellipsoids[i] = (coal.Ellipsoid(*semi[i]), coal.Transform3s(frames[i], centres[i]))
        shape, pose = ellipsoids[i]
        d = coal.distance(robot.shapes[j], coal.Transform3s(rot[i, j], pos[i, j]), shape, pose, req,
                          coal.DistanceResult())
        best = min(best, d)
        if d <= 0.0:
            contact[i] = True
    return contact, best


def wall_steps(motion: Motion) -> np.ndarray:
    """The 2 ms steps of the window in wall time, from its start to its end."""
    n = int(np.floor((motion.wall_end - motion.w0) / STEP + EPS))
    return motion.w0 + STEP * np.arange(n + 1)


# The keys the format defines where they stand (items of a list: "[]"), robot.urdf/package_dirs included. A
# misspelt optional key must not be labelled as absent (a linear segment, a default depth): refused instead.
FORMAT_KEYS = {
    "": {"name", "robot", "plan", "obstacles", "execution"},
    "robot": {"model", "fixed_joints", "initial_positions", "initial_velocities", "initial_accelerations", "urdf",
              "package_dirs"},
    "plan": {"joint_names", "points"}, "plan.points[]": {"t", "positions", "velocities", "accelerations"},
    "obstacles[]": {"id", "size", "growth_rate", "roll", "samples"}, "obstacles[].size": {"width", "height", "depth"},
    "obstacles[].samples[]": {"t", "position", "size"}, "obstacles[].samples[].size": {"width", "height", "depth"},
    "execution": {"start_delay", "speed_scale"},
}


def refuse_unknown_keys(node, place: str = "") -> None:
    """ValueError for the first key of a raw scenario that FORMAT_KEYS does not hold at its place."""
    if isinstance(node, list):
        for item in node:
            refuse_unknown_keys(item, place + "[]")
    elif isinstance(node, dict) and place in FORMAT_KEYS:
        for key, value in node.items():
            if key not in FORMAT_KEYS[place]:
                raise ValueError(f"unknown key {key!r} in {place or 'the scenario'}")
            refuse_unknown_keys(value, f"{place}.{key}" if place else key)


def label_data(data: dict, base_dir: str = ".", check_times: np.ndarray | None = None) -> list[dict]:
    """Labels of every obstacle of one raw scenario (a parsed YAML mapping).

    check_times replaces the dense steps (e.g. the plan's own waypoints, for the baseline that
    checks exact geometry only there)."""
    refuse_unknown_keys(data)
    robot = robot_of(data, base_dir)
    motion = motion_of(data, continuous_of(robot, data["plan"]["joint_names"]))
    wall = wall_steps(motion) if check_times is None else np.asarray(check_times, dtype=float)
    tau = motion.tau(wall)
    q = robot.configurations(data.get("robot") or {}, data["plan"]["joint_names"], motion.positions(tau))
    rot, pos = robot.placements(q)
    out = []
    for spec in data.get("obstacles") or []:
        obstacle = obstacle_of(spec)
        frames, centres, semi = obstacle.at(wall)
        contact, best = _distances(robot, rot, pos, frames, centres, semi)
        result = {"id": obstacle.id, "collision": bool(contact.any()), "first_collision_time": None,
                  "at_risk_segments": [], "min_distance": float(best)}
        if contact.any():
            result["first_collision_time"] = round(float(wall[contact][0]), 6)
            result["at_risk_segments"] = sorted({s for k in np.flatnonzero(contact) for s in motion.segments(tau[k])})
        out.append(result)
    return out


LADDER = (1.0, 0.75, 0.5, 0.25, 0.0)  # the default speed_scale_ladder (issue 30)


def scaled_steps(motion: Motion, scale: float, step: float = STEP) -> tuple[np.ndarray, np.ndarray]:
    """Speed advice (version 3): the 2 ms wall steps of the plan run at `scale` from the window's start w0 and
    their trajectory times tau = w0 + scale (t - w0), until the plan ends at that scale; scale 0 (stop) holds
    the start pose (tau = w0) over [w0, w1]."""
    end = motion.w1 if scale <= 0 else motion.w0 + (motion.w1 - motion.w0) / scale
    wall = motion.w0 + step * np.arange(int(np.floor((end - motion.w0) / step + EPS)) + 1)
    return wall, np.minimum(motion.w0 + scale * (wall - motion.w0), motion.w1)


def label_scales(data: dict, ladder: tuple[float, ...] = LADDER, base_dir: str = ".", step: float = STEP) -> dict:
    """Per-scale labels of one raw scenario (the speed advice's truth, the format of advice.json): per ladder
    value (key repr(float)) clear of every obstacle or not, the least signed distance over the run and its first
    contact time; and the safe speed scale, the largest clear ladder value or -1 when none is. An `execution`
    block is refused: a run at a speed scale replaces it. A coarser `step` only screens (bench/generate.py)."""
    refuse_unknown_keys(data)
    if data.get("execution"):
        raise ValueError("per-scale labels are for scenarios without an execution block")
    robot = robot_of(data, base_dir)
    motion = motion_of(data, continuous_of(robot, data["plan"]["joint_names"]))
    obstacles = [obstacle_of(spec) for spec in data.get("obstacles") or []]
    per_scale = {}
    for scale in ladder:
        wall, tau = scaled_steps(motion, float(scale), step)
        if scale <= 0:  # one pose: FK once, the same placement at every step
            tau = tau[:1]
        q = robot.configurations(data.get("robot") or {}, data["plan"]["joint_names"], motion.positions(tau))
        rot, pos = robot.placements(q)
        rot, pos = np.broadcast_to(rot, (len(wall), *rot.shape[1:])), np.broadcast_to(pos, (len(wall), *pos.shape[1:]))
        best, first = float("inf"), None
        for obstacle in obstacles:
            contact, d = _distances(robot, rot, pos, *obstacle.at(wall))
            best = min(best, d)
            if contact.any():
                t = round(float(wall[contact][0]), 6)
                first = t if first is None else min(first, t)
        per_scale[repr(float(scale))] = {"clear": first is None, "min_distance": best, "first_collision_time": first}
    clear = [float(s) for s in ladder if per_scale[repr(float(s))]["clear"]]
    return {"per_scale": per_scale, "safe_speed_scale": max(clear) if clear else -1.0}


def waypoint_times(data: dict) -> np.ndarray:
    """The baseline's check times: the window's start and the plan's points (trajectory time)."""
    motion = motion_of(data)
    return np.unique(np.concatenate([[motion.w0], [float(p["t"]) for p in data["plan"]["points"]]]))


def read(path: str | Path) -> dict:
    with open(path, encoding="utf-8") as handle:
        return yaml.safe_load(handle)


def label_file(path: str | Path) -> tuple[str, list[dict]]:
    """(name, labels) of one scenario file."""
    data = read(path)
    return str(data.get("name", Path(path).stem)), label_data(data, os.path.dirname(os.path.abspath(path)))


label_scenario = label_file


# ------------------------------------------------------------------------------------------- check
FAMILIES = ("normal", "time_shift", "standing", "static_robot", "spline", "overshoot", "approach", "short_horizon",
            "sizes", "plain")


def family(name: str) -> str:
    """A scenario's family: the end of its name (before a trailing `_exec`), e.g. `short_horizon`."""
    base = name[: -len("_exec")] if name.endswith("_exec") else name
    for fam in sorted(FAMILIES, key=len, reverse=True):
        if base == fam or base.endswith("_" + fam):
            return fam
    return base.rsplit("_", 1)[-1]


def mismatches(mine: list[dict], theirs: list[dict], distance_tol: float = 1e-3) -> list[str]:
    """What differs between computed and stored labels of one scenario (empty: they agree)."""
    if [o["id"] for o in mine] != [o["id"] for o in theirs]:
        return [f"obstacle ids {[o['id'] for o in mine]} != {[o['id'] for o in theirs]}"]
    out = []
    for a, b in zip(mine, theirs, strict=True):
        where = a["id"]
        if a["collision"] != b["collision"]:
            out.append(f"{where}: collision {a['collision']} != {b['collision']} (min distance "
                       f"{a['min_distance']:.4f} vs {b['min_distance']:.4f})")
            continue
        if abs(a["min_distance"] - b["min_distance"]) > distance_tol:
            out.append(f"{where}: min_distance {a['min_distance']:.5f} != {b['min_distance']:.5f}")
        if b["collision"]:
            if abs(a["first_collision_time"] - b["first_collision_time"]) > STEP + 1e-6:
                out.append(f"{where}: first_collision_time {a['first_collision_time']} != {b['first_collision_time']}")
            if sorted(a["at_risk_segments"]) != sorted(b["at_risk_segments"]):
                out.append(f"{where}: at_risk_segments {a['at_risk_segments']} != {b['at_risk_segments']}")
    return out


def label_files(paths: list[Path], jobs: int = 2) -> dict[str, list[dict]]:
    """Labels of many files, on `jobs` processes (order kept)."""
    if jobs <= 1 or len(paths) <= 1:
        return dict(label_file(p) for p in paths)
    import multiprocessing as mp

    with mp.get_context("fork").Pool(jobs) as pool:
        return dict(pool.map(label_file, paths, chunksize=1))


def check(dirs: list[Path], jobs: int = 2) -> int:
    """Recompute every label of each DIR/labels.json and print the mismatches; returns their count."""
    total = 0
    for d in dirs:
        stored = json.loads((d / "labels.json").read_text())
        start = time.perf_counter()
        paths = sorted(d.glob("*.yaml"))
        mine = label_files(paths, jobs)
        bad, per_family = 0, {}
        for name in sorted(set(stored) | set(mine)):
            fam = per_family.setdefault(family(name), [0, 0])
            fam[0] += 1
            if name not in mine or name not in stored:
                problems = [f"only in {'labels.json' if name in stored else 'the files'}"]
            else:
                problems = mismatches(mine[name], stored[name])
            if problems:
                fam[1] += 1
                bad += 1
                for p in problems:
                    print(f"MISMATCH {name} {p}")
        families = ", ".join(f"{f} {n - b}/{n}" for f, (n, b) in sorted(per_family.items()))
        print(f"{d}: {len(mine)} scenarios, {bad} mismatching ({families}); {time.perf_counter() - start:.0f} s")
        total += bad
    return total


def check_advice(dirs: list[Path]) -> int:
    """Recompute each DIR/advice.json (per-scale labels) and print what differs; returns the count."""
    total = 0
    for d in dirs:
        stored = json.loads((d / "advice.json").read_text())
        bad, worst = 0, 0.0
        for name, theirs in sorted(stored["scenarios"].items()):
            mine = label_scales(read(d / f"{name}.yaml"), tuple(stored["ladder"]), str(d))
            for key, label in theirs["per_scale"].items():
                worst = max(worst, abs(mine["per_scale"][key]["min_distance"] - label["min_distance"]))
                if mine["per_scale"][key]["clear"] != label["clear"]:
                    bad += 1
                    print(f"MISMATCH {name} scale {key}: clear {mine['per_scale'][key]['clear']} != {label['clear']}")
            if mine["safe_speed_scale"] != theirs["safe_speed_scale"]:
                bad += 1
                print(f"MISMATCH {name}: safe_speed_scale {mine['safe_speed_scale']} != {theirs['safe_speed_scale']}")
        print(f"{d}: {len(stored['scenarios'])} scenarios, {bad} mismatching, largest min_distance difference "
              f"{worst:.2e} m")
        total += bad
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="*", help="scenario files (print labels) or, with --check, corpus folders")
    ap.add_argument("--check", action="store_true", help="compare with each folder's labels.json")
    ap.add_argument("--advice", action="store_true", help="compare per-scale labels with each folder's advice.json")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    args = ap.parse_args()
    if args.advice:
        count = check_advice([Path(p) for p in args.paths] or [REPO / "test" / "scenarios" / "advice"])
        print(f"mismatches: {count}")
        sys.exit(1 if count else 0)
    if args.check:
        count = check([Path(p) for p in args.paths] or list(DEFAULT_DIRS), args.jobs)
        print(f"mismatches: {count}")
        sys.exit(1 if count else 0)
    print(json.dumps(label_files([Path(p) for p in args.paths], args.jobs), indent=1))


if __name__ == "__main__":
    main()
