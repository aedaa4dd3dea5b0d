"""Scenario files (format version 3, test/scenarios/README.md): robot, plan, obstacles, execution."""

from __future__ import annotations

import difflib
import os
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import yaml

from paci_watchdog.core import yaml_keys
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.model import MIMIC_TOLERANCE, RobotModel, load_robot
from paci_watchdog.core.obstacles import ObstaclePrediction, make_obstacle
from paci_watchdog.core.plan import Plan, make_plan
from paci_watchdog.core.timing import Execution


@dataclass
class Scenario:
    name: str
    robot: RobotModel
    plan: Plan
    obstacles: list[ObstaclePrediction]
    fixed_joints: dict[str, float] = field(default_factory=dict)
    source: dict = field(default_factory=dict, repr=False)
    execution: Execution | None = None


@lru_cache(maxsize=8)
def cached_robot(model: str | None, urdf: str | None, package_dirs: tuple[str, ...]) -> RobotModel:
    """Robots are loaded once per process: many scenarios share a model."""
    return load_robot(model, urdf, package_dirs)


# The keys format version 3 (test/scenarios/README.md) defines at each place of a scenario file, plus this
# project's robot.urdf and robot.package_dirs (README "Scenario files"); `name` is informational. A place is
# a path with list items as `[]`; a key whose place is listed here is checked there too. Any other key is
# refused, naming its path: a misspelt optional key (`velocites:`) would otherwise be read as absent, its
# default (a linear segment, depth min(width, height), growth 0, the UR5, no delay) silently judged instead.
# robot.fixed_joints is not listed: its keys are joint names, checked against the model.
_SIZE_KEYS = ("width", "height", "depth")
SCENARIO_KEYS: dict[str, tuple[str, ...]] = {
    "": ("name", "robot", "plan", "obstacles", "execution"),
    "robot": ("model", "fixed_joints", "initial_positions", "initial_velocities", "initial_accelerations", "urdf",
              "package_dirs"),
    "plan": ("joint_names", "points"),
    "plan.points[]": ("t", "positions", "velocities", "accelerations"),
    "obstacles[]": ("id", "size", "growth_rate", "roll", "samples"),
    "obstacles[].size": _SIZE_KEYS,
    "obstacles[].samples[]": ("t", "position", "size"),
    "obstacles[].samples[].size": _SIZE_KEYS,
    "execution": ("start_delay", "speed_scale"),
}


def check_keys(data: Any, place: str = "", path: str = "") -> None:
    """Refuse the first key of `data` (a scenario's mapping, or the part of it at `place`) that the format
    does not define where it stands: an InputError naming its path and the nearest known key. Values of
    the wrong type are left to the loader, which names them."""
    if not isinstance(data, dict):
        return
    allowed = SCENARIO_KEYS[place]
    for key, value in data.items():
        where = f"{path}.{key}" if path else str(key)
        if not isinstance(key, str) or key not in allowed:
            near = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f"did you mean '{near[0]}'?" if near else "known keys here: " + ", ".join(allowed)
            raise InputError(f"unknown key '{where}' ({hint})")
        child = f"{place}.{key}" if place else key
        if child in SCENARIO_KEYS:
            check_keys(value, child, where)
        elif f"{child}[]" in SCENARIO_KEYS and isinstance(value, list):
            for i, item in enumerate(value):
                check_keys(item, f"{child}[]", f"{where}[{i}]")


def _require(mapping: Any, key: str, where: str) -> Any:
    if not isinstance(mapping, dict):
        raise InputError(f"{where} must be a mapping, got {type(mapping).__name__}")
    if key not in mapping:
        raise InputError(f"missing field '{where}.{key}'")
    return mapping[key]


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"field '{where}' must be a number, got {_short(value)}")
    try:
        return float(value)
    except OverflowError:
        raise InputError(f"field '{where}' is too large a number") from None


