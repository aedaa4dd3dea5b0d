"""An exact reference, independent of the core: dense time steps, exact convex-hull distances (coal).

Follows ../shared/scenarios/README.md to the letter: q(t) linear in joint space, the convex hull of
every collision geometry of pinocchio's COLLISION model, the solid growing ellipsoid in its
gravity-aligned frame, contact where the signed distance is <= 0, on 2 ms steps. It shares no
code with paci_watchdog's geometry (only the YAML reader), so it can judge it.

usage: .venv/bin/python bench/reference.py [SCENARIO.yaml ...]   (prints labels as JSON)
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

STEP = 0.002


@dataclass
class RobotGeometry:
    """Convex hulls of the collision geometries and their bounding spheres in the joint frames."""

    model: pin.Model
    geom: pin.GeometryModel
    hulls: list
    centres: np.ndarray  # (G, 3) bounding sphere centre in the geometry frame
    radii: np.ndarray  # (G,)


def robot_geometry(model: pin.Model, geom: pin.GeometryModel) -> RobotGeometry:
    hulls, centres, radii = [], [], []
    for obj in geom.geometryObjects:
        g = obj.geometry
        if isinstance(g, coal.Box):
            hull = g
            h = np.asarray(g.halfSide)
            pts = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        else:
            g.buildConvexHull(True, "Qt")
            hull = g.convex
            pts = np.asarray(g.vertices())
        centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        hulls.append(hull)
        centres.append(centre)
        radii.append(float(np.linalg.norm(pts - centre, axis=1).max()))
    return RobotGeometry(model, geom, hulls, np.array(centres), np.array(radii))


def frames(positions: np.ndarray, roll: float) -> np.ndarray:
    """(S-1, 3, 3) columns T, N, B per sample segment, by the scenario README's rules."""
    n = max(len(positions) - 1, 1)
    seg = np.diff(positions, axis=0) if len(positions) > 1 else np.zeros((1, 3))
    moving = [i for i in range(n) if np.linalg.norm(seg[i]) > 1e-12]
    out = np.empty((n, 3, 3))
    for i in range(n):
        earlier = [j for j in moving if j <= i]
        later = [j for j in moving if j > i]
        src = earlier[-1] if earlier else (later[0] if later else None)
        t = seg[src] / np.linalg.norm(seg[src]) if src is not None else np.array([1.0, 0.0, 0.0])
        nrm = np.cross([0.0, 0.0, 1.0], t)
        nrm = np.array([1.0, 0.0, 0.0]) if np.linalg.norm(nrm) < 1e-9 else nrm / np.linalg.norm(nrm)
        b = np.cross(t, nrm)
        c, s = np.cos(roll), np.sin(roll)
        out[i] = np.column_stack([t, c * nrm + s * b, -s * nrm + c * b])
    return out


