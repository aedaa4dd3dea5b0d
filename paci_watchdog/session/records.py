"""What the ROS edge hands the session: each input message decoded once into a record (or a refusal).

The node and the bag replay decode bytes and messages (ros/decode.py) into these, so the session never
sees a message class: plans as PlanMessage, obstacle snapshots as ObstacleSnapshot (session/snapshot.py),
joint states, paths, robot descriptions; a message that could not be decoded as Undecodable, on which
the session fails safe as on the input it stands for.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import RobotModel
from paci_watchdog.core.plan import Plan, make_plan


def stamp_text(ns: int) -> str:
    """Exact seconds.nanoseconds text of a stamp (a float would round away the nanoseconds)."""
    return f"{ns // 1_000_000_000}.{ns % 1_000_000_000:09d}"


@dataclass(frozen=True, eq=False)
class PlanMessage:
    """A trajectory_msgs/JointTrajectory as the watchdog reads it. The per-point rows are (points, n) arrays
    when every point has the same lengths (how a message's CDR bytes are decoded, without a loop over
    points), else lists of rows (make_plan names the point that is wrong)."""

    stamp_ns: int
    frame_id: str
    joint_names: tuple[str, ...]
    times: np.ndarray  # (P,) time_from_start, s
    positions: np.ndarray | list
    velocities: np.ndarray | list
    accelerations: np.ndarray | list

    @property
    def point_count(self) -> int:
        return len(self.times)


def plan_from_record(record: PlanMessage, robot: RobotModel, fixed_joints: dict[str, float] | None = None,
                     initial_positions: np.ndarray | None = None, initial_velocities: np.ndarray | None = None,
                     initial_accelerations: np.ndarray | None = None) -> Plan:
    """A JointTrajectory as a core Plan (times = time_from_start), velocities and accelerations kept:
    the controller's polynomials depend on them. initial_positions / _velocities / _accelerations (plan
    joint order): the start state the controller takes, the start of the approach segment (None: not
    known; velocities and accelerations not known: at rest). Continuous joints' start wrapped as the
    controller wraps it. Raises InputError on bad input."""
    if not record.point_count:
        raise InputError("plan has no points")
    return make_plan(robot, list(record.joint_names), record.times, record.positions, fixed_joints,
                     record.velocities, record.accelerations, initial_positions,
                     initial_velocities=initial_velocities, initial_accelerations=initial_accelerations,
                     wrap_continuous=True)


@dataclass(frozen=True)
class Undecodable:
    """A plan, obstacle or joint_states message the edge could not decode (reason: one line): the session
    fails safe on it as on the input it stands for."""

    kind: str  # "plan", "obstacles" or "joint_states"
    reason: str
    point_count: int = 0  # a plan: the points its bytes announce, when that much could be read (segments flagged)
    malformed: bool = False  # its bytes are no whole message (a bag holding it is malformed), not refused content


@dataclass(frozen=True, eq=False)
class JointStates:
    """A sensor_msgs/JointState: names and positions paired, unique and finite (checked by the edge)."""

    names: tuple[str, ...]
    positions: np.ndarray  # (J,)
    stamp_ns: int  # header.stamp; 0: not stamped (the session takes the receipt time)
    # (J,) velocities paired with the names, NaN where not finite; None: the message has none (or fewer, or
    # more, than positions: JointState pairs them by index only when the lengths agree)
    velocities: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class PathSamples:
    """A nav_msgs/Path on a configured path topic: one obstacle of size width, height, depth. error: why it
    cannot be used (frames, NaN, stamps, as the edge checked it); the session fails safe while it is the newest."""

    topic: str  # as configured in path_topics
    size: np.ndarray  # (3,)
    stamps_ns: np.ndarray  # (S,) strictly increasing, > 0
    positions: np.ndarray  # (S, 3)
    error: str | None = None


@dataclass(frozen=True)
class RobotDescription:
    """A robot_description message: the URDF's XML, and where its package:// URIs resolve."""

    urdf_xml: str
    package_dirs: tuple[str, ...]
