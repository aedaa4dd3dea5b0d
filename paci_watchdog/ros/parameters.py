"""The node's parameters: the schema declared on a node, and what a user's parameters files did not do.

ROS drops without a word a parameter the node does not declare ("saftey_margin"), a parameters-file section
under a misspelt node key ("paci_watchdg:", every value stays at its default) and the earlier value of a
parameter a section sets twice. This module names them; which section reaches which node is always rcl's
own answer (the overrides rcl gave a node), never matched again here.
"""

from __future__ import annotations

import difflib
import os
import re
import tempfile
from typing import Any, NamedTuple

import rclpy
import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from paci_watchdog.core import yaml_keys
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.settings import NODE_NAME, NONE, PARAMETERS, ParameterSpec, SessionConfig

__all__ = ["declare_schema_parameters", "ignored_parameters", "parameters_from_file", "params_files",
           "rcl_reason", "report", "ros_value", "undeclared_overrides", "validate_change"]


def rcl_reason(exc: Exception) -> str:
    """rcl's error without the source locations it appends (", at /project/src/parser.c:271")."""
    return re.sub(r",? at [^,]*\.c:\d+", "", str(exc)).strip()


def ros_value(value: object) -> object:
    """A schema value as rclpy declares it (lists, not tuples)."""
    return list(value) if isinstance(value, tuple) else value


def _descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """The ROS descriptor of a schema parameter: `ros2 param describe` shows its text, range and read-only."""
    descriptor = ParameterDescriptor(description=spec.text, read_only=spec.read_only)
    if spec.is_list or spec.choices:  # ROS ranges are for scalars: say it in words (validation enforces it)
        descriptor.additional_constraints = spec.range_text
    elif spec.min is not None and spec.max is not None and spec.kind is float:
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(spec.min), to_value=float(spec.max))]
    elif spec.min is not None and spec.max is not None and spec.kind is int:
        descriptor.integer_range = [IntegerRange(from_value=int(spec.min), to_value=int(spec.max), step=1)]
    return descriptor


def declare_schema_parameters(node: Node) -> dict[str, Any]:
    """Declare every schema parameter on a node (its default and descriptor); their values by name.

    A value from the command line or a parameters file that ROS refuses for the declared type or range,
    or leaves without a type (an empty list), is an InputError naming the parameter: the node cannot
    start with it, and says so in one line, not with rclpy's traceback."""
    for name, spec in PARAMETERS.items():
        try:
            node.declare_parameter(name, ros_value(spec.default), _descriptor(spec))
        except InvalidParameterTypeException as exc:
            integer_for_double = spec.kind is float and "of type 'INTEGER'" in str(exc)
            hint = " (a double needs its decimal point: 1.0, not 1)" if integer_for_double else ""
            raise InputError(f"parameter '{name}': {exc}{hint}") from None
        except InvalidParameterValueException as exc:
            raise InputError(f"parameter '{name}': {exc}") from None
    try:
        return {name: node.get_parameter(name).value for name in PARAMETERS}
    except ParameterUninitializedException as exc:
        raise InputError(f"{exc}: an empty list has no type in ROS, write [{NONE}] for none") from None


def validate_change(values: dict[str, Any], parameters: list[Parameter]) -> SetParametersResult:
    """Refuse a change of the node's current `values` (with the schema's reason) unless the whole resulting set
    is valid; use_sim_time is read at start-up only (a switch of clocks mid-plan would move every stamp's
    meaning)."""
    if any(p.name == "use_sim_time" for p in parameters):
        return SetParametersResult(successful=False, reason="use_sim_time is read at start-up only")
    values = {**values, **{p.name: p.value for p in parameters if p.name in PARAMETERS}}
    try:
        SessionConfig.from_values(values)
    except (InputError, ValueError, TypeError) as exc:
        return SetParametersResult(successful=False, reason=str(exc))
    return SetParametersResult(successful=True)


def overrides(node: Node) -> set[str]:
    """The names rcl gave the node (command line, parameters files, after its own section matching) and those
    passed as parameter_overrides. rclpy 7.1 (Jazzy) keeps them only in this attribute: no public getter."""
    return set(getattr(node, "_parameter_overrides", {}))


def undeclared_overrides(node: Node) -> list[str]:
    """Parameters given to the node that it does not declare, each with the declared name it most resembles:
    ROS ignores them silently, so "saftey_margin: 0.5" would leave the margin at its default without a word.
    QoS overrides count (a misspelled policy is ignored the same way)."""
    declared = set(node.list_parameters([], 0).names)
    ignored = []
    for name in sorted(overrides(node) - declared):
        close = difflib.get_close_matches(name, declared, n=1, cutoff=0.75)
        ignored.append(f"{name} (did you mean {close[0]}?)" if close else name)
    return ignored