def _short(value: Any, limit: int = 60) -> str:
    """repr of a value for a one-line message, shortened."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def _vector(value: Any, where: str, length: int | None = None) -> list[float]:
    if not isinstance(value, (list, tuple)):
        raise InputError(f"field '{where}' must be a list of numbers, got {_short(value)}")
    if length is not None and len(value) != length:
        raise InputError(f"field '{where}' must have {length} numbers, got {len(value)}")
    return [_number(v, f"{where}[{i}]") for i, v in enumerate(value)]


def parse_scenario(data: Any, name_hint: str = "scenario", base_dir: str = ".") -> Scenario:
    """Build a Scenario from parsed YAML; errors name the offending field."""
    if not isinstance(data, dict):
        raise InputError(f"scenario must be a mapping at the top level, got {type(data).__name__}")
    check_keys(data)
    name = str(data.get("name", name_hint))
    robot_spec = data.get("robot", {"model": "ur5"})
    if not isinstance(robot_spec, dict):
        raise InputError(f"field 'robot' must be a mapping, got {_short(robot_spec)}")
    urdf = robot_spec.get("urdf")
    if urdf is not None:
        if not isinstance(urdf, str):
            raise InputError("field 'robot.urdf' must be a path or an XML string")
        if not urdf.lstrip().startswith("<") and not os.path.isabs(urdf):
            urdf = os.path.join(base_dir, urdf)
    dirs = robot_spec.get("package_dirs", [])
    if not isinstance(dirs, list) or not all(isinstance(d, str) for d in dirs):
        raise InputError("field 'robot.package_dirs' must be a list of paths")
    dirs = tuple(d if os.path.isabs(d) else os.path.join(base_dir, d) for d in dirs)
    model_name = robot_spec.get("model", None if urdf else "ur5")
    if model_name is not None and not isinstance(model_name, str):
        raise InputError(f"field 'robot.model' must be a robot name, got {_short(model_name)}")
    robot = cached_robot(model_name, urdf, dirs)
    fixed_raw = robot_spec.get("fixed_joints") or {}
    if not isinstance(fixed_raw, dict):
        raise InputError("field 'robot.fixed_joints' must be a mapping of joint name to value")
    fixed = {str(k): _number(v, f"robot.fixed_joints.{k}") for k, v in fixed_raw.items()}

    plan_spec = _require(data, "plan", "scenario")
    joint_names = _require(plan_spec, "joint_names", "plan")
    if not isinstance(joint_names, list) or not all(isinstance(n, str) for n in joint_names):
        raise InputError("field 'plan.joint_names' must be a list of joint names")
    points = _require(plan_spec, "points", "plan")
    if not isinstance(points, list):
        raise InputError("field 'plan.points' must be a list")
    times: list[float] = []
    positions: list[list[float]] = []
    velocities: list[list[float] | None] = []
    accelerations: list[list[float] | None] = []
    for i, point in enumerate(points):
        where = f"plan.points[{i}]"
        times.append(_number(_require(point, "t", where), f"{where}.t"))
        positions.append(_vector(_require(point, "positions", where), f"{where}.positions"))
        for key, rows in (("velocities", velocities), ("accelerations", accelerations)):
            value = point.get(key)
            rows.append(None if value is None else _vector(value, f"{where}.{key}", len(joint_names)))
    # the start state the controller takes (version 3: moving, its velocities and accelerations where it has them)
    start = {}
    for key in ("initial_positions", "initial_velocities", "initial_accelerations"):
        value = robot_spec.get(key)
        start[key] = None if value is None else _vector(value, f"robot.{key}", len(joint_names))
    if start["initial_positions"] is None and any(start[k] is not None for k in start):
        raise InputError("field 'robot.initial_velocities' or 'robot.initial_accelerations' needs "
                         "'robot.initial_positions' (the start state's positions)")
    _refuse_ambiguous_followers(robot, joint_names, fixed)
    plan = make_plan(robot, joint_names, times, positions, fixed, velocities, accelerations,
                     start["initial_positions"], initial_velocities=start["initial_velocities"],
                     initial_accelerations=start["initial_accelerations"], wrap_continuous=True)

    # required (an empty list when there are none): a file cut before it must not read as "no obstacles"
    obstacles_spec = _require(data, "obstacles", "scenario")
    if not isinstance(obstacles_spec, list):
        raise InputError("field 'obstacles' must be a list (an empty one when there are none)")
    obstacles = []
    seen = set()
    for i, spec in enumerate(obstacles_spec):
        where = f"obstacles[{i}]"
        oid = str(_require(spec, "id", where))
        if oid in seen:
            raise InputError(f"duplicate obstacle id '{oid}' at {where}")
        seen.add(oid)
        width, height, depth = _size(_require(spec, "size", where), f"{where}.size")
        samples = _require(spec, "samples", where)
        if not isinstance(samples, list) or not samples:
            raise InputError(f"field '{where}.samples' must be a non-empty list")
        st = [_number(_require(s, "t", f"{where}.samples[{j}]"), f"{where}.samples[{j}].t")
              for j, s in enumerate(samples)]
        sp = [_vector(_require(s, "position", f"{where}.samples[{j}]"), f"{where}.samples[{j}].position", 3)
              for j, s in enumerate(samples)]
        extents = None
        if any(isinstance(s, dict) and s.get("size") is not None for s in samples):
            per_step = [_size(s["size"], f"{where}.samples[{j}].size", (width, height, depth))
                        if s.get("size") is not None else (width, height, depth) for j, s in enumerate(samples)]
            extents = [(d, w, h) for w, h, d in per_step]
        obstacles.append(make_obstacle(oid, width, height, depth, st, sp,
                                       _number(spec.get("growth_rate", 0.0), f"{where}.growth_rate"),
                                       _number(spec.get("roll", 0.0), f"{where}.roll"), extents))
    return Scenario(name, robot, plan, obstacles, fixed, data, _execution(data.get("execution")))


def _refuse_ambiguous_followers(robot: RobotModel, joint_names: list[str], fixed: dict[str, float]) -> None:
    """A mimic follower neither planned nor fixed: the scenario semantics hold it at its neutral value, the
    URDF (and the robot) move it with its leader. Where the two can differ the file says two things: refused,
    naming the joint, rather than judged as one of them (the labels would be scored against the other)."""
    for follower, mimic in robot.mimic.items():
        if follower in joint_names or follower in fixed:
            continue
        if mimic.leader in joint_names:
            moved = True  # the plan moves its leader
        else:
            moved = abs(mimic.multiplier * fixed.get(mimic.leader, 0.0) + mimic.offset) > MIMIC_TOLERANCE
        if moved:
            raise InputError(f"joint '{follower}' mimics '{mimic.leader}' in the URDF but is neither in the plan nor "
                             f"in robot.fixed_joints: the scenario semantics would hold it at 0, the robot moves it "
                             f"with '{mimic.leader}'; give its value in robot.fixed_joints (or the plan)")


def _size(size: Any, where: str, obstacle: tuple[float, float, float] | None = None) -> tuple[float, float, float]:
    """width, height, depth (full lengths, m). An obstacle's size needs width and height, its depth defaulting
    to the smaller of the two; a sample's size (obstacle: the obstacle's size) takes what it leaves out from
    the obstacle's, as a sample without a size takes all of it."""
    if not isinstance(size, dict):
        raise InputError(f"{where} must be a mapping, got {type(size).__name__}")
    if obstacle is None:
        width = _number(_require(size, "width", where), f"{where}.width")
        height = _number(_require(size, "height", where), f"{where}.height")
        return width, height, _number(size.get("depth", min(width, height)), f"{where}.depth")
    width, height, depth = (_number(size.get(key, own), f"{where}.{key}")
                            for key, own in zip(("width", "height", "depth"), obstacle, strict=True))
    return width, height, depth


