"""A line-by-line transliteration of the ROS 2 Jazzy joint_trajectory_controller's Trajectory, test-side truth.

From ros2_controllers, branch jazzy (ed360c97d), joint_trajectory_controller/src/trajectory.cpp:
set_point_before_trajectory_msg, wraparound_joint (with angles::shortest_angular_distance), sample,
interpolate_between_points and deduce_from_derivatives, written from the C++ and nothing else (no code of
paci_watchdog), so the plan code can be compared with what the controller really commands. Times are whole
nanoseconds, as rclcpp::Time and rclcpp::Duration hold them; an empty list is a field the point does not carry.
Interpolation is the default (splines); effort is carried along as the C++ does but not compared.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

NS = 1_000_000_000


@dataclass
class Point:
    """trajectory_msgs/JointTrajectoryPoint: time_from_start in ns, empty lists for fields not carried."""

    time_from_start: int = 0
    positions: list[float] = field(default_factory=list)
    velocities: list[float] = field(default_factory=list)
    accelerations: list[float] = field(default_factory=list)
    effort: list[float] = field(default_factory=list)


def normalize_angle(angle: float) -> float:
    """angles/angles.h: the angle in (-pi, pi]."""
    result = math.fmod(angle + math.pi, 2.0 * math.pi)
    if result <= 0.0:
        return result + math.pi
    return result - math.pi


def shortest_angular_distance(start: float, end: float) -> float:
    """angles/angles.h."""
    return normalize_angle(end - start)


def wraparound_joint(current_position: list[float], next_position: list[float],
                     joints_angle_wraparound: list[bool]) -> None:
    """trajectory.cpp wraparound_joint: current_position changed in place."""
    for i in range(len(joints_angle_wraparound)):
        if joints_angle_wraparound[i]:
            dist = shortest_angular_distance(current_position[i], next_position[i])
            # Deal with singularity at M_PI shortest distance
            if abs(abs(dist) - math.pi) < 1e-9:
                dist = abs(dist) if next_position[i] > current_position[i] else -abs(dist)
            current_position[i] = next_position[i] - dist


def uninterpolated(state_a: Point, state_b: Point) -> bool:
    """True where interpolate_between_points runs none of its branches inside the segment (has_accel without
    has_velocity): its outputs stay at their resize value 0."""
    has_velocity = bool(state_a.velocities) and bool(state_b.velocities)
    has_accel = bool(state_a.accelerations) and bool(state_b.accelerations)
    return has_accel and not has_velocity


@dataclass
class Sample:
    ok: bool
    state: Point
    start_index: int  # index of start_segment_itr into points; len(points) for end()
    end_index: int
    in_approach: bool  # sampled before the first point's time (start == end == begin())
    uninterpolated: bool  # the sample came from a segment no branch interpolated


class Trajectory:
    """joint_trajectory_controller::Trajectory, constructed as the controller does on a new message."""

    def __init__(self, current_time: int, current_point: Point, points: list[Point], stamp: int = 0,
                 joints_angle_wraparound: list[bool] | None = None):
        self.points = copy.deepcopy(points)
        self.trajectory_start_time = stamp
        self.sampled_already = False
        self.last_sample_idx = 0
        self._no_branch = False
        self.set_point_before_trajectory_msg(current_time, current_point, joints_angle_wraparound or [])

    def set_point_before_trajectory_msg(self, current_time: int, current_point: Point,
                                        joints_angle_wraparound: list[bool]) -> None:
        self.time_before_traj_msg = current_time
        self.state_before_traj_msg = copy.deepcopy(current_point)
        first = self.points[0]
        if not current_point.velocities and first.velocities:
            self.state_before_traj_msg.velocities = [0.0] * len(first.velocities)
        if not current_point.accelerations and first.accelerations:
            self.state_before_traj_msg.accelerations = [0.0] * len(first.accelerations)
        wraparound_joint(self.state_before_traj_msg.positions, first.positions, joints_angle_wraparound)

    def sample(self, sample_time: int) -> Sample:
        self._no_branch = False
        if not self.points:
            return Sample(False, Point(), 0, 0, False, False)
        if not self.sampled_already:
            if self.trajectory_start_time == 0:
                self.trajectory_start_time = sample_time
            self.sampled_already = True
        if sample_time < self.time_before_traj_msg:
            return Sample(False, Point(), 0, 0, False, False)
        output = Point()
        first_point_in_msg = self.points[0]
        first_point_timestamp = self.trajectory_start_time + first_point_in_msg.time_from_start
        if sample_time < first_point_timestamp:
            self.deduce_from_derivatives(self.state_before_traj_msg, first_point_in_msg,
                                         len(self.state_before_traj_msg.positions),
                                         (first_point_timestamp - self.time_before_traj_msg) / NS)
            self.interpolate_between_points(self.time_before_traj_msg, self.state_before_traj_msg,
                                            first_point_timestamp, first_point_in_msg, sample_time, output)
            return Sample(True, output, 0, 0, True, self._no_branch)
        last_idx = len(self.points) - 1
        for i in range(self.last_sample_idx, last_idx):
            point, next_point = self.points[i], self.points[i + 1]
            t0 = self.trajectory_start_time + point.time_from_start
            t1 = self.trajectory_start_time + next_point.time_from_start
            if t0 <= sample_time < t1:
                self.deduce_from_derivatives(point, next_point, len(self.state_before_traj_msg.positions),
                                             (t1 - t0) / NS)
                self.interpolate_between_points(t0, point, t1, next_point, sample_time, output)
                output.time_from_start = next_point.time_from_start
                # search_monotonically_increasing defaults to true; the comparison samples in time order
                self.last_sample_idx = i
                return Sample(True, output, i, i + 1, False, self._no_branch)
        # whole animation has played out
        start_index, end_index = last_idx, len(self.points)
        self.last_sample_idx = last_idx
        if not self.points[last_idx].positions and last_idx > 0:
            prev_point, last_point = self.points[last_idx - 1], self.points[last_idx]
            if prev_point.positions:
                t_prev = self.trajectory_start_time + prev_point.time_from_start
                t_last = self.trajectory_start_time + last_point.time_from_start
                self.deduce_from_derivatives(prev_point, last_point, len(self.state_before_traj_msg.positions),
                                             (t_last - t_prev) / NS)
        output = copy.deepcopy(self.points[start_index])
        if not output.positions:
            return Sample(False, output, len(self.points), len(self.points), False, False)
        n = len(output.positions)
        if not output.velocities:
            output.velocities = [0.0] * n
        if not output.accelerations:
            output.accelerations = [0.0] * n
        if not output.effort:
            output.effort = [0.0] * n
        return Sample(True, output, start_index, end_index, False, False)

    def interpolate_between_points(self, time_a: int, state_a: Point, time_b: int, state_b: Point,
                                   sample_time: int, output: Point) -> None:
        duration_so_far = (sample_time - time_a) / NS
        duration_btwn_points = (time_b - time_a) / NS
        dim = len(state_a.positions)
        output.positions = [0.0] * dim
        output.velocities = [0.0] * dim
        output.accelerations = [0.0] * dim
        output.effort = [0.0] * dim
        has_velocity = bool(state_a.velocities) and bool(state_b.velocities)
        has_accel = bool(state_a.accelerations) and bool(state_b.accelerations)
        has_effort = bool(state_a.effort) and bool(state_b.effort)
        if duration_so_far < 0.0:
            duration_so_far = 0.0
            has_velocity = has_accel = False
        if duration_so_far > duration_btwn_points:
            duration_so_far = duration_btwn_points
            has_velocity = has_accel = False
        t = [duration_so_far**k for k in range(6)]
        if has_effort:
            for i in range(dim):
                c1 = 0.0
                if duration_btwn_points != 0.0:
                    c1 = (state_b.effort[i] - state_a.effort[i]) / duration_btwn_points
                output.effort[i] = t[0] * state_a.effort[i] + t[1] * c1
        if not has_velocity and not has_accel:
            for i in range(dim):
                start_pos, end_pos = state_a.positions[i], state_b.positions[i]
                c = [start_pos, 0.0]
                if duration_btwn_points != 0.0:
                    c[1] = (end_pos - start_pos) / duration_btwn_points
                output.positions[i] = t[0] * c[0] + t[1] * c[1]
                output.velocities[i] = t[0] * c[1]
        elif has_velocity and not has_accel:
            T = [duration_btwn_points**k for k in range(4)]
            for i in range(dim):
                start_pos, start_vel = state_a.positions[i], state_a.velocities[i]
                end_pos, end_vel = state_b.positions[i], state_b.velocities[i]
                c = [start_pos, start_vel, 0.0, 0.0]
                if duration_btwn_points != 0.0:
                    c[2] = (-3.0 * start_pos + 3.0 * end_pos - 2.0 * start_vel * T[1] - end_vel * T[1]) / T[2]
                    c[3] = (2.0 * start_pos - 2.0 * end_pos + start_vel * T[1] + end_vel * T[1]) / T[3]
                output.positions[i] = t[0] * c[0] + t[1] * c[1] + t[2] * c[2] + t[3] * c[3]
                output.velocities[i] = t[0] * c[1] + t[1] * 2.0 * c[2] + t[2] * 3.0 * c[3]
                output.accelerations[i] = t[0] * 2.0 * c[2] + t[1] * 6.0 * c[3]
        elif has_velocity and has_accel:
            T = [duration_btwn_points**k for k in range(6)]
            for i in range(dim):
                start_pos, start_vel, start_acc = state_a.positions[i], state_a.velocities[i], state_a.accelerations[i]
                end_pos, end_vel, end_acc = state_b.positions[i], state_b.velocities[i], state_b.accelerations[i]
                c = [start_pos, start_vel, 0.5 * start_acc, 0.0, 0.0, 0.0]
                if duration_btwn_points != 0.0:
                    c[3] = (-20.0 * start_pos + 20.0 * end_pos - 3.0 * start_acc * T[2] + end_acc * T[2]
                            - 12.0 * start_vel * T[1] - 8.0 * end_vel * T[1]) / (2.0 * T[3])
                    c[4] = (30.0 * start_pos - 30.0 * end_pos + 3.0 * start_acc * T[2] - 2.0 * end_acc * T[2]
                            + 16.0 * start_vel * T[1] + 14.0 * end_vel * T[1]) / (2.0 * T[4])
                    c[5] = (-12.0 * start_pos + 12.0 * end_pos - start_acc * T[2] + end_acc * T[2]
                            - 6.0 * start_vel * T[1] - 6.0 * end_vel * T[1]) / (2.0 * T[5])
                output.positions[i] = sum(t[k] * c[k] for k in range(6))
                output.velocities[i] = (t[0] * c[1] + t[1] * 2.0 * c[2] + t[2] * 3.0 * c[3] + t[3] * 4.0 * c[4]
                                        + t[4] * 5.0 * c[5])
                output.accelerations[i] = (t[0] * 2.0 * c[2] + t[1] * 6.0 * c[3] + t[2] * 12.0 * c[4]
                                           + t[3] * 20.0 * c[5])
        else:  # has_accel without has_velocity: no branch in the C++, every output stays 0
            self._no_branch = True

    @staticmethod
    def deduce_from_derivatives(first_state: Point, second_state: Point, dim: int, delta_t: float) -> None:
        if not first_state.effort:
            first_state.effort = [0.0] * dim
        if not second_state.effort:
            second_state.effort = [0.0] * dim
        if not second_state.positions:
            second_state.positions = [0.0] * dim
            if not first_state.velocities:
                first_state.velocities = [0.0] * dim
            if not second_state.velocities:
                second_state.velocities = [0.0] * dim
                if not first_state.accelerations:
                    first_state.accelerations = [0.0] * dim
                for i in range(dim):
                    second_state.velocities[i] = (first_state.velocities[i] + (first_state.accelerations[i]
                                                  + second_state.accelerations[i]) * 0.5 * delta_t)
            for i in range(dim):
                second_state.positions[i] = (first_state.positions[i]
                                             + (first_state.velocities[i] + second_state.velocities[i]) * 0.5 * delta_t)
