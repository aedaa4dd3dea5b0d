"""Robot model: pinocchio loading, batched forward kinematics, link chain and bounding capsules.

Pure core: imports neither rclpy nor any message package. Everything works on numpy arrays. The parts live
beside it: joints.py (joint kinds, axes, coordinates, the link chain), urdf_checks.py (what the URDF says that
pinocchio drops: joint types, mimic tags, <collision> elements it could not read), capsules.py (the capsule of
each collision geometry), capsule_fk.py (the sweep's FK of capsule ends); RobotModel puts them together.

Coordinates: every supported joint is a 1-dof joint with exactly ONE coordinate (an angle in rad for
revolute and continuous joints, metres for prismatic joints), at index ``idx_q[name]`` (the joint's
pinocchio ``idx_v``) of a vector of ``ncoord`` coordinates. Pinocchio's own configuration stores a
continuous joint as (cos, sin) (nq=2, nv=1); ``to_pinocchio_q`` converts. Plans follow the controller's
polynomials in these coordinates, so a continuous joint may turn past +-pi without a jump; only the
approach's start of a continuous joint is wrapped, as the controller does (``continuous``, plan.py).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from paci_watchdog.core import capsule_fk
from paci_watchdog.core.capsules import (
    Capsule,
    capsule_for,
    check_capsules,
    fit_capsule,
    fit_capsules,
    geometry_vertices,
)
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.joints import MIN_LINK_LENGTH, axis_rotation, build_chain, read_joints, root_frame_name
from paci_watchdog.core.urdf_checks import (
    Mimic,
    check_collisions_loaded,
    check_joint_types,
    links_without_collision,
    parse_mimic,
    resolve_mimic,
    urdf_joint_types,
    urdf_root,
)

MIMIC_TOLERANCE = 1e-6  # a plan value given for a mimic follower must match its leader's to this
# names other modules import from here (the model's one public face)
__all__ = ["MIMIC_TOLERANCE", "MIN_LINK_LENGTH", "Capsule", "Mimic", "RobotModel", "capsule_for", "fit_capsule",
           "fit_capsules", "geometry_vertices", "load_robot"]


@dataclass
class RobotModel:
    """A pinocchio model with what the sweeps need precomputed at load time."""

    model: pin.Model
    collision_model: pin.GeometryModel | None
    name: str
    urdf_xml: str | None = None
    capsules: list[Capsule] = field(default_factory=list)
    # collision_model is what the parser made of urdf_xml's <collision> elements (not a loader's own edit of it:
    # example-robot-data's panda_collision turns each cylinder and its end spheres into one capsule)
    collisions_from_urdf: bool = True

    def __post_init__(self) -> None:
        model = self.model
        self.joint_names: list[str] = [model.names[i] for i in range(1, model.njoints)]
        self.parents = np.array([model.parents[i] for i in range(model.njoints)], dtype=int)
        self._read_joints()
        urdf = urdf_root(self.urdf_xml)
        check_joint_types(self.joint_names, self.joint_is_continuous, urdf_joint_types(urdf))
        self.mimic: dict[str, Mimic] = resolve_mimic(parse_mimic(urdf), self.idx_q)
        self.links_without_collision = links_without_collision(urdf)
        if self.collisions_from_urdf:
            check_collisions_loaded(urdf, model, self.collision_model)
        follower = list(self.mimic.values())
        self._mimic_follower = np.array([self.idx_q[m.follower] for m in follower], dtype=int)
        self._mimic_leader = np.array([self.idx_q[m.leader] for m in follower], dtype=int)
        self._mimic_multiplier = np.array([m.multiplier for m in follower], dtype=float)
        self._mimic_offset = np.array([m.offset for m in follower], dtype=float)
        self.neutral = self.configurations([], np.zeros((1, 0)))[0]
        self._local_R = np.array([model.jointPlacements[i].rotation for i in range(model.njoints)])
        self._local_p = np.array([model.jointPlacements[i].translation for i in range(model.njoints)])
        self._chain = build_chain(model, self.parents, self._local_p, self._kind)
        self.links = self._chain.links
        self.root_frame = root_frame_name(model)
        if not self.capsules and self.collision_model is not None:
            self.capsules = fit_capsules(self.collision_model)
        self._build_capsules()

    # ----------------------------------------------------------------- joints
    def _read_joints(self) -> None:
        """Kind, axis and coordinate of every joint (joints.read_joints, which refuses joints that are not 1-dof)."""
        self._joints = table = read_joints(self.model)
        self._kind = table.kind  # per pinocchio joint index, 0 = universe
        self._axis = table.axis  # (njoints, 3) in the joint frame
        self.ncoord = table.ncoord
        self.idx_q: dict[str, int] = table.idx_q
        self.joint_q_index = table.joint_q_index
        self.joint_is_prismatic = table.joint_is_prismatic
        self.joint_is_continuous = table.joint_is_continuous
        self.coord_lower, self.coord_upper = table.coord_lower, table.coord_upper
        self._pin_single, self._pin_circle = table.pin_single, table.pin_circle

    def continuous(self, joint_names: Sequence[str]) -> np.ndarray:
        """Per joint name (bool array): a URDF `continuous` joint, whose approach start the controller moves by
        whole turns to lie within pi of the plan's first point (joint_trajectory_controller wraparound_joint)."""
        kinds = dict(zip(self.joint_names, self.joint_is_continuous, strict=True))
        unknown = [n for n in joint_names if n not in kinds]
        if unknown:
            raise InputError(f"unknown joint names {unknown}; model '{self.name}' has {self.joint_names}")
        return np.array([bool(kinds[n]) for n in joint_names], dtype=bool)

    def to_pinocchio_q(self, coords: np.ndarray) -> np.ndarray:
        """Pinocchio configurations (P, model.nq) for coordinates (P, ncoord): cos/sin for continuous joints."""
        coords = self._coords(coords)
        q = np.empty((coords.shape[0], self.model.nq))
        (q_single, c_single), (q_circle, c_circle) = self._pin_single, self._pin_circle
        q[:, q_single] = coords[:, c_single]
        q[:, q_circle] = np.cos(coords[:, c_circle])
        q[:, q_circle + 1] = np.sin(coords[:, c_circle])
        return q

    def configurations(self, joint_names: Sequence[str], positions: np.ndarray,
                       fixed_joints: Mapping[str, float] | None = None, *, derivative: bool = False) -> np.ndarray:
        """Map plan values (P, len(joint_names)) to full coordinate vectors (P, ncoord) by joint name.

        Joints the plan does not name take their ``fixed_joints`` value, else neutral (0). Mimic followers
        always follow their leader (multiplier * leader + offset); a plan or fixed value given for a
        follower is only accepted if it agrees with the leader, so a plan cannot silently split a coupled
        pair. With ``derivative=True`` the values are velocities, accelerations or polynomial coefficients:
        the map is then linear (base 0, fixed joints contribute 0, followers get multiplier * leader).
        """
        positions = np.asarray(positions, dtype=float)
        joint_names = list(joint_names)
        if positions.ndim != 2 or positions.shape[1] != len(joint_names):
            raise InputError(f"positions have shape {positions.shape}, expected (points, {len(joint_names)})")
        if len(set(joint_names)) != len(joint_names):
            dupes = sorted({n for n in joint_names if joint_names.count(n) > 1})
            raise InputError(f"duplicate joint names in plan: {dupes}")
        unknown = [n for n in joint_names if n not in self.idx_q]
        if unknown:
            raise InputError(f"unknown joint names {unknown}; model '{self.name}' has {self.joint_names}")
        fixed = dict(fixed_joints or {})
        for name, value in fixed.items():
            if name not in self.idx_q:
                raise InputError(f"unknown fixed joint '{name}'; model '{self.name}' has {self.joint_names}")
            if not np.isfinite(value):
                raise InputError(f"fixed joint '{name}' value is not finite: {value}")
        base = np.zeros(self.ncoord)
        if not derivative:
            for name, value in fixed.items():
                base[self.idx_q[name]] = float(value)
        q = np.repeat(base[None, :], positions.shape[0], axis=0)
        q[:, [self.idx_q[n] for n in joint_names]] = positions
        if not self.mimic:
            return q
        offset = 0.0 if derivative else self._mimic_offset
        expected = q[:, self._mimic_leader] * self._mimic_multiplier + offset  # (P, F)
        given = [(k, m, "plan") for k, m in enumerate(self.mimic.values()) if m.follower in joint_names]
        if not derivative:
            given += [(k, m, "fixed_joints") for k, m in enumerate(self.mimic.values())
                      if m.follower in fixed and m.follower not in joint_names]
        for k, mimic, source in given:
            error = np.abs(q[:, self._mimic_follower[k]] - expected[:, k])
            if error.max(initial=0.0) > MIMIC_TOLERANCE:
                p = int(np.argmax(error))
                raise InputError(
                    f"joint '{mimic.follower}' mimics '{mimic.leader}' ({mimic.follower} = {mimic.multiplier:g} * "
                    f"{mimic.leader}{'' if derivative else f' + {mimic.offset:g}'}): {source} gives "
                    f"{q[p, self._mimic_follower[k]]:.9g} at point {p} but '{mimic.leader}' gives "
                    f"{expected[p, k]:.9g}")
        q[:, self._mimic_follower] = expected
        return q

    def _coords(self, q: np.ndarray) -> np.ndarray:
        """Coordinates as (P, ncoord); a wrong width (e.g. a pinocchio nq vector) is an error, not a guess."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if q.ndim != 2 or q.shape[1] != self.ncoord:
            raise InputError(f"coordinates have shape {q.shape}, expected (points, {self.ncoord}) for model "
                             f"'{self.name}'")
        return q

    # -------------------------------------------------------------------- FK
    def joint_placements(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rotation (P, J, 3, 3) and origin (P, J, 3) of every joint for coordinates (P, ncoord).

        Batched over configurations: one numpy step per joint, never per configuration.
        """
        q = self._coords(q)
        count = q.shape[0]
        njoints = self.model.njoints
        rot = np.empty((count, njoints, 3, 3))
        pos = np.empty((count, njoints, 3))
        rot[:, 0] = np.eye(3)
        pos[:, 0] = 0.0
        for i in range(1, njoints):
            parent = self.parents[i]
            r_parent = rot[:, parent]
            r_local = np.broadcast_to(self._local_R[i], (count, 3, 3))
            p_local = np.broadcast_to(self._local_p[i], (count, 3))
            qi = q[:, self.joint_q_index[i - 1]]
            if self._kind[i] == "prismatic":
                # the joint origin slides along its axis expressed in the joint placement frame
                p_local = p_local + (self._local_R[i] @ self._axis[i])[None, :] * qi[:, None]
            else:
                r_local = r_local @ axis_rotation(self._axis[i], qi)
            rot[:, i] = r_parent @ r_local
            pos[:, i] = pos[:, parent] + np.einsum("pij,pj->pi", r_parent, p_local)
        return rot, pos

    def chain_points(self, q: np.ndarray) -> np.ndarray:
        """World positions (P, K, 3) of the paper's chain points: joint origins plus tool points."""
        rot, pos = self.joint_placements(q)
        chain = self._chain
        tools = pos[:, chain.tool_joint] + np.einsum("pkij,kj->pki", rot[:, chain.tool_joint], chain.tool_offset)
        return np.concatenate([pos, tools], axis=1)

    def capsule_ends(self, coords: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World endpoints A, B (3, C, P) of every capsule for coordinates given as (ncoord, P).

        The sweep's FK, coordinate-major so that every step is a whole-array operation over the P
        configurations (capsule_fk): the same transforms as `joint_placements` (rounding aside), without its
        (P, J, 3, 3) stack.
        """
        coords = np.asarray(coords, dtype=float)
        if coords.ndim != 2 or coords.shape[0] != self.ncoord:
            raise InputError(f"coordinates have shape {coords.shape}, expected ({self.ncoord}, points) for model "
                             f"'{self.name}'")
        return capsule_fk.capsule_ends(self._fk_steps, coords, len(self.capsules), self._prismatic_coords)

    # ------------------------------------------------------------ motion bound
    def capsule_reach_for(self, q_lo: np.ndarray, q_hi: np.ndarray) -> np.ndarray:
        """Per joint and capsule (njoints, C): how far a capsule point can move per unit of joint motion.

        Meaning: while the coordinates stay in the box [q_lo, q_hi] (each (ncoord,)), any point of capsule
        c moves by at most sum_j |dq_j| * reach[j, c] when the joints move by dq (straight in coordinates,
        which is how plans interpolate). Row j is joint j (pinocchio index; row 0, the universe, is 0):
        for a revolute or continuous joint an upper bound on the distance from its axis to the capsule,
        for a prismatic joint the length of its unit axis (1), for joints not above the capsule 0.

        A prismatic joint lengthens the chain above it; its travel is taken from the range the plan itself
        spans, not from the model's limits: plans may leave the limits, and limits may be infinite. Widen
        the range by any position uncertainty before calling. Only prismatic ranges must be finite.
        """
        q_lo, q_hi = self._coord_range(q_lo, "q_lo"), self._coord_range(q_hi, "q_hi")
        lo, hi = np.minimum(q_lo, q_hi), np.maximum(q_lo, q_hi)
        prismatic = np.flatnonzero(self.joint_is_prismatic) + 1
        coord = self.joint_q_index[prismatic - 1]
        bad = ~(np.isfinite(lo[coord]) & np.isfinite(hi[coord]))
        if bad.any():
            joint = self.model.names[int(prismatic[np.argmax(bad)])]
            c = coord[np.argmax(bad)]
            raise InputError(f"prismatic joint '{joint}' has a non-finite range [{lo[c]}, {hi[c]}]: its travel "
                             "cannot be bounded")
        # span[i]: the largest distance from joint parent(i)'s origin to joint i's origin over the range
        # (the distance is convex in the travel, so the largest is at an end of the range)
        span = np.linalg.norm(self._local_p, axis=1)
        if len(prismatic):
            slide = np.einsum("kij,kj->ki", self._local_R[prismatic], self._axis[prismatic])  # (Kp, 3)
            travel = np.stack([lo[coord], hi[coord]], axis=1)  # (Kp, 2)
            ends = self._local_p[prismatic, None, :] + slide[:, None, :] * travel[..., None]
            span[prismatic] = np.linalg.norm(ends, axis=-1).max(axis=1)
        # distance bound from joint j's origin to joint k's origin: the spans of the joints on (j, k]
        to_joint = (self._chain.strict_ancestor * span[None, :]) @ self._chain.ancestor_or_self  # (njoints, njoints)
        joints = self.capsule_joint
        above = self._chain.ancestor_or_self[:, joints]  # (njoints, C): joint j moves capsule c
        above[0] = False
        revolute_reach = to_joint[:, joints] + self._capsule_extent[None, :]
        per_unit = np.where(self._is_prismatic_row, np.linalg.norm(self._axis, axis=1), 0.0)[:, None]
        reach = np.where(self._is_prismatic_row[:, None], per_unit, revolute_reach)
        return np.where(above, reach, 0.0)

    def uncertainty_radius(self, reach: np.ndarray, joint_uncertainty_rad: float,
                           prismatic_uncertainty_m: float) -> np.ndarray:
        """How far (C,) each capsule may be from where the coordinates put it, given joint uncertainty.

        reach is ``capsule_reach_for`` (njoints, C) or its rows 1.. (J, C), computed over the plan's range
        widened by prismatic_uncertainty_m. Revolute and continuous rows contribute sigma_rad * reach,
        prismatic rows sigma_m (a prismatic joint moves its capsules by exactly its travel). A mimic
        follower's error is the leader's times the multiplier, so its rows are scaled by max(1, |multiplier|).
        """
        reach = np.asarray(reach, dtype=float)
        njoints = self.model.njoints
        if reach.ndim != 2 or reach.shape[0] not in (njoints, njoints - 1) or reach.shape[1] != len(self.capsules):
            raise InputError(f"reach has shape {reach.shape}, expected ({njoints}, {len(self.capsules)}) or "
                             f"({njoints - 1}, {len(self.capsules)})")
        for name, value in (("joint_uncertainty_rad", joint_uncertainty_rad),
                            ("prismatic_uncertainty_m", prismatic_uncertainty_m)):
            if not (np.isfinite(value) and value >= 0):
                raise InputError(f"{name} must be finite and >= 0, got {value}")
        if reach.shape[0] == njoints:
            reach = reach[1:]
        sigma = np.where(self.joint_is_prismatic, float(prismatic_uncertainty_m), float(joint_uncertainty_rad))
        return (sigma * self._mimic_scale) @ reach

    def _coord_range(self, values: np.ndarray, name: str) -> np.ndarray:
        values = np.asarray(values, dtype=float)
        if values.shape != (self.ncoord,):
            raise InputError(f"{name} has shape {values.shape}, expected ({self.ncoord},)")
        return values

    # ---------------------------------------------------------------- set-up
    def _build_capsules(self) -> None:
        """Capsule arrays (each capsule checked: capsules.check_capsules), the reach terms and the FK steps."""
        check_capsules(self.capsules)
        self.capsule_joint = np.array([c.joint for c in self.capsules], dtype=int)
        self.capsule_a = np.array([c.a for c in self.capsules], dtype=float).reshape(-1, 3)
        self.capsule_b = np.array([c.b for c in self.capsules], dtype=float).reshape(-1, 3)
        self.capsule_radius = np.array([c.radius for c in self.capsules], dtype=float)
        # distance from the capsule's joint origin to its farthest point
        self._capsule_extent = (np.maximum(np.linalg.norm(self.capsule_a, axis=1),
                                           np.linalg.norm(self.capsule_b, axis=1)) + self.capsule_radius)
        self._is_prismatic_row = np.array([k == "prismatic" for k in self._kind], dtype=bool)
        scale = np.ones(self.model.njoints - 1)
        for mimic in self.mimic.values():
            scale[self.model.getJointId(mimic.follower) - 1] = max(1.0, abs(mimic.multiplier))
        self._mimic_scale = scale
        self._fk_steps = capsule_fk.build_fk_steps(self._joints, self.parents, self._local_R, self._local_p,
                                                   self.capsule_joint, self.capsule_a, self.capsule_b)
        # multiply-adds per configuration of capsule_ends' largest matrix product
        self.fk_product_size = max((s.vectors.size for s in self._fk_steps), default=0)
        self._prismatic_coords = self.joint_q_index[self.joint_is_prismatic]


# ------------------------------------------------------------------- loading
def load_robot(model: str | None = None, urdf: str | None = None,
               package_dirs: Sequence[str] | None = None) -> RobotModel:
    """Load an example-robot-data robot by name, or a URDF given as a path or an XML string."""
    if urdf is not None:
        return _load_urdf(urdf, list(package_dirs or []))
    name = model or "ur5"
    import example_robot_data as erd

    try:
        robot = erd.load(name)
    except Exception as exc:  # the loader raises several types for unknown names
        raise InputError(f"unknown example-robot-data robot '{name}': {exc}") from exc
    xml = None
    try:
        with open(robot.urdf, encoding="utf-8") as handle:
            xml = handle.read()
    except (OSError, TypeError):
        pass
    return RobotModel(robot.model, robot.collision_model, name, urdf_xml=xml, collisions_from_urdf=False)


def _load_urdf(urdf: str, package_dirs: list[str]) -> RobotModel:
    is_xml = urdf.lstrip().startswith("<")
    try:
        if is_xml:
            model = pin.buildModelFromXML(urdf)
            xml = urdf
        else:
            if not os.path.isfile(urdf):
                raise InputError(f"URDF file not found: {urdf}")
            model = pin.buildModelFromUrdf(urdf)
            with open(urdf, encoding="utf-8") as handle:
                xml = handle.read()
            package_dirs = package_dirs + [os.path.dirname(os.path.abspath(urdf))]
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"cannot parse URDF: {exc}") from exc
    try:
        geom = pin.buildGeomFromUrdfString(model, xml, pin.COLLISION, package_dirs=package_dirs)
    except Exception as exc:
        raise InputError(f"cannot load the URDF's collision geometry (package_dirs={package_dirs}): {exc}") from exc
    return RobotModel(model, geom, model.name or "urdf", urdf_xml=xml)
