"""The joints of a pinocchio model as the sweeps use them: kind, axis and coordinate of each 1-dof joint, the
paper's link chain, and the rotation about an axis.

Pure core (numpy, pinocchio). Read once at load time (RobotModel), so that a joint the sweeps cannot bound (not
1-dof, an axis of zero length, an origin beyond MAX_LENGTH) is refused there, naming it, not met mid-check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.limits import MAX_LENGTH  # robot geometry beyond it is as malformed as an obstacle's

_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_CONTINUOUS = {"JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned"}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}
MIN_LINK_LENGTH = 1e-6


@dataclass(frozen=True)
class JointTable:
    """Per pinocchio joint (index 0 = universe) its kind and axis; per movable joint its coordinate."""

    kind: list[str]  # "fixed" (the universe), "revolute", "continuous" or "prismatic"
    axis: np.ndarray  # (njoints, 3) in the joint frame
    ncoord: int
    idx_q: dict[str, int]  # joint name -> coordinate index
    joint_q_index: np.ndarray  # (njoints - 1,) coordinate of each movable joint
    joint_is_prismatic: np.ndarray
    joint_is_continuous: np.ndarray
    coord_lower: np.ndarray  # (ncoord,) model limits; +-inf for continuous joints
    coord_upper: np.ndarray
    pin_single: tuple[np.ndarray, np.ndarray]  # (pinocchio q index, coordinate) of 1-value joints
    pin_circle: tuple[np.ndarray, np.ndarray]  # (pinocchio q index of cos, coordinate) of continuous joints


def read_joints(model: pin.Model) -> JointTable:
    """Kind, axis and coordinate of every joint; rejects joints that are not 1-dof.

    The axis is read from the joint's motion subspace (pinocchio's own S), so aligned, unaligned and
    unbounded joints are handled alike and the axis is exactly the one pinocchio's FK uses.
    """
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
    ncoord = int(model.nv)
    joint_q_index = np.array([model.joints[i].idx_v for i in range(1, model.njoints)], dtype=int)
    is_continuous = np.array([k == "continuous" for k in kinds[1:]], dtype=bool)
    lower, upper = np.full(ncoord, -np.inf), np.full(ncoord, np.inf)
    for j, i in enumerate(range(1, model.njoints)):
        if kinds[i] != "continuous":
            iq = model.joints[i].idx_q
            lower[joint_q_index[j]] = model.lowerPositionLimit[iq]
            upper[joint_q_index[j]] = model.upperPositionLimit[iq]
    iq_all = np.array([model.joints[i].idx_q for i in range(1, model.njoints)], dtype=int)
    return JointTable(
        kind=kinds, axis=np.array(axes), ncoord=ncoord,
        idx_q={model.names[i]: int(model.joints[i].idx_v) for i in range(1, model.njoints)},
        joint_q_index=joint_q_index, joint_is_prismatic=np.array([k == "prismatic" for k in kinds[1:]], dtype=bool),
        joint_is_continuous=is_continuous, coord_lower=lower, coord_upper=upper,
        pin_single=(iq_all[~is_continuous], joint_q_index[~is_continuous]),
        pin_circle=(iq_all[is_continuous], joint_q_index[is_continuous]))


@dataclass(frozen=True)
class Chain:
    """The paper's link chain (joint origins plus tool points) and the joints' ancestry, for the motion bound."""

    tool_joint: np.ndarray  # (T,) leaf joints carrying a tool point
    tool_offset: np.ndarray  # (T, 3) the tool point in that joint's frame
    links: np.ndarray  # (L, 2) chain point pairs; tool point k is point njoints + k
    ancestor_or_self: np.ndarray  # (njoints, njoints): [j, k] when joint j moves joint k
    strict_ancestor: np.ndarray


def build_chain(model: pin.Model, parents: np.ndarray, local_p: np.ndarray, kinds: list[str]) -> Chain:
    """Links between joint origins (and to each leaf's farthest frame, its tool point); zero-length links
    (coincident joint origins, e.g. panda joints 1-2) carry no surface and are dropped."""
    children: dict[int, list[int]] = {i: [] for i in range(model.njoints)}
    for i in range(1, model.njoints):
        children[int(parents[i])].append(i)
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
    links = [(int(parents[i]), i) for i in range(1, model.njoints)
             if np.linalg.norm(local_p[i]) > MIN_LINK_LENGTH or kinds[i] == "prismatic"]
    links += [(int(joint), model.njoints + k) for k, joint in enumerate(tool_joint)]
    njoints = model.njoints
    ancestor = np.eye(njoints, dtype=bool)
    for k in range(1, njoints):  # pinocchio orders parents before children
        ancestor[:, k] |= ancestor[:, parents[k]]
    return Chain(np.array(tool_joint, dtype=int), np.array(tool_offset, dtype=float).reshape(-1, 3),
                 np.array(links, dtype=int).reshape(-1, 2), ancestor, ancestor & ~np.eye(njoints, dtype=bool))


def axis_rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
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


def root_frame_name(model: pin.Model) -> str:
    """The URDF's root link: the first body frame attached to the universe."""
    for frame in model.frames:
        if frame.parentJoint == 0 and frame.type == pin.FrameType.BODY:
            return frame.name
    return "world"
