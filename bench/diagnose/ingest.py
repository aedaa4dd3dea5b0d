"""Obstacle ingest: a MarkerArray's CDR bytes -> ObstacleSnapshot, the old decoder against the new.

usage: .venv/bin/python -m bench.diagnose.ingest [--old-rev REV] [--seconds S]   (writes out/diagnose/ingest.json)

  old     rosbags' CDR deserializer into message objects, then the per-marker Python loop
          (paci_watchdog/conversions.py as it was at --old-rev, loaded from git)
  gather  rosbags' deserializer, then columns gathered from the objects (marker_columns) and the
          numpy validation and grouping
  new     the bytes parsed with numpy given the CDR layout (read_marker_array_cdr: only the
          variable-length fields are walked, runs of markers laid out alike are taken at once), then
          the same numpy validation and grouping
  reader  MarkerArrayReader, as the node reads a stream: after the first message, one laid out the
          same (here: the same message again) has only its numbers read, checked and assembled, in
          one compiled call (kernels.reread_numbers; the kernels are loaded first, as the node has them)
  reader, numpy   the same re-read with numpy (the node's until the kernels load, and with
          use_marker_orientation)

Messages: 1, 10, 50 obstacles x 50 steps, SPHERE markers with a growth_rate text, as rclpy serializes
them (what the node's raw subscription receives). Every variant must give the same snapshot.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
import types

import numpy as np
from rclpy.serialization import serialize_message

from bench.common import REPO
from bench.common import write_diagnosis as write
from paci_watchdog.check import kernels
from paci_watchdog.core.obstacles import make_obstacle
from paci_watchdog.ros.build import obstacles_to_markers
from paci_watchdog.ros.cdr import jazzy_typestore
from paci_watchdog.ros.marker_cdr import read_marker_array_cdr
from paci_watchdog.ros.marker_decode import MarkerArrayReader, obstacles_from_markers

MARKERS_TYPE = "visualization_msgs/msg/MarkerArray"
START_NS = 1_800_000_000 * 1_000_000_000


def old_conversions(rev: str) -> types.ModuleType:
    """conversions.py at `rev`, importable beside today's package (its relative imports resolve there)."""
    source = subprocess.run(["git", "show", f"{rev}:paci_watchdog/conversions.py"], cwd=REPO, check=True,
                            capture_output=True, text=True).stdout
    module = types.ModuleType("paci_watchdog._conversions_old")
    module.__package__ = "paci_watchdog"
    sys.modules[module.__name__] = module
    exec(compile(source, f"{rev}:paci_watchdog/conversions.py", "exec"), module.__dict__)
    return module


def message(obstacles: int, steps: int, seed: int = 0) -> bytes:
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * 0.1
    predictions = []
    for i in range(obstacles):
        start, velocity = rng.uniform(-3, 3, 3), rng.uniform(-1, 1, 3)
        predictions.append(make_obstacle(f"person_{i}", 0.45, 1.7, 0.3, t, start + t[:, None] * velocity, 0.05,
                                         extents=np.array([0.3, 0.45, 1.7]) + 0.1 * t[:, None]))
    return serialize_message(obstacles_to_markers(predictions, START_NS, "world"))


def summary(snapshot) -> list[tuple]:
    """Comparable content of a snapshot, old tuples or new records (largest extents: the old model)."""
    out = []
    for o in snapshot.obstacles:
        if isinstance(o, tuple):
            oid, stamps, positions, extents, roll, rate = o
        else:
            oid, stamps, positions, extents, roll, rate = (o.id, o.stamps_ns, o.positions, o.largest_extents,
                                                           o.roll, o.growth_rate)
        out.append((oid, stamps.tolist(), np.round(positions, 12).tolist(), np.round(extents, 12).tolist(),
                    round(roll, 12), rate))
    return out


def timed(fn, seconds: float) -> dict:
    fn()  # warm
    samples = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end or len(samples) < 10:
        start = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - start) * 1e3)
    s = np.array(samples)
    return {"median_ms": round(float(np.median(s)), 4), "p10_ms": round(float(np.percentile(s, 10)), 4),
            "p90_ms": round(float(np.percentile(s, 90)), 4), "runs": len(samples)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--old-rev", default="883f248", help="git revision holding the old decoder")
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=1.0, help="time per variant and size")
    args = parser.parse_args()
    old = old_conversions(args.old_rev)
    store = jazzy_typestore()
    assert kernels.ready(), kernels.compile_error
    reader, numpy_reader = MarkerArrayReader(), MarkerArrayReader(compiled=False)
    variants = {
        "old": lambda data: old.obstacles_from_markers(store.deserialize_cdr(data, MARKERS_TYPE), "world"),
        "gather": lambda data: obstacles_from_markers(store.deserialize_cdr(data, MARKERS_TYPE), "world"),
        "new": lambda data: obstacles_from_markers(read_marker_array_cdr(data), "world"),
        "reader": lambda data: reader.read(data, "world"),
        "reader, numpy": lambda data: numpy_reader.read(data, "world"),
    }
    rows = []
    for count in (1, 10, 50):
        data = message(count, args.steps)
        reference = summary(variants["old"](data))
        row = {"obstacles": count, "steps": args.steps, "markers": count * args.steps, "bytes": len(data)}
        for name, fn in variants.items():
            assert summary(fn(data)) == reference, f"{name} decodes a different snapshot"
            row[name] = timed(lambda fn=fn, data=data: fn(data), args.seconds)
        row["speedup_new_vs_old"] = round(row["old"]["median_ms"] / row["new"]["median_ms"], 1)
        row["speedup_reader_vs_old"] = round(row["old"]["median_ms"] / row["reader"]["median_ms"], 1)
        row["speedup_compiled_reread"] = round(row["reader, numpy"]["median_ms"] / row["reader"]["median_ms"], 2)
        rows.append(row)
        print(f"{count:3d} obstacles x {args.steps} steps ({len(data)} B): old {row['old']['median_ms']:.3f} ms, "
              f"gather {row['gather']['median_ms']:.3f} ms, new {row['new']['median_ms']:.3f} ms "
              f"(x{row['speedup_new_vs_old']}), reader {row['reader']['median_ms']:.3f} ms "
              f"(x{row['speedup_reader_vs_old']}; numpy re-read {row['reader, numpy']['median_ms']:.3f} ms, "
              f"x{row['speedup_compiled_reread']})")
    path = write("ingest", {"old_rev": args.old_rev, "command": "bench/diagnose/ingest.py " + " ".join(sys.argv[1:]),
                            "what": "MarkerArray CDR bytes -> ObstacleSnapshot (decode, validate, group), median "
                                    "of repeated runs, one process", "results": rows})
    print(f"written {path}")


if __name__ == "__main__":
    main()