def params_files(args: list[str]) -> list[str]:
    """The --params-file paths among the ROS arguments of a command line (after --ros-args, until --), in order:
    rclpy does not say which files rcl read."""
    files, ros = [], False
    for i, arg in enumerate(args):
        if arg == "--ros-args":
            ros = True
        elif arg == "--":
            ros = False
        elif ros and arg == "--params-file" and i + 1 < len(args):
            files.append(args[i + 1])
    return files


# ------------------------------------------------------------------ what a parameters file did not do
class Section(NamedTuple):
    """One node key of a parameters file (a repeated key merged, as rcl merges it): the key as shown (nested
    keys joined as rcl joins them: cell: {paci_watchdog: ...} is cell/paci_watchdog), the key paths as written,
    and each parameter it sets (a: {b: 1} is a.b) with the lines of its values, repeats included."""

    path: str
    shown: str
    keys: tuple[tuple[str, ...], ...]
    lines: dict[str, list[int]]


def file_sections(path: str) -> list[Section]:
    """The node sections of a parameters file; none when it cannot be read as YAML here (rcl read it: the node
    started, so there is nothing more to tell)."""
    try:
        with open(path, encoding="utf-8") as stream:
            _, keys = yaml_keys.load(stream.read())
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return []
    found: dict[str, tuple[list[tuple[str, ...]], dict[str, list[int]]]] = {}
    for key in keys:
        if not key.leaf or "ros__parameters" not in key.path or any(p.startswith("[") for p in key.path):
            continue
        at = key.path.index("ros__parameters")
        if at + 1 < len(key.path):
            node_key = key.path[:at]
            paths, lines = found.setdefault("/".join(p.strip("/") for p in node_key if p.strip("/")), ([], {}))
            if node_key not in paths:
                paths.append(node_key)
            lines.setdefault(".".join(key.path[at + 1:]), []).append(key.line)
    return [Section(path, shown, tuple(paths), lines) for shown, (paths, lines) in found.items()]


def _typo_distance(a: str, b: str) -> int:
    """Edits (insert, delete, substitute, swap two neighbours) from a to b: optimal string alignment."""
    prev2, prev = None, list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        row = [i]
        for j, cb in enumerate(b, 1):
            d = min(prev[j] + 1, row[j - 1] + 1, prev[j - 1] + (ca != cb))
            if prev2 is not None and i > 1 and j > 1 and ca == b[j - 2] and a[i - 2] == cb:
                d = min(d, prev2[j - 2] + 1)
            row.append(d)
        prev2, prev = prev, row
    return prev[-1]


def _misspelt(key_name: str, name: str) -> bool:
    """A node key that is a typo of the node's name (at most 2 edits, 1 for names up to 6 characters): not
    another node's name that merely resembles it (watchdog_left for watchdog_right, paci_watchdog_viz)."""
    return key_name != name and _typo_distance(key_name, name) <= (1 if len(name) <= 6 else 2)


def unapplied_sections(node: Node, sections: list[Section]) -> list[str]:
    """Sections meant for this node that rcl gave it nothing of: a misspelt node name ("paci_watchdg:"), or this
    node's name in another namespace when not one parameter reached the node (a misspelt namespace). Whether a
    section reached the node is rcl's answer: a section all of whose schema values the node got is not counted.
    Nor is a wildcard section (/**/x, *), another node's (another name: a file shared by several nodes), or
    another namespace's node of this name while this node has its own values (a file for several cells)."""
    declared, received = set(node.list_parameters([], 0).names), overrides(node)
    name, fqn = node.get_name(), node.get_fully_qualified_name()
    found = []
    for section in sections:
        lost = sorted(n for n in section.lines if n in declared and n not in received)
        key_name = section.shown.rpartition("/")[2]
        if "*" in section.shown or not lost or not (_misspelt(key_name, name) or (key_name == name and not received)):
            continue
        shown = ", ".join(lost[:3]) + (", ..." if len(lost) > 3 else "")
        found.append(f"section '{section.shown}' of {section.path} ({shown}) is not for node '{fqn}'")
    return found


def sections_reaching(node: Node, keys: list[tuple[str, ...]]) -> set[tuple[str, ...]]:
    """The node keys (paths as written in a file) that rcl gives to this node, asked of rcl itself: a file with
    one marker parameter under each key, read by a throwaway node of this node's name and namespace in its
    context (node-local arguments only, no rosout, no services), and the markers rcl gave that node."""
    tree: dict[str, Any] = {}
    for i, key in enumerate(keys):
        level = tree
        for token in key:
            level = level.setdefault(token, {})
        level.setdefault("ros__parameters", {})[f"paci_watchdog_section_{i}"] = True
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as stream:
        yaml.safe_dump(tree, stream)
    try:
        probe = Node(node.get_name(), namespace=node.get_namespace(), context=node.context, enable_rosout=False,
                     cli_args=["--ros-args", "--params-file", stream.name], use_global_arguments=False,
                     start_parameter_services=False)
        try:
            given = overrides(probe)
        finally:
            probe.destroy_node()
    finally:
        os.unlink(stream.name)
    return {key for i, key in enumerate(keys) if f"paci_watchdog_section_{i}" in given}


