"""Robot model: pinocchio loading, batched forward kinematics, link chain and bounding capsules.

Pure core: imports neither rclpy nor any message package. Everything works on numpy arrays.

Coordinates: every supported joint is a 1-dof joint with exactly ONE coordinate (an angle in rad for
revolute and continuous joints, metres for prismatic joints), at index ``idx_q[name]`` (the joint's
pinocchio ``idx_v``) of a vector of ``ncoord`` coordinates. Pinocchio's own configuration stores a
continuous joint as (cos, sin) (nq=2, nv=1); ``to_pinocchio_q`` converts. Plans follow the controller's
polynomials in these coordinates, so a continuous joint may turn past +-pi without a jump; only the
approach's start of a continuous joint is wrapped, as the controller does (``continuous``, plan.py).
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.limits import MAX_LENGTH  # robot geometry beyond it is as malformed as an obstacle's

_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_CONTINUOUS = {"JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned"}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}
MIN_LINK_LENGTH = 1e-6
MIMIC_TOLERANCE = 1e-6  # a plan value given for a mimic follower must match its leader's to this


@dataclass(frozen=True)
class Capsule:
    """A segment A-B with radius, fixed in the frame of its parent joint."""

    joint: int  # pinocchio joint index the capsule moves with (0 = universe, static)
    a: np.ndarray  # (3,) in joint frame
    b: np.ndarray  # (3,) in joint frame
    radius: float
    name: str


@dataclass(frozen=True)
class Mimic:
    """follower = multiplier * leader + offset (URDF <mimic>), with the leader resolved to a free joint."""

    follower: str
    leader: str
    multiplier: float
    offset: float


@dataclass(frozen=True)
class _FkStep:
    """One joint of `RobotModel.capsule_ends`: constant vectors (3, Q) in its parent's frame."""

    joint: int
    parent: int
    coordinate: int  # index of its coordinate (-1 for the universe)
    weights: int  # 2 for revolute joints (cos q, sin q), 1 for prismatic (q)
    has_children: bool
    vectors: np.ndarray
    capsule_rows: np.ndarray  # rows of (a of each capsule, then b of each) that move with this joint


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
        urdf = _urdf_root(self.urdf_xml)
        self._check_continuous(_urdf_joint_types(urdf))
        self.mimic: dict[str, Mimic] = _resolve_mimic(_parse_mimic(urdf), self.idx_q)
        self.links_without_collision = _links_without_collision(urdf)
        if self.collisions_from_urdf:
            _check_collisions_loaded(urdf, model, self.collision_model)
        follower = list(self.mimic.values())
        self._mimic_follower = np.array([self.idx_q[m.follower] for m in follower], dtype=int)
        self._mimic_leader = np.array([self.idx_q[m.leader] for m in follower], dtype=int)
        self._mimic_multiplier = np.array([m.multiplier for m in follower], dtype=float)
        self._mimic_offset = np.array([m.offset for m in follower], dtype=float)
        self.neutral = self.configurations([], np.zeros((1, 0)))[0]
        self._local_R = np.array([model.jointPlacements[i].rotation for i in range(model.njoints)])
        self._local_p = np.array([model.jointPlacements[i].translation for i in range(model.njoints)])
        self._build_chain()
        self.root_frame = _root_frame_name(model)
        if not self.capsules and self.collision_model is not None:
            self.capsules = fit_capsules(self.collision_model)
        self._build_capsules()

    # ----------------------------------------------------------------- joints
    def _read_joints(self) -> None:
        """Kind, axis and coordinate of every joint; rejects joints that are not 1-dof.

        The axis is read from the joint's motion subspace (pinocchio's own S), so aligned, unaligned and
        unbounded joints are handled alike and the axis is exactly the one pinocchio's FK uses.
        """
        model = self.model
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))
        kinds, axes = ["fixed"], [np.zeros(3)]
        for i in range(1, model.njoints):
            joint = model.joints[i]
            short = joint.shortname()
            if short in _REVOLUTE or short in _CONTINUOUS:
                kinds.append("continuous" if short in _CONTINUOUS else "revolute")
                axes.append(np.asarray(data.joints[i].S, dtype=float).reshape(6)[3:].copy())
            elif short in _PRISMATIC:
                kinds.append("prismatic")
                axes.append(np.asarray(data.joints[i].S, dtype=float).reshape(6)[:3].copy())
            else:
                hint = " (load the URDF without pinocchio's mimic=True)" if "Mimic" in short else ""
                raise InputError(f"joint '{model.names[i]}' has unsupported type {short} (nq={joint.nq}, "
                                 f"nv={joint.nv}); only 1-dof revolute, continuous or prismatic joints are "
                                 f"supported{hint}")
        for i in range(1, model.njoints):  # a URDF <axis xyz="0 0 0"/>: no direction (NaN once normalised)
            norm = float(np.linalg.norm(axes[i]))
            if not (math.isfinite(norm) and norm > 1e-9):
                raise InputError(f"joint '{model.names[i]}' has a zero or non-finite axis {axes[i].tolist()}: it "
                                 "has no direction to move along")
            origin = np.asarray(model.jointPlacements[i].translation, dtype=float)
            if not (np.abs(origin) <= MAX_LENGTH).all():  # squared distances would overflow
                raise InputError(f"joint '{model.names[i]}' has a non-finite or far-off origin {origin.tolist()} (the "
                                 f"limit is {MAX_LENGTH:g} m)")
        self._kind = kinds  # per pinocchio joint index, 0 = universe
        self._axis = np.array(axes)  # (njoints, 3) in the joint frame
        self.ncoord = int(model.nv)
        self.idx_q: dict[str, int] = {model.names[i]: int(model.joints[i].idx_v) for i in range(1, model.njoints)}
        self.joint_q_index = np.array([model.joints[i].idx_v for i in range(1, model.njoints)], dtype=int)
        self.joint_is_prismatic = np.array([k == "prismatic" for k in kinds[1:]], dtype=bool)
        self.joint_is_continuous = np.array([k == "continuous" for k in kinds[1:]], dtype=bool)
        lower, upper = np.full(self.ncoord, -np.inf), np.full(self.ncoord, np.inf)
        for j, i in enumerate(range(1, model.njoints)):
            if kinds[i] != "continuous":
                iq = model.joints[i].idx_q
                lower[self.joint_q_index[j]] = model.lowerPositionLimit[iq]
                upper[self.joint_q_index[j]] = model.upperPositionLimit[iq]
        self.coord_lower, self.coord_upper = lower, upper  # (ncoord,) model limits; +-inf for continuous
        iq = np.array([model.joints[i].idx_q for i in range(1, model.njoints)], dtype=int)
        self._pin_single = (iq[~self.joint_is_continuous], self.joint_q_index[~self.joint_is_continuous])
        self._pin_circle = (iq[self.joint_is_continuous], self.joint_q_index[self.joint_is_continuous])

    def _check_continuous(self, urdf_types: Mapping[str, str]) -> None:
        """The joint type the controller reads (URDF `continuous`: its approach start wraps) is the type the model
        has: pinocchio turns a URDF continuous joint into an unbounded one (RUBX.., nq=2), a revolute one into RX..
        A URDF that says otherwise than the loaded model (a loader's own edit) is refused, naming the joint."""
        for name, continuous in zip(self.joint_names, self.joint_is_continuous, strict=True):
            urdf_type = urdf_types.get(name)
            if urdf_type is not None and (urdf_type == "continuous") != bool(continuous):
                raise InputError(f"joint '{name}' is {urdf_type} in the URDF but "
                                 f"{'continuous' if continuous else 'bounded'} in the loaded model: the controller "
                                 "wraps the approach start of continuous joints only, so the two must agree")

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
                r_local = r_local @ _axis_rotation(self._axis[i], qi)
            rot[:, i] = r_parent @ r_local
            pos[:, i] = pos[:, parent] + np.einsum("pij,pj->pi", r_parent, p_local)
        return rot, pos

    def chain_points(self, q: np.ndarray) -> np.ndarray:
        """World positions (P, K, 3) of the paper's chain points: joint origins plus tool points."""
        rot, pos = self.joint_placements(q)
        tools = pos[:, self._tool_joint] + np.einsum("pkij,kj->pki", rot[:, self._tool_joint], self._tool_offset)
        return np.concatenate([pos, tools], axis=1)

    def capsule_ends(self, coords: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World endpoints A, B (3, C, P) of every capsule for coordinates given as (ncoord, P).

        The sweep's FK, coordinate-major so that every step is a whole-array operation over the P
        configurations. Per joint, one matrix product of constant vectors (`_build_fk_steps`) with the
        parent's placement and its rotation weighted by cos q and sin q (revolute) or q (prismatic) gives
        the joint's placement and its capsule points at once. The same transforms as `joint_placements`
        (rounding aside), without its (P, J, 3, 3) stack.
        """
        coords = np.asarray(coords, dtype=float)
        if coords.ndim != 2 or coords.shape[0] != self.ncoord:
            raise InputError(f"coordinates have shape {coords.shape}, expected ({self.ncoord}, points) for model "
                             f"'{self.name}'")
        count = coords.shape[1]
        ends = np.empty((3, 2 * len(self.capsules), count))
        # world placement per joint: (3, 4, P) rotation columns then origin
        placement = {0: np.broadcast_to(np.eye(3, 4)[:, :, None], (3, 4, count))}
        # per coordinate the weights of its joint: (cos q, sin q) for revolute, (q, q) for prismatic joints
        weights = np.stack([np.cos(coords), np.sin(coords)], axis=1)  # (ncoord, 2, P)
        weights[self._prismatic_coords] = coords[self._prismatic_coords, None, :]
        for step in self._fk_steps:
            if step.joint == 0:  # capsules fixed to the universe
                ends[:, step.capsule_rows] = step.vectors[:, :, None]
                continue
            parent = placement[step.parent]
            terms = np.empty((3, step.vectors.shape[0], count))  # [R_p, o_p, weight * R_p...]
            terms[:, :4] = parent
            # (3, W, 3, P): the parent's rotation times each of the W weights (1 prismatic, 2 revolute)
            np.multiply(parent[:, None, :3], weights[step.coordinate, :step.weights, None, :],
                        out=terms[:, 4:].reshape(3, step.weights, 3, count))
            world = np.matmul(step.vectors.T, terms)  # (3, Q, P)
            first = 4 if step.has_children else 0
            if step.has_children:
                placement[step.joint] = world[:, :4]
            ends[:, step.capsule_rows] = world[:, first:]
        half = len(self.capsules)
        return ends[:, :half], ends[:, half:]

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
        to_joint = (self._strict_ancestor * span[None, :]) @ self._ancestor_or_self  # (njoints, njoints)
        joints = self.capsule_joint
        above = self._ancestor_or_self[:, joints]  # (njoints, C): joint j moves capsule c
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
    def _build_chain(self) -> None:
        model = self.model
        children: dict[int, list[int]] = {i: [] for i in range(model.njoints)}
        for i in range(1, model.njoints):
            children[int(self.parents[i])].append(i)
        tool_joint, tool_offset = [], []
        for joint in range(1, model.njoints):
            if children[joint]:
                continue
            best = None
            for frame in model.frames:
                if frame.parentJoint == joint:
                    offset = np.asarray(frame.placement.translation, dtype=float)
                    if best is None or np.linalg.norm(offset) > np.linalg.norm(best):
                        best = offset.copy()
            if best is not None and np.linalg.norm(best) > MIN_LINK_LENGTH:
                tool_joint.append(joint)
                tool_offset.append(best)
        self._tool_joint = np.array(tool_joint, dtype=int)
        self._tool_offset = np.array(tool_offset, dtype=float).reshape(-1, 3)
        links = []
        for i in range(1, model.njoints):
            if np.linalg.norm(self._local_p[i]) > MIN_LINK_LENGTH or self._kind[i] == "prismatic":
                links.append((int(self.parents[i]), i))
        for k, joint in enumerate(tool_joint):
            links.append((int(joint), model.njoints + k))
        # Zero-length links (coincident joint origins, e.g. panda joints 1-2) carry no surface: dropped.
        self.links = np.array(links, dtype=int).reshape(-1, 2)
        # ancestry, for the motion bound: ancestor_or_self[j, k] is True when joint j moves joint k
        njoints = model.njoints
        ancestor = np.eye(njoints, dtype=bool)
        for k in range(1, njoints):  # pinocchio orders parents before children
            ancestor[:, k] |= ancestor[:, self.parents[k]]
        self._ancestor_or_self = ancestor
        self._strict_ancestor = ancestor & ~np.eye(njoints, dtype=bool)

    def _build_capsules(self) -> None:
        """Capsule arrays, and the limits-based reach kept for callers not yet on capsule_reach_for. A capsule
        with a negative or non-finite radius or ends (a URDF cylinder of radius -0.05) is refused: it would make
        the link smaller than nothing, or every distance NaN."""
        for c in self.capsules:  # NaN fails every comparison
            if not (0.0 <= c.radius <= MAX_LENGTH and (np.abs(c.a) <= MAX_LENGTH).all()
                    and (np.abs(c.b) <= MAX_LENGTH).all()):
                raise InputError(f"collision geometry '{c.name}' has a negative, non-finite or huge size (capsule "
                                 f"radius {c.radius:g}, ends {np.asarray(c.a).tolist()}, {np.asarray(c.b).tolist()}; "
                                 f"the limit is {MAX_LENGTH:g} m)")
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
        self._fk_steps = self._build_fk_steps()
        # multiply-adds per configuration of capsule_ends' largest matrix product
        self.fk_product_size = max((s.vectors.size for s in self._fk_steps), default=0)
        self._prismatic_coords = self.joint_q_index[self.joint_is_prismatic]

    def _build_fk_steps(self) -> list[_FkStep]:
        """Per joint (parents first) the constant matrix of `capsule_ends`: world = terms @ vectors.

        terms are the parent's world rotation R_p (3 columns), origin o_p, and R_p weighted per joint.
        Revolute i (unit axis a, K = [a]x, placement rotation L and offset p): its rotation is
        L Rod(q) with Rod(q) = aa' + cos q (I - aa') + sin q K, so its rotation columns and every point x
        of its capsules, o_p + R_p (p + L Rod(q) x), are linear in [R_p, o_p, cos q R_p, sin q R_p].
        Prismatic i: origin o_p + R_p (p + q L axis), rotation R_p L: linear in [R_p, o_p, q R_p].
        Columns: the joint's rotation and origin (only when it has children), then its capsule points.
        """
        njoints, count = self.model.njoints, len(self.capsules)
        has_children = np.zeros(njoints, dtype=bool)
        has_children[self.parents[1:]] = True
        steps = []
        for i in range(njoints):
            rows = np.flatnonzero(self.capsule_joint == i)
            points = np.concatenate([self.capsule_a[rows], self.capsule_b[rows]]).T  # (3, 2m)
            rows = np.concatenate([rows, rows + count])
            if i == 0:
                if len(rows):
                    steps.append(_FkStep(0, 0, -1, 0, False, points, rows))
                continue
            if not len(rows) and not has_children[i]:  # a leaf without geometry: nothing to place
                continue
            local_r, local_p = self._local_R[i], self._local_p[i][:, None]
            prismatic = self._kind[i] == "prismatic"
            if prismatic:
                weighted = [local_r @ self._axis[i][:, None]]  # q R_p (L axis), for the origin and the points
                fixed = local_r
                rot_weighted = [np.zeros((3, 3))]
                point_weighted = [np.repeat(weighted[0], points.shape[1], axis=1)]
                origin_weighted = weighted
                point_fixed = local_p + local_r @ points
            else:
                axis = self._axis[i] / np.linalg.norm(self._axis[i])
                along = np.outer(axis, axis)
                cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
                fixed = local_r @ along
                rot_weighted = [local_r @ (np.eye(3) - along), local_r @ cross]
                point_weighted = [w @ points for w in rot_weighted]
                origin_weighted = [np.zeros((3, 1)), np.zeros((3, 1))]
                point_fixed = local_p + fixed @ points
            # rows: R_p (3), o_p (1), then 3 per weight; one column per output vector
            columns = [np.vstack([point_fixed, np.ones((1, points.shape[1])), *point_weighted])]
            if has_children[i]:
                columns.insert(0, np.vstack([np.hstack([fixed, local_p]), [[0.0, 0.0, 0.0, 1.0]],
                                             *(np.hstack([r, o]) for r, o in zip(rot_weighted, origin_weighted,
                                                                                 strict=True))]))
            steps.append(_FkStep(i, int(self.parents[i]), int(self.joint_q_index[i - 1]), 1 if prismatic else 2,
                                 bool(has_children[i]), np.ascontiguousarray(np.hstack(columns)), rows))
        return steps


def _urdf_root(urdf_xml: str | None) -> ET.Element | None:
    """The URDF's XML, parsed once for what pinocchio does not keep (mimic tags, links without collision)."""
    if not urdf_xml:
        return None
    try:
        return ET.fromstring(urdf_xml)
    except ET.ParseError as exc:
        raise InputError(f"cannot parse the URDF's XML for mimic joints: {exc}") from exc


