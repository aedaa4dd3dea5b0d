"""`paci-watchdog` command line: check scenarios offline (and, later, replay bags and run the demo).

Exit codes: 0 no collision predicted, 1 a collision predicted, 2 bad input (message on stderr).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from .errors import InputError
from .settings import PARAMETERS, ParameterSpec, WatchdogSettings, specs
from .watchdog import Watchdog, segments_text

EXIT_CLEAR, EXIT_COLLISION, EXIT_BAD_INPUT = 0, 1, 2
# session parameters of the timing model a replay with joint_states uses, offered as replay options
REPLAY_TIMING_PARAMETERS = ("min_speed_scale", "timing_tolerance", "tracking_tolerance", "joint_states_timeout",
                            "require_joint_states")


def _method_specs() -> list[ParameterSpec]:
    return [s for s in specs(WatchdogSettings) if not s.internal]


def add_method_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by every command that judges plans: one per method parameter of the schema."""
    for spec in _method_specs():
        option: dict = {"default": list(spec.default) if spec.is_list else spec.default,
                        "help": spec.text.replace("%", "%%") + " (default: %(default)s)"}
        if spec.choices:
            option["choices"] = spec.choices
        if spec.kind is not str:
            option["type"] = spec.kind
        if spec.is_list:
            option["nargs"] = spec.length or "+"
        parser.add_argument("--" + spec.name.replace("_", "-"), **option)


def settings_from_args(args: argparse.Namespace) -> WatchdogSettings:
    return WatchdogSettings(**{spec.name: getattr(args, spec.name) for spec in _method_specs()})


def error_line(reason: object) -> str:
    """The one stderr line of a bad input: whitespace (YAML marks, rosbags' messages) folded, length bounded."""
    text = " ".join(str(reason).split())
    return f"paci-watchdog: error: {text if len(text) <= 600 else text[:600] + '...'}"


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
            reason = str(exc)
            print(error_line(reason if reason.startswith(str(path)) else f"{path}: {reason}"), file=sys.stderr)
            bad = True
            continue
        except (KeyboardInterrupt, BrokenPipeError):
            raise
        except Exception as exc:
            print(error_line(f"{path}: cannot be checked: internal error {exc!r}"), file=sys.stderr)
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


def _robot_from_args(args: argparse.Namespace):
    from .model import load_robot

    if getattr(args, "urdf", None):
        return load_robot(urdf=args.urdf)
    if getattr(args, "robot_model", None):
        return load_robot(args.robot_model)
    return None


def cmd_replay(args: argparse.Namespace) -> int:
    from .session import ERROR, WARN, SessionConfig

    config = SessionConfig(settings=settings_from_args(args), uncertainty_growth_rate=args.growth_rate,
                           prediction_timeout=args.prediction_timeout, publish_markers=not args.no_markers,
                           **{name: getattr(args, name) for name in REPLAY_TIMING_PARAMETERS})
    robot = _robot_from_args(args)
    any_collision = False
    last_of_plan: dict = {}  # each plan's last verdict
    plan_names: dict[int, str] = {}
    first_stamp = None
    last_judged = None
    for v in _replayed(args, robot, config):
        any_collision |= v.level == WARN
        last_of_plan[v.plan_index] = v
        if v.judged and v.obstacles:
            last_judged = v.judged
        if args.json:
            print(json.dumps(v.to_json()), flush=True)
            continue
        first_stamp = v.stamp_ns if first_stamp is None else first_stamp
        if v.plan_index not in plan_names:
            plan_names[v.plan_index] = f"plan {v.plan_index}"
            title = "before any plan" if v.plan_index < 0 else f"plan {v.plan_index}"
            print(f"--- {title} (bag time +{(v.stamp_ns - first_stamp) * 1e-9:.3f} s)")
        ttc = "-" if v.time_to_collision == float("inf") else f"{v.time_to_collision:.2f} s"
        level = {0: "OK", 1: "WARN", 2: "ERROR"}[v.level]
        at_risk = segments_text(v.at_risk_segments)
        print(f"  +{(v.stamp_ns - first_stamp) * 1e-9:7.3f} s  {level:<5} at-risk {at_risk:<10} "
              f"time to collision {ttc:<8} | {v.message}")
    if args.out:
        print(f"written {args.out}", file=sys.stderr)
    if args.plot:
        if last_judged is None:
            print("paci-watchdog: nothing to draw: no plan was judged against obstacles", file=sys.stderr)
        else:
            from .plot import plot_judgement

            robot_model, plan, predictions = last_judged
            print(plot_judgement(robot_model, plan, predictions, config.settings, args.plot,
                                 f"{args.bag}: the last plan against the last predictions"), file=sys.stderr)
    # not ruled out either: a plan that ended the bag failing safe (never judged, or no longer), segments flagged
    unjudged = any(v.level == ERROR and v.at_risk_segments for v in last_of_plan.values())
    return EXIT_COLLISION if any_collision or unjudged else EXIT_CLEAR


