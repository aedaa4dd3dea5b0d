"""`paci-watchdog` command line: check scenarios offline, replay bags, write scenarios as bags, draw, run the demo.

Exit codes: 0 no collision predicted, 1 a collision predicted, 2 bad input or an output that cannot be written
(one line on stderr naming it).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from collections import Counter
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from paci_watchdog.check.watchdog import Watchdog, segments_text
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.settings import NODE_NAME, PARAMETERS, ParameterSpec, WatchdogSettings, ladder_problem, specs

if TYPE_CHECKING:
    from paci_watchdog.check.advice import Advice
    from paci_watchdog.session.session import SessionConfig

EXIT_CLEAR, EXIT_COLLISION, EXIT_BAD_INPUT = 0, 1, 2
# replay options named otherwise than their parameter (the parameter's own name works too)
REPLAY_ALIASES = {"uncertainty_growth_rate": ("--growth-rate",), "urdf_path": ("--urdf",)}
# replay's --<name>-topic options
TOPIC_OPTIONS = ("plan", "obstacles", "robot_description", "joint_states", "speed_scaling")


def _method_specs() -> list[ParameterSpec]:
    return [s for s in specs(WatchdogSettings) if not s.internal]


def add_parameter_options(parser: argparse._ActionsContainer, parameters: Sequence[ParameterSpec],
                          unset: bool = False, aliases: Mapping[str, tuple[str, ...]] | None = None) -> None:
    """An option per schema parameter, named after it (--safety-margin for safety_margin), typed and
    ranged by the schema. unset: default None (the caller fills in the parameters file, then the schema)."""
    for spec in parameters:
        shown = list(spec.default) if spec.is_list else spec.default
        option: dict = {"dest": spec.name, "default": None if unset else shown,
                        "help": spec.text.replace("%", "%%") + (f" (default: {shown})" if unset
                                                                else " (default: %(default)s)")}
        if spec.choices:
            option["choices"] = spec.choices
        if spec.kind is bool:
            option["action"] = argparse.BooleanOptionalAction
        elif spec.kind is not str:
            option["type"] = spec.kind
        if spec.is_list:
            option["nargs"] = spec.length or "+"
        names = [*(aliases or {}).get(spec.name, ()), "--" + spec.name.replace("_", "-")]
        parser.add_argument(*names, **option)


def add_method_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by every command that judges plans: one per method parameter of the schema."""
    add_parameter_options(parser, _method_specs())


def settings_from_args(args: argparse.Namespace) -> WatchdogSettings:
    return WatchdogSettings(**{spec.name: getattr(args, spec.name) for spec in _method_specs()})


def error_line(reason: object, kind: str = "error") -> str:
    """The one stderr line of a bad input: whitespace (YAML marks, rosbags' messages) folded, length bounded."""
    text = " ".join(str(reason).split())
    return f"paci-watchdog: {kind}: {text if len(text) <= 600 else text[:600] + '...'}"


def warning_line(reason: object) -> str:
    """One stderr line about input that is judged all the same, but perhaps not as meant."""
    return error_line(reason, "warning")


