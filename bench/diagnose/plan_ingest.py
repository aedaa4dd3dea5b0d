"""Plan ingest: a JointTrajectory's CDR bytes -> core Plan, as the node took it before and as it takes it now.

usage: .venv/bin/python -m bench.diagnose.plan_ingest [--seconds S]   (writes out/diagnose/plan_ingest.json)

  objects  rclpy deserializes the bytes into message objects (what a typed subscription hands the
           callback), then conversions.plan_from_msg reads them point by point
  bytes    the raw subscription's bytes decoded with numpy (conversions.read_joint_trajectory_cdr: the
           header and names walked, the points read as arrays), then the same plan_from_msg

UR5 plans of 10 to 10 000 points with positions and velocities, serialized by rclpy. Both variants must
give the same Plan (checked); times include make_plan's validation and mapping, which both share.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from builtin_interfaces.msg import Duration
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from bench.common import write_diagnosis as write
from bench.diagnose.ingest import timed
from paci_watchdog.ros.decode import plan_from_msg
from paci_watchdog.session.session import _same_plan
from paci_watchdog.tools.scenario import cached_robot


def message(robot, points: int) -> bytes:
    t = np.linspace(0.0, 0.05 * points, points)
    q = np.array([0.0, -1.2, 1.4, -1.0, -1.57, 0.0]) + 0.5 * np.sin(t)[:, None]
    msg = JointTrajectory(joint_names=list(robot.joint_names), points=[
        JointTrajectoryPoint(positions=row.tolist(), velocities=(0.5 * np.cos(s) * np.ones(6)).tolist(),
                             time_from_start=Duration(sec=int(s), nanosec=int(round((s % 1) * 1e9)) % 10**9))
        for s, row in zip(t, q, strict=True)])
    return serialize_message(msg)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="per variant and plan size")
    args = parser.parse_args()
    robot = cached_robot("ur5", None, ())
    rows = []
    print(f"{'points':>7} {'objects p50 ms':>15} {'bytes p50 ms':>13} {'speed-up':>9}")
    for points in (10, 100, 1000, 10_000):
        data = message(robot, points)
        objects = plan_from_msg(deserialize_message(data, JointTrajectory), robot)
        from_bytes = plan_from_msg(data, robot)
        if not _same_plan(objects, from_bytes):
            raise SystemExit(f"{points} points: the two decoders give different plans")
        seconds = args.seconds * (3 if points >= 10_000 else 1)
        row = {"points": points, "bytes": len(data),
               "objects": timed(lambda d=data: plan_from_msg(deserialize_message(d, JointTrajectory), robot),
                                seconds),
               "bytes_decoded": timed(lambda d=data: plan_from_msg(d, robot), seconds)}
        rows.append(row)
        a, b = row["objects"]["median_ms"], row["bytes_decoded"]["median_ms"]
        print(f"{points:>7} {a:>15.3f} {b:>13.3f} {a / b:>8.1f}x")
    path = write("plan_ingest", {"command": "bench/diagnose/plan_ingest.py " + " ".join(sys.argv[1:]), "rows": rows})
    print(f"written {path}")


if __name__ == "__main__":
    main()