def label(robot: RobotGeometry, times: np.ndarray, q: np.ndarray, obstacle: dict, step: float = STEP,
          sample_times: np.ndarray | None = None) -> dict:
    """The labels of one obstacle: collision, first time, at-risk segments, min signed distance.

    sample_times replaces the dense steps (e.g. the plan's own waypoints, for the baseline that
    checks exact geometry only there)."""
    model, geom = robot.model, robot.geom
    data, gdata = model.createData(), pin.GeometryData(geom)
    st = np.asarray(obstacle["times"], float)
    sp = np.asarray(obstacle["positions"], float)
    lo, hi = max(times[0], st[0]), min(times[-1], st[-1])
    result = {"id": obstacle["id"], "collision": False, "first_collision_time": None, "at_risk_segments": [],
              "min_distance": float("inf")}
    if hi < lo:
        return result
    k0 = int(np.ceil((lo - times[0]) / step - 1e-9))
    k1 = int(np.floor((hi - times[0]) / step + 1e-9))
    ts = times[0] + step * np.arange(k0, k1 + 1)
    if sample_times is not None:
        ts = np.asarray(sample_times, dtype=float)
    ts = ts[(ts >= lo - 1e-12) & (ts <= hi + 1e-12)]
    if len(ts) == 0:
        if sample_times is not None:
            return result
        ts = np.array([lo])
    seg = np.clip(np.searchsorted(times, ts, side="right") - 1, 0, len(times) - 2)
    s = ((ts - times[seg]) / (times[seg + 1] - times[seg]))[:, None]
    qs = q[seg] * (1 - s) + q[seg + 1] * s
    centre = np.column_stack([np.interp(ts, st, sp[:, i]) for i in range(3)])
    fr = frames(sp, obstacle["roll"])[np.clip(np.searchsorted(st, ts, side="right") - 1, 0, max(len(st) - 2, 0))]
    g = obstacle["growth_rate"] * np.maximum(ts - st[0], 0.0)
    semi = 0.5 * np.array([obstacle["depth"], obstacle["width"], obstacle["height"]])[None, :] + g[:, None]
    # world bounding spheres of every geometry at every step, for pruning only
    spheres = np.empty((len(ts), len(robot.hulls), 3))
    placements = []
    for i, qi in enumerate(qs):
        pin.updateGeometryPlacements(model, data, geom, gdata, qi)
        mats = [(np.array(m.rotation), np.array(m.translation)) for m in gdata.oMg]
        placements.append(mats)
        spheres[i] = [r @ c + p for (r, p), c in zip(mats, robot.centres, strict=True)]
    lower = np.linalg.norm(spheres - centre[:, None, :], axis=2) - robot.radii[None, :] - semi.max(axis=1)[:, None]
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    best = float("inf")
    contact = np.zeros(len(ts), dtype=bool)
    order = np.argsort(lower, axis=None)
    for flat in order:
        i, j = divmod(int(flat), len(robot.hulls))
        if lower[i, j] > 0.0 and lower[i, j] > best:
            break  # no remaining pair can touch or beat the best distance
        if contact[i] and lower[i, j] > best:
            continue
        rot, pos = placements[i][j]
        res = coal.DistanceResult()
        d = coal.distance(robot.hulls[j], coal.Transform3s(rot, pos), coal.Ellipsoid(*semi[i]),
                          coal.Transform3s(fr[i], centre[i]), req, res)
        best = min(best, d)
        if d <= 0.0:
            contact[i] = True
    result["min_distance"] = best
    if contact.any():
        hit = ts[contact]
        result["collision"] = True
        result["first_collision_time"] = round(float(hit[0]), 6)
        segs = set()
        for t in hit:
            for i in range(len(times) - 1):
                if times[i] - 1e-12 <= t <= times[i + 1] + 1e-12:
                    segs.add(i)
        result["at_risk_segments"] = sorted(segs)
    return result


def obstacle_dicts(scenario) -> list[dict]:
    return [{"id": o.id, "times": o.times, "positions": o.positions, "roll": o.roll, "growth_rate": o.growth_rate,
             "width": o.width, "height": o.height, "depth": o.depth} for o in scenario.obstacles]


def label_loaded(scenario, waypoints_only: bool = False) -> list[dict]:
    """Labels of a loaded scenario; waypoints_only: exact checks at the plan's points only (baseline)."""
    robot = _geometry(scenario.robot)
    sample = scenario.plan.times if waypoints_only else None
    return [label(robot, scenario.plan.times, scenario.plan.q, o, sample_times=sample)
            for o in obstacle_dicts(scenario)]


def label_scenario(path: str) -> tuple[str, list[dict]]:
    """Label one scenario file (robot loaded once per model name)."""
    from paci_watchdog.scenario import load_scenario

    sc = load_scenario(path)
    return sc.name, label_loaded(sc)


_CACHE: dict[int, RobotGeometry] = {}


def _geometry(robot) -> RobotGeometry:
    key = id(robot.model)
    if key not in _CACHE:
        _CACHE[key] = robot_geometry(robot.model, robot.collision_model)
    return _CACHE[key]


if __name__ == "__main__":
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1]))
    print(json.dumps(dict(label_scenario(p) for p in sys.argv[1:]), indent=1))