def repeated_parameters(node: Node, sections: list[Section]) -> list[str]:
    """Schema parameters a file sets more than once in one section that rcl gives to this node: rcl uses the
    last value without a word, so the earlier one, perhaps the one meant, is ignored. Another node's section (a
    file shared by several nodes) is that node's to report. rcl is asked only when a file repeats one."""
    repeats = [(s, name, at) for s in sections for name, at in s.lines.items() if name in PARAMETERS and len(at) > 1]
    if not repeats:
        return []
    reaching = sections_reaching(node, list(dict.fromkeys(k for s, _, _ in repeats for k in s.keys)))
    found = []
    for section, name, at in repeats:
        if reaching.intersection(section.keys):
            where = ", ".join(map(str, at[:-1])) + f" and {at[-1]}"
            found.append(f"'{name}' is set {len(at)} times in section '{section.shown}' of {section.path} "
                         f"(lines {where}): ROS uses the last")
    return found


class Ignored(NamedTuple):
    """What the node was given but does not use, each kind as its start-up log says it."""

    undeclared: list[str]
    unapplied: list[str]
    repeated: list[str]

    def items(self) -> list[str]:
        return [*self.undeclared, *self.unapplied, *self.repeated]


def ignored_parameters(node: Node, files: list[str]) -> Ignored:
    """Everything given to the node that it ignores: undeclared names, and its parameters files' sections that
    missed it and parameters set twice (each file read once for both)."""
    sections = [section for path in files for section in file_sections(path)]
    return Ignored(undeclared_overrides(node), unapplied_sections(node, sections), repeated_parameters(node, sections))


def report(node: Node, values: dict[str, Any], files: list[str]) -> str | None:
    """Log at start-up which parameters differ from their defaults, and WARN of each given one the node ignores
    (ignored_parameters); all of them in one line for /diagnostics ("ignored parameters"), None if none."""
    logger = node.get_logger()
    changed = [f"{name}={value}" for name, value in values.items() if value != ros_value(PARAMETERS[name].default)]
    logger.info("parameters not at their defaults: " + (", ".join(changed) or "none"))
    ignored = ignored_parameters(node, files)
    if ignored.undeclared:
        logger.warn(f"ignored parameters (this node does not declare them): {', '.join(ignored.undeclared)}")
    for section in ignored.unapplied:
        logger.warn(f"parameters file section ignored: {section} (ROS gives it to no node of that name; this node "
                    "keeps its defaults for those parameters)")
    for repeat in ignored.repeated:
        logger.warn(f"parameters file sets a parameter more than once: {repeat}")
    return ", ".join(ignored.items()) or None


def parameters_from_file(path: str, node_name: str = "/" + NODE_NAME, ignored: list[str] | None = None
                         ) -> dict[str, Any]:
    """The values the node starting with `--ros-args --params-file path` under the fully qualified name
    node_name gets: rcl's own parser and matching (namespaces, nested keys, /** and * wildcards, file order),
    the node's own declarations (types, ranges); names it does not declare are ignored, as the node ignores
    them (`ignored`, when given, gets them as the node logs them). For the bag replay: a context of its own,
    nothing subscribed or published, shut down at once."""
    if not os.path.isfile(path):
        raise InputError(f"parameters file {path}: not found")
    namespace, _, name = node_name.rpartition("/")
    context = rclpy.Context()
    try:
        rclpy.init(args=[NODE_NAME, "--ros-args", "--params-file", path], context=context)
    except Exception as exc:  # rcl's parser: malformed YAML, mixed-type lists, keys it cannot match
        raise InputError(f"parameters file {path} is refused by ROS: {rcl_reason(exc)}") from None
    try:
        node = Node(name, namespace=namespace or "/", context=context, enable_rosout=False,
                    start_parameter_services=False)
        try:
            values = declare_schema_parameters(node)
            if ignored is not None:
                found = ignored_parameters(node, [path])
                ignored.extend(name for name in found.items()
                               if not name.startswith("qos_overrides."))  # the replay subscribes to nothing
            return values
        finally:
            node.destroy_node()
    except InputError as exc:
        raise InputError(f"parameters file {path}: {exc}") from None
    except Exception as exc:  # an invalid node name or namespace
        raise InputError(f"parameters file {path} for node '{node_name}': {exc}") from None
    finally:
        rclpy.try_shutdown(context=context)
