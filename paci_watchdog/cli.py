"""`paci-watchdog` command line: check scenarios offline (and, later, replay bags and run the demo).

Exit codes: 0 no collision predicted, 1 a collision predicted, 2 bad input (message on stderr).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence

from .errors import InputError
from .watchdog import METHODS, Watchdog, WatchdogSettings, segments_text

EXIT_CLEAR, EXIT_COLLISION, EXIT_BAD_INPUT = 0, 1, 2


def add_method_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by every command that judges plans."""
    d = WatchdogSettings()
    parser.add_argument("--method", choices=METHODS, default=d.method,
                        help="conservative (default, never misses) or paper (the published method)")
    parser.add_argument("--resolution", type=int, default=d.resolution, help="paper: poses along the plan")
    parser.add_argument("--mesh", type=int, nargs=2, metavar=("M", "N"), default=list(d.mesh),
                        help="paper: Coons patch mesh")
    parser.add_argument("--grid", type=float, default=d.grid, help="paper: grid spacing (m)")
    parser.add_argument("--time-step", type=float, default=d.time_step, help="paper: time step (s)")
    parser.add_argument("--arm-width", type=float, default=d.arm_width, help="paper: arm width (m)")
    parser.add_argument("--safety-margin", type=float, default=d.safety_margin, help="conservative: margin (m)")
    parser.add_argument("--joint-uncertainty", type=float, default=d.joint_uncertainty,
                        help="conservative: joint position uncertainty (rad)")
    parser.add_argument("--interpolation-tolerance", type=float, default=d.interpolation_tolerance,
                        help="conservative: bound on motion within a slab (m)")


def settings_from_args(args: argparse.Namespace) -> WatchdogSettings:
    return WatchdogSettings(method=args.method, resolution=args.resolution, mesh=tuple(args.mesh), grid=args.grid,
                            time_step=args.time_step, arm_width=args.arm_width, safety_margin=args.safety_margin,
                            joint_uncertainty=args.joint_uncertainty,
                            interpolation_tolerance=args.interpolation_tolerance)


def _fmt_time(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _fmt_sep(value: float | None) -> str:
    if value is None:
        return "n/a"
    return "inf" if value == float("inf") else f"{value:+.3f}"


def cmd_check(args: argparse.Namespace) -> int:
    from .scenario import load_scenario

    settings = settings_from_args(args)
    any_collision = False
    bad = False
    for path in args.files:
        try:
            scenario = load_scenario(path)
            dog = Watchdog(scenario.robot, settings)
            dog.set_plan(scenario.plan)
            verdict = dog.check(scenario.obstacles)
        except InputError as exc:
            print(f"paci-watchdog: error: {exc}", file=sys.stderr)
            bad = True
            continue
        any_collision |= verdict.collision
        if args.json:
            print(json.dumps({"scenario": scenario.name, "collision": verdict.collision,
                              "method": verdict.method, "resolution": verdict.resolution,
                              "obstacles": [o.to_json() for o in verdict.obstacles],
                              "timing_ms": {"sweep": round(dog.sweep_ms, 3), "check": round(verdict.check_ms, 3)}}),
                  flush=True)
            continue
        print(f"{scenario.name}  robot={scenario.robot.name}  method={verdict.method}  "
              f"resolution={verdict.resolution}  segments={scenario.plan.segment_count}  "
              f"sweep={dog.sweep_ms:.1f} ms  check={verdict.check_ms:.2f} ms")
        print(f"  {'obstacle':<16} {'verdict':<10} {'first (s)':>9} {'min sep (m)':>11}  at-risk segments")
        for o in verdict.obstacles:
            print(f"  {o.id:<16} {'COLLISION' if o.collision else 'clear':<10} {_fmt_time(o.first_collision_time):>9} "
                  f"{_fmt_sep(o.min_separation):>11}  {segments_text(o.at_risk_segments)}")
        if args.plot:
            from .plot import plot_scenario

            out = f"{scenario.name}.png" if len(args.files) > 1 or not args.plot.endswith(".png") else args.plot
            plot_scenario(scenario, settings, out)
            print(f"  picture: {out}")
    if bad:
        return EXIT_BAD_INPUT
    return EXIT_COLLISION if any_collision else EXIT_CLEAR


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="paci-watchdog", description="Predictive collision watchdog (PACI).")
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="judge scenario files offline")
    check.add_argument("files", nargs="+", help="scenario YAML files")
    add_method_options(check)
    check.add_argument("--json", action="store_true", help="one JSON line per scenario")
    check.add_argument("--plot", metavar="FIG.png", default=None, help="write a picture per scenario")
    check.set_defaults(func=cmd_check)
    from . import demo

    demo.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    start = time.perf_counter()
    try:
        code = args.func(args)
    except InputError as exc:
        print(f"paci-watchdog: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    if getattr(args, "verbose", False):
        print(f"done in {time.perf_counter() - start:.2f} s", file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
