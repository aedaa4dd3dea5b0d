"""The sweep's forward kinematics of capsule ends: per joint one matrix product of constant vectors.

Pure core (numpy). Built once per model (`build_fk_steps`), evaluated per sweep (`capsule_ends`) coordinate-major,
so every step is a whole-array operation over the P configurations and no (P, J, 3, 3) stack is formed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paci_watchdog.core.joints import JointTable


@dataclass(frozen=True)
class FkStep:
    """One joint of `capsule_ends`: constant vectors (3, Q) in its parent's frame."""

    joint: int
    parent: int
    coordinate: int  # index of its coordinate (-1 for the universe)
    weights: int  # 2 for revolute joints (cos q, sin q), 1 for prismatic (q)
    has_children: bool
    vectors: np.ndarray
    capsule_rows: np.ndarray  # rows of (a of each capsule, then b of each) that move with this joint


def build_fk_steps(joints: JointTable, parents: np.ndarray, local_r: np.ndarray, local_p: np.ndarray,
                   capsule_joint: np.ndarray, capsule_a: np.ndarray, capsule_b: np.ndarray) -> list[FkStep]:
    """Per joint (parents first) the constant matrix of `capsule_ends`: world = terms @ vectors.

    terms are the parent's world rotation R_p (3 columns), origin o_p, and R_p weighted per joint.
    Revolute i (unit axis a, K = [a]x, placement rotation L and offset p): its rotation is
    L Rod(q) with Rod(q) = aa' + cos q (I - aa') + sin q K, so its rotation columns and every point x
    of its capsules, o_p + R_p (p + L Rod(q) x), are linear in [R_p, o_p, cos q R_p, sin q R_p].
    Prismatic i: origin o_p + R_p (p + q L axis), rotation R_p L: linear in [R_p, o_p, q R_p].
    Columns: the joint's rotation and origin (only when it has children), then its capsule points.
    """
    njoints, count = len(parents), len(capsule_joint)
    has_children = np.zeros(njoints, dtype=bool)
    has_children[parents[1:]] = True
    steps = []
    for i in range(njoints):
        rows = np.flatnonzero(capsule_joint == i)
        points = np.concatenate([capsule_a[rows], capsule_b[rows]]).T  # (3, 2m)
        rows = np.concatenate([rows, rows + count])
        if i == 0:
            if len(rows):
                steps.append(FkStep(0, 0, -1, 0, False, points, rows))
            continue
        if not len(rows) and not has_children[i]:  # a leaf without geometry: nothing to place
            continue
        lr, lp = local_r[i], local_p[i][:, None]
        prismatic = joints.kind[i] == "prismatic"
        if prismatic:
            weighted = [lr @ joints.axis[i][:, None]]  # q R_p (L axis), for the origin and the points
            fixed = lr
            rot_weighted = [np.zeros((3, 3))]
            point_weighted = [np.repeat(weighted[0], points.shape[1], axis=1)]
            origin_weighted = weighted
            point_fixed = lp + lr @ points
        else:
            axis = joints.axis[i] / np.linalg.norm(joints.axis[i])
            along = np.outer(axis, axis)
            cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
            fixed = lr @ along
            rot_weighted = [lr @ (np.eye(3) - along), lr @ cross]
            point_weighted = [w @ points for w in rot_weighted]
            origin_weighted = [np.zeros((3, 1)), np.zeros((3, 1))]
            point_fixed = lp + fixed @ points
        # rows: R_p (3), o_p (1), then 3 per weight; one column per output vector
        columns = [np.vstack([point_fixed, np.ones((1, points.shape[1])), *point_weighted])]
        if has_children[i]:
            columns.insert(0, np.vstack([np.hstack([fixed, lp]), [[0.0, 0.0, 0.0, 1.0]],
                                         *(np.hstack([r, o]) for r, o in zip(rot_weighted, origin_weighted,
                                                                             strict=True))]))
        steps.append(FkStep(i, int(parents[i]), int(joints.joint_q_index[i - 1]), 1 if prismatic else 2,
                            bool(has_children[i]), np.ascontiguousarray(np.hstack(columns)), rows))
    return steps


def capsule_ends(steps: list[FkStep], coords: np.ndarray, capsule_count: int, prismatic_coords: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """World endpoints A, B (3, C, P) of every capsule for coordinates (ncoord, P), shape already checked.

    Per joint, one matrix product of its constant vectors with the parent's placement and its rotation weighted
    by cos q and sin q (revolute) or q (prismatic) gives the joint's placement and its capsule points at once.
    """
    count = coords.shape[1]
    ends = np.empty((3, 2 * capsule_count, count))
    # world placement per joint: (3, 4, P) rotation columns then origin
    placement = {0: np.broadcast_to(np.eye(3, 4)[:, :, None], (3, 4, count))}
    # per coordinate the weights of its joint: (cos q, sin q) for revolute, (q, q) for prismatic joints
    weights = np.stack([np.cos(coords), np.sin(coords)], axis=1)  # (ncoord, 2, P)
    weights[prismatic_coords] = coords[prismatic_coords, None, :]
    for step in steps:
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
    return ends[:, :capsule_count], ends[:, capsule_count:]