def _urdf_joint_types(root: ET.Element | None) -> dict[str, str]:
    """Joint name -> URDF type (revolute, continuous, prismatic, fixed, ...), as the controller reads them: the
    robot's own <joint> elements (a <transmission> names joints too, without a type)."""
    if root is None:
        return {}
    return {str(j.get("name")): str(j.get("type")) for j in root.findall("joint")
            if j.get("name") is not None and j.get("type") is not None}


def _links_without_collision(root: ET.Element | None) -> list[str]:
    """Links the URDF draws (<visual>) but gives no <collision> geometry: nothing of them is checked. Said in
    diagnostics, not refused: a part inside another link's geometry needs none (the safety claim assumes the
    collision geometry contains the robot)."""
    if root is None:
        return []
    return [str(link.get("name")) for link in root.iter("link")
            if link.find("visual") is not None and link.find("collision") is None]


def _check_collisions_loaded(root: ET.Element | None, model: pin.Model, collision_model: pin.GeometryModel | None
                             ) -> None:
    """Every <collision> of the URDF became a collision geometry: the URDF parser drops one it cannot read (a
    radius "nan", a mesh scale it cannot parse) with a line on stderr and loads the rest, which would leave that
    link unchecked without a word. InputError naming the links."""
    if root is None or collision_model is None:
        return
    loaded: dict[str, int] = {}
    for geometry in collision_model.geometryObjects:
        name = model.frames[geometry.parentFrame].name
        loaded[name] = loaded.get(name, 0) + 1
    dropped = [f"{link.get('name')} ({len(link.findall('collision')) - loaded.get(str(link.get('name')), 0)} of "
               f"{len(link.findall('collision'))})" for link in root.iter("link")
               if len(link.findall("collision")) > loaded.get(str(link.get("name")), 0)]
    if dropped:
        raise InputError(f"the URDF parser could not read the <collision> geometry of links {', '.join(dropped)} "
                         "(a malformed number or size, or a shape it does not support such as <capsule>?): they "
                         "would not be checked")


