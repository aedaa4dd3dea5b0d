"""The parameter schema: every tunable declared once, as a field of a frozen dataclass.

A field's metadata (a ParameterSpec) says everything about it: default, description, unit, inclusive
range, read-only, and whether a change rebuilds the sweep. The node's declarations and descriptors, the
validation of live changes, the CLI's method options, config/paci_watchdog.yaml and the README's table
are all derived from it, so none of them can drift (test/test_parameters.py checks the files).

Two frozen dataclasses: WatchdogSettings (what builds a sweep: a sweep always knows what built it) and
SessionConfig (it, plus the node and session settings; one consistent set per check). To add a parameter,
add a field with `param(...)` to one of them, then run `python -m paci_watchdog.core.settings --write`.
Pure core: no rclpy, no messages (node.py turns a ParameterSpec into a ParameterDescriptor).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import numbers
import re
import sys
from collections.abc import Mapping
from dataclasses import Field, dataclass, field, fields
from pathlib import Path
from typing import Any

from paci_watchdog.core.errors import InputError

NODE_NAME = "paci_watchdog"  # the node's name: parameters files address it by this
METHODS = ("conservative", "paper")
NONE = "__none__"  # stands for an empty list: ROS cannot infer the type of an empty array parameter
SPEC = "paci_parameter"  # the field-metadata key holding a field's ParameterSpec
# Sections of the YAML file and the README table, in this order.
GROUPS = ("robot", "method", "paper method", "conservative method", "obstacles", "plan following", "outputs")


@dataclass(frozen=True)
class ParameterSpec:
    """Everything about one parameter; name and default are filled in from the field that carries it."""

    description: str
    unit: str = ""
    min: float | None = None  # inclusive; for a list, of each value
    max: float | None = None  # inclusive; for a list, of each value
    choices: tuple[str, ...] = ()
    length: int | None = None  # a list of exactly this many values
    decreasing: bool = False  # a list of at least one value, strictly decreasing (the speed ladder: fastest first)
    read_only: bool = False  # read at start-up only: refused as a live change
    rebuilds_sweep: bool = False  # changing it rebuilds the current plan's sweep
    group: str = ""
    internal: bool = False  # a tunable of the core only: not a node parameter, not in YAML or README
    name: str = ""
    default: Any = None

    def __post_init__(self) -> None:
        if (self.min is None) != (self.max is None):
            raise TypeError(f"parameter '{self.name or self.description}': give both min and max (ROS ranges need "
                            "both)")
        if not self.internal and self.group not in GROUPS:
            raise TypeError(f"parameter '{self.name or self.description}': group '{self.group}' is not one of "
                            f"{GROUPS}")

    @property
    def is_list(self) -> bool:
        return isinstance(self.default, tuple)

    @property
    def kind(self) -> type:
        """bool, int, float or str: of the value, or of each value of a list (from the default)."""
        return type(self.default[0] if self.is_list else self.default)

    @property
    def text(self) -> str:
        """The description with its unit: what `ros2 param describe` and the CLI help show."""
        return f"{self.description} ({self.unit})" if self.unit else self.description

    @property
    def range_text(self) -> str:
        """Range, choices and length in words; empty when anything of the right type goes."""
        parts = []
        if self.length is not None:
            parts.append(f"{self.length} values")
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        if self.min is not None:
            parts.append(("each in " if self.is_list else "") + f"[{_number(self.min)}, {_number(self.max or 0.0)}]")
        if self.decreasing:
            parts.append("strictly decreasing")
        return ", ".join(parts)

    @property
    def on_change(self) -> str:
        """What a live change does: refused (read-only), rebuilds the sweep, or applies at the next check."""
        return "read-only" if self.read_only else "rebuilds sweep" if self.rebuilds_sweep else "live"

    def coerce(self, value: Any) -> tuple[Any, str | None]:
        """The value as the declared type (lists as tuples), or a reason why it is not acceptable."""
        if not self.is_list:
            return self._coerce_one(value, self.name)
        if isinstance(value, str | bytes) or not hasattr(value, "__iter__"):
            return value, f"{self.name} must be a list, got {value!r}"
        items = []
        for raw in value:
            item, problem = self._coerce_one(raw, f"{self.name} values")
            if problem:
                return value, problem
            items.append(item)
        if self.length is not None and len(items) != self.length:
            return value, f"{self.name} must have {self.length} values, got {list(items)}"
        if self.decreasing and not items:
            return value, f"{self.name} needs at least one value"
        if self.decreasing and any(b >= a for a, b in itertools.pairwise(items)):
            return value, f"{self.name} must be strictly decreasing, got {list(items)}"
        return tuple(items), None

    def _coerce_one(self, value: Any, what: str) -> tuple[Any, str | None]:
        kind = self.kind
        if kind is bool:
            if isinstance(value, bool) or type(value).__name__ == "bool_":  # numpy's bool too
                return bool(value), None
            return value, f"{what} must be true or false, got {value!r}"
        if kind is str:
            if not isinstance(value, str):
                return value, f"{what} must be a string, got {value!r}"
            if self.choices and value not in self.choices:
                return value, f"{what} must be one of {self.choices}, got '{value}'"
            return value, None
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return value, f"{what} must be a number, got {value!r}"
        if kind is int:
            if not float(value).is_integer():
                return value, f"{what} must be an integer, got {value!r}"
            value = int(float(value))
        else:
            value = float(value)
            if not math.isfinite(value):
                return value, f"{what} must be finite, got {value}"
        if self.min is not None and self.max is not None and not self.min <= value <= self.max:
            return value, f"{what} must be in [{_number(self.min)}, {_number(self.max)}], got {value}"
        return value, None


def param(default: Any, description: str, **spec: Any) -> Any:
    """A dataclass field declaring one parameter: its default and its ParameterSpec (see there)."""
    return field(default=default, metadata={SPEC: ParameterSpec(description, default=default, **spec)})


_SPECS: dict[type, tuple[ParameterSpec, ...]] = {}


def specs(cls: type) -> tuple[ParameterSpec, ...]:
    """The ParameterSpecs of a schema dataclass, named after their fields, in declaration order (cached)."""
    if cls not in _SPECS:
        _SPECS[cls] = tuple(_named(f) for f in fields(cls) if SPEC in f.metadata)
    return _SPECS[cls]


def _named(f: Field) -> ParameterSpec:
    spec: ParameterSpec = f.metadata[SPEC]
    return spec if spec.name else ParameterSpec(**{**spec.__dict__, "name": f.name})


def _validate(instance: object) -> list[str]:
    """Coerce every declared field of a frozen instance to its type; the reasons it is out of range."""
    problems = []
    for spec in specs(type(instance)):
        value, problem = spec.coerce(getattr(instance, spec.name))
        if problem:
            problems.append(problem)
        else:
            object.__setattr__(instance, spec.name, value)
    return problems


@dataclass(frozen=True)
class WatchdogSettings:
    """Every tunable of both methods, frozen so a sweep always knows what built it (all rebuild it)."""

    method: str = param("conservative", "collision method (conservative never misses; paper is the published one)",
                        choices=METHODS, rebuilds_sweep=True, group="method")
    # paper method
    resolution: int = param(15, "paper method: poses along the plan", min=2, max=10_000, rebuilds_sweep=True,
                            group="paper method")
    mesh: tuple[int, int] = param((8, 8), "paper method: Coons patch mesh [m, n]", min=2, max=1000, length=2,
                                  rebuilds_sweep=True, group="paper method")
    grid: float = param(0.02, "paper method: grid spacing", unit="m", min=1e-4, max=10.0, rebuilds_sweep=True,
                        group="paper method")
    time_step: float = param(0.05, "paper method: time step", unit="s", min=1e-4, max=10.0, rebuilds_sweep=True,
                             group="paper method")
    arm_width: float = param(0.12, "paper method: arm width", unit="m", min=0.0, max=2.0, rebuilds_sweep=True,
                             group="paper method")
    # conservative method
    safety_margin: float = param(0.0, "conservative: distance added around the robot", unit="m", min=0.0, max=5.0,
                                 rebuilds_sweep=True, group="conservative method")
    joint_uncertainty: float = param(0.0, "conservative: revolute joint position uncertainty, turned into a "
                                     "Cartesian inflation per link", unit="rad", min=0.0, max=1.0,
                                     rebuilds_sweep=True, group="conservative method")
    prismatic_uncertainty: float = param(0.0, "conservative: prismatic joint position uncertainty, turned into a "
                                         "Cartesian inflation per link", unit="m", min=0.0, max=1.0,
                                         rebuilds_sweep=True, group="conservative method")
    interpolation_tolerance: float = param(0.015, "conservative: bound on motion within one slab (sets the "
                                           "resolution)", unit="m", min=1e-4, max=1.0, rebuilds_sweep=True,
                                           group="conservative method")
    max_slab_duration: float = param(0.02, "conservative: longest slab", unit="s", min=1e-4, max=10.0,
                                     rebuilds_sweep=True, group="conservative method")
    max_slabs: int = param(200_000, "conservative: refuse (fail safe) plans needing more slabs than this: "
                           "bounded build time", min=1, max=100_000_000, rebuilds_sweep=True,
                           group="conservative method")
    # internal tunables of the conservative check (read from the sweep's settings, hence rebuilds_sweep)
    distance_horizon: float = param(0.5, "conservative: separations beyond this are not refined", unit="m",
                                    min=0.0, max=100.0, rebuilds_sweep=True, internal=True)
    refine_iterations: int = param(2, "conservative: refinement steps of the segment-ellipsoid distance bound",
                                   min=0, max=100, rebuilds_sweep=True, internal=True)

    def __post_init__(self) -> None:
        problems = _validate(self)
        if problems:
            raise InputError("; ".join(problems))


@dataclass(frozen=True)
class SessionConfig:
    """Everything that decides a judgement, frozen: a check always runs against one consistent set.

    Built by parameter name with from_values (the node) or by keyword (CLI, tests); never positionally."""

    settings: WatchdogSettings = field(default_factory=WatchdogSettings)
    # robot
    robot_model: str = param("ur5", "example-robot-data robot used until a robot_description arrives",
                             read_only=True, group="robot")
    urdf_path: str = param("", "URDF file to load instead of robot_model (empty: use robot_model)", read_only=True,
                           group="robot")
    fixed_joint_names: tuple[str, ...] = param((NONE,), f"model joints the plan does not move, with "
                                               f"fixed_joint_values ({NONE}: none)", rebuilds_sweep=True,
                                               group="robot")
    fixed_joint_values: tuple[float, ...] = param((0.0,), "values of fixed_joint_names", unit="rad or m",
                                                  rebuilds_sweep=True, group="robot")
    planning_frame: str = param("", "frame of plans and obstacles (empty: the URDF's root link, world for the UR5)",
                                group="robot")
    # obstacles
    uncertainty_growth_rate: float = param(0.05, "growth of every obstacle semi-axis per second from the first "
                                           "predicted step", unit="m/s", min=0.0, max=10.0, group="obstacles")
    prediction_timeout: float = param(1.0, "predictions older than this fail safe", unit="s", min=1e-3, max=3600.0,
                                      group="obstacles")
    max_prediction_lead: float = param(2.0, "an obstacle whose first step lies further ahead than this fails safe "
                                       "(a predictor clock ahead of the watchdog's: a live predictor's first step is "
                                       "the present, set its latency here)", unit="s", min=0.0, max=86400.0,
                                       group="obstacles")
    require_predictions: bool = param(True, "until the first obstacle snapshot arrives, fail safe (ERROR 'no "
                                      "predictions yet', the plan flagged); false accepts an empty world",
                                      group="obstacles")
    use_marker_orientation: bool = param(False, "take obstacle orientation from the markers (x axis = depth)",
                                         group="obstacles")
    path_topics: tuple[str, ...] = param((NONE,), f"extra nav_msgs/Path topics, one obstacle each ({NONE}: none)",
                                         read_only=True, group="obstacles")
    path_sizes: tuple[float, ...] = param((0.0,), "width, height, depth per path topic, flattened (positive, "
                                          "3 per topic)", unit="m",
                                          min=0.0, max=100.0, read_only=True, group="obstacles")
    # plan following
    min_speed_scale: float = param(0.5, "the slowest fraction of planned speed the controller may run at",
                                   min=0.01, max=1.0, group="plan following")
    timing_tolerance: float = param(0.1, "how early or late the robot may be relative to its measured progress",
                                    unit="s", min=0.0, max=5.0, group="plan following")
    tracking_tolerance: float = param(0.1, "per joint: farther than this from every pose the robot can have "
                                      "reached = not following the plan", unit="rad or m", min=1e-4, max=3.2,
                                      group="plan following")
    joint_states_timeout: float = param(0.5, "joint states older than this count as missing", unit="s", min=0.01,
                                        max=60.0, group="plan following")
    speed_change_time: float = param(0.2, "speed advice and speed_scaling: how long the robot may keep its current "
                                     "rate after a new speed scale is sent or applied before it runs at it (the "
                                     "switching logic's, relay's and controller's reaction)", unit="s", min=0.0,
                                     max=10.0, group="plan following")
    require_joint_states: bool = param(False, "fail safe without recent joint states; false judges by the clock "
                                       "alone", group="plan following")
    # outputs
    check_rate: float = param(20.0, "re-check rate without new input: time to collision counts down, and an "
                              "input that stopped fails safe at the first re-check after its timeout", unit="Hz",
                              min=0.1, max=1000.0, group="outputs")
    publish_markers: bool = param(True, "publish RViz markers on ~/markers", group="outputs")
    markers_period: float = param(0.5, "minimum time between marker messages", unit="s", min=0.0, max=3600.0,
                                  group="outputs")
    speed_scale_ladder: tuple[float, ...] = param((1.0, 0.75, 0.5, 0.25, 0.0), "speed advice: the speed scales the "
                                                  "plan is judged at, strictly decreasing (1: as planned, 0: stop); "
                                                  "the advice is the largest whose run is clear, -1 when none is",
                                                  min=0.0, max=1.0, decreasing=True, group="outputs")
    speed_advice: bool = param(False, "publish ~/safe_speed_scale (and its diagnostics key) on every check: the "
                               "largest speed_scale_ladder value whose run stays clear; a check that flags "
                               "something then costs more than a check (the ladder judged: about 2x offline, "
                               "about 3x per obstacle in the node with the progress moving), so it is off unless a "
                               "switching logic reads it", group="outputs")

    def __post_init__(self) -> None:
        problems = [] if isinstance(self.settings, WatchdogSettings) else ["settings must be a WatchdogSettings"]
        problems += _validate(self)
        names = [n for n in self.fixed_joint_names if n != NONE]
        if names and len(names) != len(self.fixed_joint_values):
            problems.append(f"fixed_joint_names has {len(names)} names but fixed_joint_values has "
                            f"{len(self.fixed_joint_values)} values")
        topics = self.path_topic_names
        if topics and (len(self.path_sizes) != 3 * len(topics) or not all(v > 0 for v in self.path_sizes)):
            # a path obstacle without its size could not be judged: refused here, never left unwatched
            problems.append(f"path_sizes needs a positive width, height and depth for each of the {len(topics)} "
                            f"path_topics ({3 * len(topics)} numbers); got {list(self.path_sizes)}")
        if problems:
            raise InputError("; ".join(problems))

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> SessionConfig:
        """From parameter values by name (as on the node and in config/paci_watchdog.yaml); missing: default."""
        unknown = sorted(set(values) - set(PARAMETERS))
        if unknown:
            raise InputError(f"unknown parameters: {', '.join(unknown)}")
        problems, settings, config = [], WatchdogSettings(), None
        try:
            settings = WatchdogSettings(**{k: v for k, v in values.items() if k in _SETTINGS_NAMES})
        except InputError as exc:
            problems.append(str(exc))
        try:
            config = cls(settings=settings, **{k: v for k, v in values.items() if k not in _SETTINGS_NAMES})
        except InputError as exc:
            problems.append(str(exc))
        if problems or config is None:
            raise InputError("; ".join(problems))
        return config

    def values(self) -> dict[str, Any]:
        """Every parameter's value by name, the inverse of from_values."""
        return {name: getattr(self.settings if name in _SETTINGS_NAMES else self, name) for name in PARAMETERS}

    def sweep_key(self) -> tuple:
        """The values of every rebuilds-sweep field: when this differs, the current sweep is out of date."""
        return tuple(getattr(obj, spec.name) for obj in (self.settings, self) for spec in specs(type(obj))
                     if spec.rebuilds_sweep)

    @property
    def path_topic_names(self) -> list[str]:
        """The path topics configured (path_topics without the placeholder)."""
        return [t for t in self.path_topics if t != NONE]

    @property
    def fixed_joints(self) -> dict[str, float]:
        """Model joints the plan does not move and their values (fixed_joint_names without the placeholder)."""
        names = [n for n in self.fixed_joint_names if n != NONE]
        return dict(zip(names, self.fixed_joint_values, strict=False)) if names else {}

    @property
    def growth_rate(self) -> float:
        """uncertainty_growth_rate by the name the judging code reads."""
        return self.uncertainty_growth_rate