def _fmt_time(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _fmt_sep(value: float | None) -> str:
    if value is None:
        return "n/a"
    return "inf" if value == float("inf") else f"{value:+.3f}"


def picture_paths(plot: str, files: Sequence[str]) -> list[str]:
    """Where `check --plot` draws each file, decided before any is judged so that a wrong path fails at once.

    One file: the path as given (a directory, existing or ending in /: DIR/<file name>.png). Several files:
    --plot names a directory (created if needed) and each picture is DIR/<file name>.png; a file, or a name
    with a picture suffix, is refused rather than silently replaced."""
    from paci_watchdog.tools.plot import picture_format, picture_formats

    folder = plot.endswith(("/", os.sep)) or os.path.isdir(plot)
    if len(files) == 1 and not folder:
        picture_format(plot)
        return [plot]
    if len(files) > 1 and not folder and (os.path.exists(plot) or
                                          os.path.splitext(plot)[1][1:].lower() in picture_formats()):
        raise InputError(f"--plot {plot}: with several scenario files --plot names a directory for their "
                         "pictures (each DIR/<file name>.png), not a file")
    names = [os.path.splitext(os.path.basename(f))[0] for f in files]
    twice = sorted(n for n, count in Counter(names).items() if count > 1)
    if twice:
        raise InputError(f"--plot {plot}: several scenario files are named {twice[0]}: their pictures "
                         "would overwrite one another")
    return [os.path.join(plot, f"{name}.png") for name in names]


def load_kernel(settings: WatchdogSettings) -> None:
    """Load (or compile) the conservative method's compiled check now, before anything is timed: else the first
    check of a run reports the kernel's load time as its own."""
    if settings.method == "conservative":
        from paci_watchdog.check import kernels

        kernels.ready()


def advice_text(advice: Advice | None) -> str:
    """The speed advice in one column: the safe scale, then each scale's run (x: collides, first contact)."""
    if advice is None:
        return "n/a (paper method)"
    runs = " ".join(f"{v.scale:g}:" + ("-" if v.clear is None else "ok" if v.clear else
                                       f"x@{v.first_collision_time:.2f}s") for v in advice.scales)
    return f"{advice.safe_speed_scale:g}  ({runs})"


def cmd_check(args: argparse.Namespace) -> int:
    from paci_watchdog.check.advice import advise
    from paci_watchdog.tools.scenario import load_scenario

    settings = settings_from_args(args)
    ladder = tuple(args.speed_scale_ladder)
    problem = ladder_problem(ladder)
    if problem:
        raise InputError(problem)
    pictures = picture_paths(args.plot, args.files) if args.plot else [None] * len(args.files)
    load_kernel(settings)
    any_collision = False
    bad = False
    for path, picture in zip(args.files, pictures, strict=True):
        try:
            scenario = load_scenario(path)
            dog = Watchdog(scenario.robot, settings)
            dog.set_plan(scenario.plan)
            verdict = dog.check(scenario.obstacles)
            advice = advise(dog, scenario.obstacles, ladder) if settings.method == "conservative" else None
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
                              **(advice.to_json() if advice else {"safe_speed_scale": None, "speed_scales": None}),
                              "timing_ms": {"sweep": round(dog.sweep_ms, 3), "check": round(verdict.check_ms, 3)}}),
                  flush=True)
        else:
            print(f"{scenario.name}  robot={scenario.robot.name}  method={verdict.method}  "
                  f"resolution={verdict.resolution}  segments={scenario.plan.segment_count}  "
                  f"sweep={dog.sweep_ms:.1f} ms  check={verdict.check_ms:.2f} ms")
            print(f"  {'safe speed scale':<16} {advice_text(advice)}")
            print(f"  {'obstacle':<16} {'verdict':<10} {'first (s)':>9} {'min sep (m)':>11}  at-risk segments")
            for o in verdict.obstacles:
                print(f"  {o.id:<16} {'COLLISION' if o.collision else 'clear':<10} "
                      f"{_fmt_time(o.first_collision_time):>9} {_fmt_sep(o.min_separation):>11}  "
                      f"{segments_text(o.at_risk_segments)}")
        if picture is not None:
            from paci_watchdog.tools.plot import plot_scenario

            try:
                plot_scenario(scenario, settings, picture, ladder)
            except InputError as exc:
                print(error_line(exc), file=sys.stderr)
                bad = True
                continue
            if args.json:  # stdout holds the JSON lines only: the picture is said on stderr, as replay says its files
                print(f"picture: {picture}", file=sys.stderr)
            else:
                print(f"  picture: {picture}")
    if bad:
        return EXIT_BAD_INPUT
    return EXIT_COLLISION if any_collision else EXIT_CLEAR