def _parse_mimic(root: ET.Element | None) -> list[Mimic]:
    """The URDF's <mimic> tags, read from the XML (pinocchio only keeps them with mimic=True, which turns
    the follower into a JointModelMimic without its own coordinate; the loaders here do not use it)."""
    if root is None:
        return []
    out = []
    for joint in root.iter("joint"):
        tag = joint.find("mimic")
        if tag is None or joint.get("name") is None:
            continue
        try:
            multiplier = float(tag.get("multiplier", 1.0))
            offset = float(tag.get("offset", 0.0))
        except ValueError as exc:
            raise InputError(f"joint '{joint.get('name')}' has a malformed <mimic>: {exc}") from exc
        follower, leader = joint.get("name"), tag.get("joint")
        if follower is None or leader is None or not (np.isfinite(multiplier) and np.isfinite(offset)):
            raise InputError(f"joint '{follower}' has a malformed <mimic> (needs joint=, finite "
                             "multiplier and offset)")
        out.append(Mimic(follower, leader, multiplier, offset))
    return out


def _resolve_mimic(mimics: list[Mimic], coords: Mapping[str, int]) -> dict[str, Mimic]:
    """Followers keyed by name, each resolved to a leader that is itself free (chains are composed).

    A follower that is not a model joint (a fixed joint) is ignored; a leader that is not one is an error.
    """
    direct = {m.follower: m for m in mimics if m.follower in coords}
    for m in direct.values():
        if m.leader not in coords:
            raise InputError(f"joint '{m.follower}' mimics '{m.leader}', which is not a movable joint of the model")
    resolved = {}
    for name, m in direct.items():
        multiplier, offset, leader, seen = m.multiplier, m.offset, m.leader, {name}
        while leader in direct:
            if leader in seen:
                raise InputError(f"mimic joints form a cycle through '{leader}'")
            seen.add(leader)
            up = direct[leader]
            multiplier, offset, leader = multiplier * up.multiplier, multiplier * up.offset + offset, up.leader
        resolved[name] = Mimic(name, leader, multiplier, offset)
    return resolved


def _axis_rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues rotation matrices (P, 3, 3) about a unit axis for angles (P,)."""
    x, y, z = axis / np.linalg.norm(axis)
    c, s = np.cos(angle), np.sin(angle)
    one_c = 1.0 - c
    out = np.empty(angle.shape + (3, 3))
    out[:, 0, 0] = c + x * x * one_c
    out[:, 0, 1] = x * y * one_c - z * s
    out[:, 0, 2] = x * z * one_c + y * s
    out[:, 1, 0] = y * x * one_c + z * s
    out[:, 1, 1] = c + y * y * one_c
    out[:, 1, 2] = y * z * one_c - x * s
    out[:, 2, 0] = z * x * one_c - y * s
    out[:, 2, 1] = z * y * one_c + x * s
    out[:, 2, 2] = c + z * z * one_c
    return out


def _root_frame_name(model: pin.Model) -> str:
    """The URDF's root link: the first body frame attached to the universe."""
    for frame in model.frames:
        if frame.parentJoint == 0 and frame.type == pin.FrameType.BODY:
            return frame.name
    return "world"


# ------------------------------------------------------------------ geometry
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
