"""The executed clearance: the true distance between a robot's executed motion and an obstacle's actual motion.

What the demo's speed-advice picture shows, computed from what the simulated controller did, never from the
watchdog's verdict: pinocchio FK of the executed joint positions, the convex hull of every geometry of the
URDF's collision model (coal), and the obstacle's solid ellipsoid (its centre, extents and growth at each
instant, in its segment's frame), coal's signed distance between them (<= 0: contact). bench/reference.py
computes the same from the raw scenario, independently; test_situations_advice.py holds one against the other.
"""

from __future__ import annotations

import numpy as np

from paci_watchdog.core.capsules import geometry_vertices
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.obstacles import ObstaclePrediction


def _hulls(robot: RobotModel) -> list[tuple[int, object]]:
    """(parent joint, convex coal shape in that joint's frame) per collision geometry."""
    import coal

    if robot.collision_model is None:
        raise ValueError(f"robot '{robot.name}' has no collision model: no clearance to compute")
    out = []
    for g in robot.collision_model.geometryObjects:
        points = coal.StdVec_Vec3s()
        points.extend(np.asarray(p, dtype=float) for p in geometry_vertices(g))
        out.append((int(g.parentJoint), coal.Convex.convexHull(points, False, "Qt")))
    return out


def executed_clearance(robot: RobotModel, coords: np.ndarray, times: np.ndarray,
                       obstacle: ObstaclePrediction) -> np.ndarray:
    """Signed distance (m) per instant between the robot at coordinates `coords` (T, ncoord: the executed motion,
    as Plan.positions_at gives it) and `obstacle` at wall times `times` (T,, its own clock). One coal call per
    instant and geometry: a few thousand for a demo run."""
    import coal
    import pinocchio as pin

    times = np.asarray(times, dtype=float)
    q = robot.to_pinocchio_q(np.asarray(coords, dtype=float))
    centres, extents = obstacle.centre_and_extents(times)
    semi = 0.5 * extents + obstacle.growth(times)[:, None]
    frames = obstacle.frames[obstacle.segment_index(times)]
    hulls = _hulls(robot)
    data = robot.model.createData()
    request = coal.DistanceRequest()
    request.enable_signed_distance = True
    out = np.empty(len(times))
    for k in range(len(times)):
        pin.forwardKinematics(robot.model, data, q[k])
        ellipsoid = coal.Ellipsoid(*semi[k])
        pose = coal.Transform3s(frames[k], centres[k])
        out[k] = min(coal.distance(hull, coal.Transform3s(data.oMi[joint].rotation, data.oMi[joint].translation),
                                   ellipsoid, pose, request, coal.DistanceResult()) for joint, hull in hulls)
    return out