def cmd_replay(args: argparse.Namespace) -> int:
    from paci_watchdog.session.session import ERROR, WARN

    config = replay_config(args)
    if args.plot:
        from paci_watchdog.tools.plot import picture_format

        picture_format(args.plot)
    any_collision = False
    unchecked: dict[int, bool] = {}  # per plan: failed safe with segments flagged, not checked since
    plan_names: dict[int, str] = {}
    first_stamp = None
    last_judged = None
    shown = None  # what the last printed verdict said, numbers aside: timer verdicts print when that changes
    for v in _replayed(args, config):
        any_collision |= v.level == WARN
        if v.level == ERROR and v.at_risk_segments:
            unchecked[v.plan_index] = True
        elif v.checked:
            unchecked[v.plan_index] = False
        if v.judged and v.obstacles:
            last_judged = v.judged
        if args.json:
            print(json.dumps(v.to_json()), flush=True)
            continue
        first_stamp = v.stamp_ns if first_stamp is None else first_stamp
        said = (v.plan_index, v.level, tuple(v.at_risk_segments), re.sub(r"[-+\d.]+", "#", v.message))
        if v.trigger == "timer" and said == shown:
            continue
        shown = said
        if v.plan_index not in plan_names:
            plan_names[v.plan_index] = f"plan {v.plan_index}"
            title = "before any plan" if v.plan_index < 0 else f"plan {v.plan_index}"
            print(f"--- {title} (bag time +{(v.stamp_ns - first_stamp) * 1e-9:.3f} s)")
        ttc = "-" if v.time_to_collision == float("inf") else f"{v.time_to_collision:.2f} s"
        level = {0: "OK", 1: "WARN", 2: "ERROR"}[v.level]
        at_risk = segments_text(v.at_risk_segments)
        print(f"  +{(v.stamp_ns - first_stamp) * 1e-9:7.3f} s  {v.trigger:<10} {level:<5} at-risk {at_risk:<10} "
              f"time to collision {ttc:<8} | {v.message}")
    if args.out:
        print(f"written {args.out}", file=sys.stderr)
    if args.plot:
        if last_judged is None:
            print("paci-watchdog: nothing to draw: no plan was judged against obstacles", file=sys.stderr)
        else:
            from paci_watchdog.tools.plot import plot_judgement

            robot_model, plan, predictions = last_judged
            plot_judgement(robot_model, plan, predictions, config.settings, args.plot,
                           f"{args.bag}: the last plan against the last predictions")
            print(f"picture: {args.plot}", file=sys.stderr)
    # not ruled out either: a plan that failed safe (segments flagged) and was not checked again after it,
    # whatever came later ("plan finished" is no check)
    unjudged = any(unchecked.values())
    return EXIT_COLLISION if any_collision or unjudged else EXIT_CLEAR


def replay_config(args: argparse.Namespace) -> SessionConfig:
    """The replay's parameters: the schema's defaults, then --params-file as the node --node-name would read
    it, then the options given (--robot-model replaces a urdf_path from the file, as urdf_path wins)."""
    from paci_watchdog.session.session import SessionConfig

    values: dict = {}
    if args.params_file:
        from paci_watchdog.ros.parameters import parameters_from_file

        ignored: list[str] = []
        values = parameters_from_file(args.params_file, args.node_name, ignored)
        if ignored:  # a misspelt name or node key, a value set twice: the node names it in its log and diagnostics
            print(warning_line(f"parameters file {args.params_file}: ignored parameters (the node does not declare "
                               f"them, they are for no node of this name, or a later value replaces them): "
                               f"{', '.join(ignored)}"), file=sys.stderr)
    values.update({name: getattr(args, name) for name in PARAMETERS if getattr(args, name) is not None})
    if args.robot_model is not None:
        values["urdf_path"] = ""
    return SessionConfig.from_values(values)


