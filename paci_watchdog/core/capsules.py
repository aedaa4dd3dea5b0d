"""Bounding capsules of collision geometry: containing hulls of pinocchio/coal shapes and the capsule fitted to them.

Pure core (numpy, pinocchio, coal). The safety claim rests here: every point of a link's collision geometry lies
inside its capsule (test_model, test_arms check every mesh vertex), so a capsule-obstacle distance is a lower bound.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.limits import MAX_LENGTH  # robot geometry beyond it is as malformed as an obstacle's


@dataclass(frozen=True)
class Capsule:
    """A segment A-B with radius, fixed in the frame of its parent joint."""

    joint: int  # pinocchio joint index the capsule moves with (0 = universe, static)
    a: np.ndarray  # (3,) in joint frame
    b: np.ndarray  # (3,) in joint frame
    radius: float
    name: str


def check_capsules(capsules: list[Capsule]) -> None:
    """A capsule with a negative or non-finite radius or ends (a URDF cylinder of radius -0.05) is refused: it
    would make the link smaller than nothing, or every distance NaN."""
    for c in capsules:  # NaN fails every comparison
        if not (0.0 <= c.radius <= MAX_LENGTH and (np.abs(c.a) <= MAX_LENGTH).all()
                and (np.abs(c.b) <= MAX_LENGTH).all()):
            raise InputError(f"collision geometry '{c.name}' has a negative, non-finite or huge size (capsule "
                             f"radius {c.radius:g}, ends {np.asarray(c.a).tolist()}, {np.asarray(c.b).tolist()}; "
                             f"the limit is {MAX_LENGTH:g} m)")


def geometry_vertices(geometry_object: pin.GeometryObject) -> np.ndarray:
    """Points (V, 3) in the parent joint's frame whose convex hull contains the geometry."""
    import coal

    geom = geometry_object.geometry
    if isinstance(geom, coal.Box):
        h = np.asarray(geom.halfSide, dtype=float)
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        local = signs * h
    elif isinstance(geom, coal.Sphere):
        local = _sphere_hull(np.zeros(3), geom.radius)
    elif isinstance(geom, coal.Capsule):
        local = np.vstack([_sphere_hull(np.array([0, 0, -geom.halfLength]), geom.radius),
                           _sphere_hull(np.array([0, 0, geom.halfLength]), geom.radius)])
    elif isinstance(geom, coal.Cylinder):
        local = _cylinder_hull(geom.radius, geom.halfLength)
    elif isinstance(geom, coal.Ellipsoid):
        local = _sphere_hull(np.zeros(3), 1.0) * np.asarray(geom.radii, dtype=float)
    elif hasattr(geom, "vertices") and callable(geom.vertices):
        local = np.asarray(geom.vertices(), dtype=float).reshape(-1, 3)
        if local.size == 0:
            raise InputError(f"collision geometry '{geometry_object.name}' has no vertices")
    else:
        raise InputError(f"collision geometry '{geometry_object.name}' has unsupported type {type(geom).__name__}")
    placement = geometry_object.placement
    return local @ np.asarray(placement.rotation).T + np.asarray(placement.translation)


def _sphere_hull(centre: np.ndarray, radius: float) -> np.ndarray:
    """Corners of the cube circumscribing a sphere: a loose but containing hull for other shapes."""
    dirs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    return centre + dirs * radius


def _cylinder_hull(radius: float, half_length: float) -> np.ndarray:
    """Vertices of a prism circumscribing a cylinder (16-gon scaled by 1/cos(pi/16))."""
    angles = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    rim = radius / np.cos(np.pi / 16)
    ring = np.stack([rim * np.cos(angles), rim * np.sin(angles)], axis=1)
    top = np.column_stack([ring, np.full(16, half_length)])
    bottom = np.column_stack([ring, np.full(16, -half_length)])
    return np.vstack([top, bottom])


def fit_capsule(points: np.ndarray, rounding: float = 0.0) -> tuple[np.ndarray, np.ndarray, float]:
    """A capsule (a, b, radius) containing every point: principal axis, tightest radius, shrunk ends.

    radius = largest distance to the principal axis; each end is pulled in as far as every point
    stays inside its end sphere, so the capsule is much tighter than the axis-aligned box. rounding: how far
    the true points may lie from the given ones, added to the radius.
    """
    centre = points.mean(axis=0)
    rel = points - centre
    if len(points) < 2 or np.allclose(rel, 0.0):
        return centre.copy(), centre.copy(), 1e-6
    _, _, vt = np.linalg.svd(rel, full_matrices=False)
    axis = vt[0]
    along = rel @ axis
    perp = np.linalg.norm(rel - along[:, None] * axis, axis=1)
    radius = float(perp.max()) * (1 + 1e-9) + 1e-9
    slack = np.sqrt(np.maximum(radius**2 - perp**2, 0.0))
    lo = float(np.min(along + slack))
    hi = float(np.max(along - slack))
    if lo > hi:  # all points fit in one sphere around the centre of the axis
        mid = 0.5 * (lo + hi)
        lo = hi = mid
        radius = float(np.linalg.norm(rel - mid * axis, axis=1).max()) * (1 + 1e-9) + 1e-9
    return centre + lo * axis, centre + hi * axis, radius + rounding  # the ends fitted to the points as given


def capsule_for(geometry_object: pin.GeometryObject) -> Capsule:
    """The capsule of one collision geometry in its parent joint's frame.

    Spheres, capsules and cylinders have an exact (or exactly containing) capsule on their own axis;
    meshes and other shapes get the capsule fitted to their vertices.
    """
    import coal

    geom = geometry_object.geometry
    placement = geometry_object.placement
    rot, pos = np.asarray(placement.rotation), np.asarray(placement.translation)
    joint, name = int(geometry_object.parentJoint), geometry_object.name
    if isinstance(geom, coal.Sphere):
        return Capsule(joint, pos.copy(), pos.copy(), float(geom.radius), name)
    if isinstance(geom, (coal.Capsule, coal.Cylinder)):  # a cylinder lies inside the capsule of its axis
        axis = rot @ np.array([0.0, 0.0, float(geom.halfLength)])
        return Capsule(joint, pos - axis, pos + axis, float(geom.radius), name)
    vertices = geometry_vertices(geometry_object)
    # a mesh's vertices come through assimp in single precision: the file's own (to the nanometre, e.g. Kinova's
    # and Baxter's COLLADA meshes) may lie up to 2^-24 of their size (in the mesh frame) from them
    size = float(np.abs(vertices).max(initial=0.0)) + float(np.linalg.norm(pos))
    rounding = np.sqrt(3.0) * 2.0**-23 * size if hasattr(geom, "vertices") else 0.0
    a, b, radius = fit_capsule(vertices, rounding)
    return Capsule(joint, a, b, radius, name)


def fit_capsules(collision_model: pin.GeometryModel) -> list[Capsule]:
    """One capsule per collision geometry, in its parent joint's frame, containing its convex hull."""
    return [capsule_for(g) for g in collision_model.geometryObjects]