MAX_START_DELAY = 3600.0  # s: an execution block's longest delay (a controller an hour late is not late)
MIN_SPEED_SCALE = 0.01  # the slowest execution block: min_speed_scale's lower bound


def _execution(spec: Any) -> Execution | None:
    if spec is None:
        return None
    if not isinstance(spec, dict):
        raise InputError("field 'execution' must be a mapping")
    delay = _number(spec.get("start_delay", 0.0), "execution.start_delay")
    scale = _number(spec.get("speed_scale", 1.0), "execution.speed_scale")
    if not (0.0 <= delay <= MAX_START_DELAY and MIN_SPEED_SCALE <= scale <= 1.0):  # NaN fails both
        raise InputError(f"execution needs start_delay in [0, {MAX_START_DELAY:g}] s and speed_scale in "
                         f"[{MIN_SPEED_SCALE:g}, 1], got {delay}, {scale}")
    return Execution(delay, scale)


def load_scenario(path: str) -> Scenario:
    """Read and parse one scenario file; every failure is an InputError naming the file, in one line."""
    try:
        with open(path, "rb") as handle:
            raw = handle.read()
    except OSError as exc:
        raise InputError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text file (not UTF-8 at byte {exc.start})") from None
    try:
        data, keys = yaml_keys.load(text)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise InputError(f"{path}: malformed YAML: {exc.problem or exc.context}{where}") from None
    except RecursionError:
        raise InputError(f"{path}: malformed YAML: nested too deeply") from None
    except Exception as exc:
        raise InputError(f"{path}: malformed YAML: {exc}") from None
    if data is None:
        raise InputError(f"{path}: empty scenario file")
    repeated = yaml_keys.first_repeated(keys)
    if repeated is not None:  # YAML would keep the last one without a word: which one was meant?
        earlier, again = repeated
        raise InputError(f"{path}: malformed YAML: key '{yaml_keys.dotted(again.path)}' appears twice "
                         f"({yaml_keys.lines(earlier, again)}); keys must be unique")
    hint = os.path.splitext(os.path.basename(path))[0]
    try:
        return parse_scenario(data, hint, os.path.dirname(os.path.abspath(path)))
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from exc