def resolve_topic(name: str, node_name: str, option: str = "topic") -> str:
    """A topic name as the node --node-name resolves it (no remapping): absolute as it is, `~/x` under the
    node's name, any other relative one under its namespace. A name ROS would refuse (`bad topic!`, `/a//b`,
    a `{substitution}`) is bad input naming `option`, not a topic that silently never matches."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name
    from rclpy.validate_topic_name import validate_topic_name

    try:
        validate_topic_name(name)
        if name.startswith("/"):
            resolved = name
        elif name.startswith("~"):
            resolved = node_name + name[1:]
        else:
            resolved = f"{node_name.rpartition('/')[0]}/{name}"
        validate_full_topic_name(resolved)
    except InvalidTopicNameException as exc:  # its message: a first line, then the name with a caret under it
        reason = str(exc).splitlines()[0].removeprefix("Invalid topic name: ").rstrip(":")
        raise InputError(f"{option} {name!r} is not a ROS topic name: {reason}") from None
    return resolved


def _replayed(args: argparse.Namespace, config):
    """The replay's verdicts; any failure of reading the bag is bad input naming it, never a traceback."""
    from paci_watchdog.tools.bag import JOINT_STATES_TYPE, replay

    plan, obstacles, description, joint_states, speed_scaling = (
        resolve_topic(getattr(args, f"{topic}_topic"), args.node_name, f"--{topic.replace('_', '-')}-topic")
        for topic in TOPIC_OPTIONS)

    def unused(topics: list[str]) -> None:  # said once, before the timeline: else it silently times nominally
        print(warning_line(f"bag {args.bag} has {JOINT_STATES_TYPE} on {', '.join(topics)}, which this replay does "
                           f"not read (it reads {joint_states}); to time the plan by "
                           f"{'them' if len(topics) == 1 else 'one of them'}, give --joint-states-topic "
                           f"{topics[0] if len(topics) == 1 else 'TOPIC'}"), file=sys.stderr)

    try:
        yield from replay(args.bag, None, config, plan, obstacles, description, args.out, args.storage, joint_states,
                          timer=not args.no_timer, on_unused_joint_states=unused,
                          resolve=lambda topic: resolve_topic(topic, args.node_name, "path topic"),
                          speed_scaling_topic=speed_scaling)
    except (InputError, KeyboardInterrupt, BrokenPipeError):
        raise
    except Exception as exc:
        raise InputError(f"bag {args.bag}: cannot be replayed: {exc!r}") from exc


def cmd_scenario_to_bag(args: argparse.Namespace) -> int:
    from paci_watchdog.tools.bag import scenario_to_bag
    from paci_watchdog.tools.scenario import load_scenario

    # resolved as replay resolves it by default, so `replay --joint-states-topic X` reads what this wrote
    joint_states_topic = resolve_topic(args.joint_states_topic, "/" + NODE_NAME, "--joint-states-topic")
    scenario = load_scenario(args.scenario)
    try:
        count = scenario_to_bag(scenario, args.out, args.storage, args.lead, args.snapshot_period,
                                with_robot_description=not args.no_robot_description,
                                joint_states=not args.no_joint_states, joint_states_topic=joint_states_topic)
    except (InputError, KeyboardInterrupt, BrokenPipeError):
        raise
    except Exception as exc:  # said in one line (exit 2), never a traceback whose exit code reads "collision"
        raise InputError(f"{args.scenario}: cannot be written as a bag: internal error {exc!r}") from exc
    print(f"written {args.out}: {count} messages ({args.storage})")
    return EXIT_CLEAR