def ladder_problem(ladder: tuple[float, ...]) -> str | None:
    """Why a speed scale ladder cannot be judged (None: it can): the advice is "the largest clear value", read
    fastest first, so a ladder must be non-empty, within [0, 1] and strictly decreasing, as its spec declares."""
    return PARAMETERS["speed_scale_ladder"].coerce(tuple(ladder))[1]


_SETTINGS_NAMES = frozenset(s.name for s in specs(WatchdogSettings) if not s.internal)
# Every node parameter by name, grouped as in the YAML file and the README.
PARAMETERS: dict[str, ParameterSpec] = {
    s.name: s for s in sorted((s for cls in (WatchdogSettings, SessionConfig) for s in specs(cls) if not s.internal),
                              key=lambda s: GROUPS.index(s.group))}



# ------------------------------------------------------------------ generated files
def _number(value: float) -> str:
    """A number as YAML and the README write it: ints plain, floats with a point and no exponent."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    text = repr(float(value))
    if "e" in text:
        text = f"{value:.12f}".rstrip("0")
    return text if "." in text else text + ".0"


def yaml_value(value: Any) -> str:
    """A default as YAML: parsed back (PyYAML, the ROS parser) it is the same value and type."""
    if isinstance(value, tuple):
        return "[" + ", ".join(yaml_value(v) for v in value) + "]"
    if isinstance(value, str):
        plain = re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", value) and value.lower() not in (
            "true", "false", "yes", "no", "on", "off", "null", "y", "n")
        return value if plain else json.dumps(value)
    return _number(value)


GENERATED_NOTE = "generated from paci_watchdog/core/settings.py by `python -m paci_watchdog.core.settings --write`"


def render_yaml() -> str:
    """config/paci_watchdog.yaml: every parameter with its default, described."""
    lines = ["# Parameters of the paci_watchdog node.", f"# {GENERATED_NOTE[0].upper()}{GENERATED_NOTE[1:]}:",
             "# edit the schema there, not this file. The wildcard key applies in any namespace",
             "# (a bare node-name key would be ignored once the node runs in a namespace).",
             "/**/paci_watchdog:", "  ros__parameters:"]
    group = None
    for spec in PARAMETERS.values():
        if spec.group != group:
            group = spec.group
            lines.append(f"    # ---- {group}")
        notes = [n for n in (spec.range_text, "read-only" if spec.read_only else "",
                             "rebuilds the sweep" if spec.rebuilds_sweep else "") if n]
        lines.append(f"    # {spec.text}" + (f" -- {'; '.join(notes)}" if notes else ""))
        lines.append(f"    {spec.name}: {yaml_value(spec.default)}")
    return "\n".join(lines) + "\n"


def render_markdown() -> str:
    """The README's parameter table."""
    lines = ["| parameter | default | unit | range | on change | meaning |", "|---|---|---|---|---|---|"]
    for spec in PARAMETERS.values():
        cells = [f"`{spec.name}`", f"`{yaml_value(spec.default)}`", spec.unit, spec.range_text, spec.on_change,
                 spec.description.replace(NONE, f"`{NONE}`")]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


