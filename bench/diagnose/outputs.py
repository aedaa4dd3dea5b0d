"""The node's outputs: each message built as an object and published (rclpy converts it, then serializes), against
the CDR bytes built directly (conversions.at_risk_cdr, float64_cdr, diagnostics_cdr) and published as they are.

usage: .venv/bin/python -m bench.diagnose.outputs [--repeat 2000]   (writes out/diagnose/outputs.json)

Per message: build, publish and their sum (microseconds, the best of 5 blocks of --repeat calls), a publisher
in this process with no subscriber (the node's cost, not the transport's). The diagnostics carry the values a
judgement of the node carries (16 of them); the objects are built as the node built them before it published
bytes (a KeyValue per value).
"""

from __future__ import annotations

import argparse
import timeit
from types import SimpleNamespace

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from std_msgs.msg import Float64, Int32MultiArray

from bench.common import write_diagnosis as write
from paci_watchdog.ros.build import DIAGNOSTIC_NAME, at_risk_cdr, at_risk_msg, diagnostics_cdr, float64_cdr, float_msg

STAMP_NS = 1_800_000_000_123_456_789


def diagnostics_object(judgement, stamp_ns: int, hardware_id: str) -> DiagnosticArray:
    status = DiagnosticStatus(level=bytes([judgement.level]), name=DIAGNOSTIC_NAME, message=judgement.message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=str(v)) for k, v in judgement.values.items()])
    out = DiagnosticArray(status=[status])
    out.header.stamp = Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    return out


def best_us(fn, repeat: int) -> float:
    return min(timeit.repeat(fn, number=repeat, repeat=5)) / repeat * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=2000)
    args = ap.parse_args()
    values = {"plan": "stamp 1800000000.100 s, 100 points", "obstacles": 3, "closest obstacle": "person_2",
              "min separation (m)": "0.1234", "time to collision (s)": "1.250", "segments at risk": "12-19,23",
              **{f"value {i}": f"{i * 0.37:.3f}" for i in range(10)}}
    judgement = SimpleNamespace(level=1, message="collision predicted with person_2 in 1.25 s", values=values)
    segments = [*range(12, 20), 23]
    cases = {
        "at_risk_segments": (Int32MultiArray, lambda: at_risk_msg(segments), lambda: at_risk_cdr(segments)),
        "time_to_collision": (Float64, lambda: float_msg(1.25), lambda: float64_cdr(1.25)),
        "diagnostics": (DiagnosticArray, lambda: diagnostics_object(judgement, STAMP_NS, "/paci_watchdog"),
                        lambda: diagnostics_cdr(judgement, STAMP_NS, "/paci_watchdog")),
    }
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node("outputs_bench", context=context)
    rows = {}
    try:
        for name, (kind, as_object, as_bytes) in cases.items():
            pub = node.create_publisher(kind, f"/bench/{name}", 10)
            row = {}
            for way, build in (("object", as_object), ("cdr", as_bytes)):
                message = build()
                build_us = best_us(build, args.repeat)
                publish_us = best_us(lambda m=message, p=pub: p.publish(m), args.repeat)
                row[way] = {"build_us": build_us, "publish_us": publish_us, "total_us": build_us + publish_us}
            rows[name] = row
            print(f"{name:18s} object {row['object']['build_us']:6.1f} + {row['object']['publish_us']:6.1f} us   "
                  f"cdr {row['cdr']['build_us']:6.1f} + {row['cdr']['publish_us']:6.1f} us   "
                  f"(total x{row['object']['total_us'] / row['cdr']['total_us']:.2f})")
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    print("wrote", write("outputs", {"repeat": args.repeat, "values": len(values), "messages": rows}))


if __name__ == "__main__":
    main()