def cmd_plot(args: argparse.Namespace) -> int:
    from paci_watchdog.tools.plot import picture_format, plot_scenario
    from paci_watchdog.tools.scenario import load_scenario

    picture_format(args.output)
    ladder = tuple(args.speed_scale_ladder)
    problem = ladder_problem(ladder)
    if problem:
        raise InputError(problem)
    print(plot_scenario(load_scenario(args.scenario), settings_from_args(args), args.output, ladder))
    return EXIT_CLEAR


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="paci-watchdog", description="Predictive collision watchdog (PACI).")
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="judge scenario files offline")
    check.add_argument("files", nargs="+", help="scenario YAML files")
    add_method_options(check)
    add_parameter_options(check, [PARAMETERS["speed_scale_ladder"]])
    check.add_argument("--json", action="store_true", help="one JSON line per scenario")
    check.add_argument("--plot", metavar="PATH", default=None,
                       help="write a picture per scenario: with one file at PATH as given (the format from its "
                       "suffix: .png, .svg, .pdf, ...), or PATH/<file name>.png when PATH is a directory; with "
                       "several files PATH is a directory (created if needed) holding one <file name>.png each")
    check.set_defaults(func=cmd_check)
    rep = sub.add_parser("replay", help="replay a rosbag2 bag (sqlite3 or MCAP) through the watchdog, offline")
    rep.add_argument("bag", help="a rosbag2 bag folder (with its metadata.yaml)")
    rep.add_argument("--node-name", default="/" + NODE_NAME, help="the node's fully qualified name: which entries "
                     "of --params-file apply, and the namespace relative topic names resolve in (default: "
                     "%(default)s)")
    for topic in TOPIC_OPTIONS:
        rep.add_argument(f"--{topic.replace('_', '-')}-topic", default=topic,
                         help=f"the node's {topic} topic (default: %(default)s, resolved as the node resolves it)")
    rep.add_argument("--params-file", metavar="YAML", help="the node's ROS 2 parameters file (as given to "
                     "--ros-args --params-file), read as the node --node-name reads it, before the options below")
    robot = rep.add_mutually_exclusive_group()  # the model until the bag's robot_description replaces it
    robot_specs = [PARAMETERS["robot_model"], PARAMETERS["urdf_path"]]
    add_parameter_options(robot, robot_specs, unset=True, aliases=REPLAY_ALIASES)
    add_parameter_options(rep, [s for s in PARAMETERS.values() if s not in robot_specs], unset=True,
                          aliases=REPLAY_ALIASES)
    rep.add_argument("--no-markers", dest="publish_markers", action="store_const", const=False,
                     help="do not write ~/markers into --out (--no-publish-markers)")
    rep.add_argument("--no-timer", action="store_true", help="judge on arrivals only, not at check_rate between "
                     "them as the node's re-check timer does")
    rep.add_argument("--json", action="store_true", help="one JSON line per verdict")
    rep.add_argument("--out", metavar="OUT_BAG", help="write a new bag (a folder that must not exist) with the "
                     "inputs and the node's outputs")
    rep.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                     help="storage of --out (default: %(default)s)")
    rep.add_argument("--plot", metavar="FIG.png", help="draw the last plan against the last predictions (the "
                     "format from the suffix: .png, .svg, .pdf, ...)")
    rep.set_defaults(func=cmd_replay)
    s2b = sub.add_parser("scenario-to-bag", help="write a scenario as a live cell records it: the plan, "
                         "the executed /joint_states (100 Hz) and predictor snapshots every 0.1 s")
    s2b.add_argument("scenario", help="scenario YAML file")
    s2b.add_argument("out", metavar="OUT_BAG", help="the bag to write: a folder that must not exist")
    s2b.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                     help="storage of the bag (default: %(default)s)")
    s2b.add_argument("--no-robot-description", action="store_true", help="write no /robot_description (a "
                     "replay then takes the robot from --robot-model or --urdf)")
    s2b.add_argument("--lead", type=float, default=1.0, help="s from the bag's start to the plan's start "
                     "(default: %(default)s)")
    s2b.add_argument("--snapshot-period", type=float, default=0.1, help="s between obstacle snapshots "
                     "(default: %(default)s)")
    s2b.add_argument("--joint-states-topic", default="/joint_states",
                     help="topic of the executed robot's sensor_msgs/JointState at 100 Hz; a relative name is put "
                     "under /, as replay resolves it with its default --node-name (default: %(default)s)")
    s2b.add_argument("--no-joint-states", action="store_true", help="write no joint_states (nominal timing)")
    s2b.set_defaults(func=cmd_scenario_to_bag)
    plot = sub.add_parser("plot", help="draw a scenario: sweeps coloured by time, collisions in red")
    plot.add_argument("scenario", help="scenario YAML file")
    plot.add_argument("-o", "--output", required=True, metavar="FIG.png",
                      help="picture file (the format from its suffix: .png, .svg, .pdf, ...)")
    add_method_options(plot)
    add_parameter_options(plot, [PARAMETERS["speed_scale_ladder"]])
    plot.set_defaults(func=cmd_plot)
    from paci_watchdog.tools import demo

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