README_HEADING = "### Parameters"


def readme_table(readme: str) -> list[str]:
    """The table rows of the README's parameter section (the first table after its heading)."""
    lines = readme.splitlines()
    start = next((i for i, line in enumerate(lines) if line.startswith(README_HEADING)), None)
    if start is None:
        raise InputError(f"README has no '{README_HEADING}' section")
    first = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("|")), None)
    if first is None:
        return []
    end = next((i for i in range(first, len(lines)) if not lines[i].startswith("|")), len(lines))
    return lines[first:end]


def write_files(root: Path) -> list[Path]:
    """Regenerate config/paci_watchdog.yaml and the README's table under root; the files changed."""
    changed = []
    yaml_path = root / "config" / "paci_watchdog.yaml"
    if not yaml_path.exists() or yaml_path.read_text() != render_yaml():
        yaml_path.write_text(render_yaml())
        changed.append(yaml_path)
    readme_path = root / "README.md"
    readme = readme_path.read_text()
    old = readme_table(readme)
    new = render_markdown().splitlines()
    if old != new:
        if not old:
            raise InputError(f"README has no table under '{README_HEADING}' to replace")
        text = readme.replace("\n".join(old), "\n".join(new), 1)
        readme_path.write_text(text)
        changed.append(readme_path)
    return changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m paci_watchdog.core.settings",
                                     description="Print or write the files generated from the parameter schema.")
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--yaml", action="store_true", help="print config/paci_watchdog.yaml")
    what.add_argument("--markdown", action="store_true", help="print the README's parameter table")
    what.add_argument("--write", metavar="ROOT", nargs="?", const=".",
                      help="rewrite ROOT/config/paci_watchdog.yaml and the table in ROOT/README.md (ROOT: .)")
    args = parser.parse_args(argv)
    if args.yaml:
        sys.stdout.write(render_yaml())
    elif args.markdown:
        sys.stdout.write(render_markdown())
    else:
        for path in write_files(Path(args.write)):
            print(f"written {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