def _replayed(args: argparse.Namespace, robot, config):
    """The replay's verdicts; any failure of reading the bag is bad input naming it, never a traceback."""
    from .bag import replay

    try:
        yield from replay(args.bag, robot, config, args.plan_topic, args.obstacles_topic,
                          args.robot_description_topic, args.out, args.storage, args.joint_states_topic)
    except (InputError, KeyboardInterrupt, BrokenPipeError):
        raise
    except Exception as exc:
        raise InputError(f"bag {args.bag}: cannot be replayed: {exc!r}") from exc


def cmd_scenario_to_bag(args: argparse.Namespace) -> int:
    from .bag import scenario_to_bag
    from .scenario import load_scenario

    count = scenario_to_bag(load_scenario(args.scenario), args.out, args.storage, args.lead, args.snapshot_period,
                            with_robot_description=not args.no_robot_description,
                            joint_states=not args.no_joint_states, joint_states_topic=args.joint_states_topic)
    print(f"written {args.out}: {count} messages ({args.storage})")
    return EXIT_CLEAR


def cmd_plot(args: argparse.Namespace) -> int:
    from .plot import plot_scenario
    from .scenario import load_scenario

    print(plot_scenario(load_scenario(args.scenario), settings_from_args(args), args.output))
    return EXIT_CLEAR


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="paci-watchdog", description="Predictive collision watchdog (PACI).")
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="judge scenario files offline")
    check.add_argument("files", nargs="+", help="scenario YAML files")
    add_method_options(check)
    check.add_argument("--json", action="store_true", help="one JSON line per scenario")
    check.add_argument("--plot", metavar="FIG.png", default=None, help="write a picture per scenario")
    check.set_defaults(func=cmd_check)
    rep = sub.add_parser("replay", help="replay a rosbag2 bag (sqlite3 or MCAP) through the watchdog, offline")
    rep.add_argument("bag")
    rep.add_argument("--plan-topic", default="/plan")
    rep.add_argument("--obstacles-topic", default="/obstacles")
    rep.add_argument("--robot-description-topic", default="/robot_description")
    rep.add_argument("--joint-states-topic", default="/joint_states",
                     help="sensor_msgs/JointState topic: the measured timing model (absent: nominal timing)")
    robot = rep.add_mutually_exclusive_group()
    robot.add_argument("--robot-model", help="example-robot-data name when the bag has no robot_description")
    robot.add_argument("--urdf", help="URDF file when the bag has no robot_description")
    add_method_options(rep)
    for option, name in (("--growth-rate", "uncertainty_growth_rate"), ("--prediction-timeout", "prediction_timeout")):
        rep.add_argument(option, type=float, default=PARAMETERS[name].default,
                         help=PARAMETERS[name].text + " (default: %(default)s)")
    for name in REPLAY_TIMING_PARAMETERS:
        spec = PARAMETERS[name]
        if spec.kind is bool:
            rep.add_argument("--" + name.replace("_", "-"), action="store_true", default=spec.default,
                             help=spec.text.replace("%", "%%"))
        else:
            rep.add_argument("--" + name.replace("_", "-"), type=spec.kind, default=spec.default,
                             help=spec.text.replace("%", "%%") + " (default: %(default)s)")
    rep.add_argument("--no-markers", action="store_true", help="do not write ~/markers into --out")
    rep.add_argument("--json", action="store_true", help="one JSON line per verdict")
    rep.add_argument("--out", help="write a bag with the inputs and the node's outputs")
    rep.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="storage of --out")
    rep.add_argument("--plot", metavar="FIG.png", help="draw the last plan against the last predictions")
    rep.set_defaults(func=cmd_replay)
    s2b = sub.add_parser("scenario-to-bag", help="write a scenario as a live cell records it: the plan, "
                         "the executed /joint_states (100 Hz) and predictor snapshots every 0.1 s")
    s2b.add_argument("scenario")
    s2b.add_argument("out")
    s2b.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    s2b.add_argument("--no-robot-description", action="store_true")
    s2b.add_argument("--lead", type=float, default=1.0, help="s from the bag's start to the plan's start "
                     "(default: %(default)s)")
    s2b.add_argument("--snapshot-period", type=float, default=0.1, help="s between obstacle snapshots "
                     "(default: %(default)s)")
    s2b.add_argument("--joint-states-topic", default="/joint_states",
                     help="topic of the executed robot's sensor_msgs/JointState at 100 Hz (default: %(default)s)")
    s2b.add_argument("--no-joint-states", action="store_true", help="write no joint_states (nominal timing)")
    s2b.set_defaults(func=cmd_scenario_to_bag)
    plot = sub.add_parser("plot", help="draw a scenario: sweeps coloured by time, collisions in red")
    plot.add_argument("scenario")
    plot.add_argument("-o", "--output", required=True, help="PNG file")
    add_method_options(plot)
    plot.set_defaults(func=cmd_plot)
    from . import demo

    demo.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except InputError as exc:
        print(error_line(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return EXIT_CLEAR


if __name__ == "__main__":
    sys.exit(main())
