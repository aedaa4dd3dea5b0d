"""The parameter schema is the one source: the YAML file, the README table and the node all match it."""

from __future__ import annotations

import dataclasses
import re
import time

import pytest
import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from paci_watchdog.core import settings as schema
from paci_watchdog.core.errors import InputError
from paci_watchdog.core.settings import PARAMETERS, SessionConfig, WatchdogSettings
from paci_watchdog.ros import node as wd
from paci_watchdog.ros import parameters as params
from paci_watchdog.session.session import WatchdogSession

from ..conftest import REPO
from ..ros_harness import DOMAIN_ID

YAML_PATH = REPO / "config" / "paci_watchdog.yaml"
FIX = "the file differs from the schema: run `python -m paci_watchdog.core.settings --write` and commit the result"

# The contract other code relies on: name -> (default, min, max); None where there is no range.
EXPECTED = {
    "robot_model": ("ur5", None, None), "urdf_path": ("", None, None), "method": ("conservative", None, None),
    "resolution": (15, 2, 10_000), "mesh": ((8, 8), 2, 1000), "grid": (0.02, 1e-4, 10.0),
    "time_step": (0.05, 1e-4, 10.0), "arm_width": (0.12, 0.0, 2.0), "safety_margin": (0.0, 0.0, 5.0),
    "joint_uncertainty": (0.0, 0.0, 1.0), "prismatic_uncertainty": (0.0, 0.0, 1.0),
    "interpolation_tolerance": (0.015, 1e-4, 1.0), "max_slab_duration": (0.02, 1e-4, 10.0),
    "max_slabs": (200_000, 1, 100_000_000), "uncertainty_growth_rate": (0.05, 0.0, 10.0),
    "prediction_timeout": (1.0, 1e-3, 3600.0), "max_prediction_lead": (2.0, 0.0, 86400.0),
    "require_predictions": (True, None, None), "planning_frame": ("", None, None),
    "use_marker_orientation": (False, None, None), "fixed_joint_names": (("__none__",), None, None),
    "fixed_joint_values": ((0.0,), None, None), "path_topics": (("__none__",), None, None),
    "path_sizes": ((0.0,), 0.0, 100.0), "min_speed_scale": (0.5, 0.01, 1.0), "timing_tolerance": (0.1, 0.0, 5.0),
    "tracking_tolerance": (0.1, 1e-4, 3.2), "joint_states_timeout": (0.5, 0.01, 60.0),
    "speed_change_time": (0.2, 0.0, 10.0),
    "require_joint_states": (False, None, None), "check_rate": (20.0, 0.1, 1000.0),
    "publish_markers": (True, None, None), "markers_period": (0.5, 0.0, 3600.0),
    "speed_scale_ladder": ((1.0, 0.75, 0.5, 0.25, 0.0), 0.0, 1.0), "speed_advice": (False, None, None),
}
REBUILDS_SWEEP = {"method", "resolution", "mesh", "grid", "time_step", "arm_width", "safety_margin",
                  "joint_uncertainty", "prismatic_uncertainty", "interpolation_tolerance", "max_slab_duration",
                  "max_slabs", "fixed_joint_names", "fixed_joint_values"}
READ_ONLY = {"robot_model", "urdf_path", "path_topics", "path_sizes"}
DECREASING = {"speed_scale_ladder"}  # lists whose values must decrease strictly (fastest first)


def _ros(value):
    return list(value) if isinstance(value, tuple | list) else value


# ------------------------------------------------------------------ the schema itself
def test_the_schema_declares_the_agreed_names_defaults_ranges_and_flags():
    assert set(PARAMETERS) == set(EXPECTED)
    for name, (default, lo, hi) in EXPECTED.items():
        spec = PARAMETERS[name]
        assert (spec.default, spec.min, spec.max) == (default, lo, hi), name
        assert spec.description, name
    assert {n for n, s in PARAMETERS.items() if s.rebuilds_sweep} == REBUILDS_SWEEP
    assert {n for n, s in PARAMETERS.items() if s.read_only} == READ_ONLY
    assert {n for n, s in PARAMETERS.items() if s.decreasing} == DECREASING
    # the Watchdog holds its settings: a settings change must always make a new one
    assert all(s.rebuilds_sweep for s in schema.specs(WatchdogSettings))
    assert SessionConfig.from_values({}) == SessionConfig()


def test_values_round_trip_by_name():
    config = SessionConfig.from_values({"mesh": [6, 7], "check_rate": 5.0, "fixed_joint_names": ["a", "b"],
                                        "fixed_joint_values": [0.1, 0.2], "require_predictions": False})
    assert config.settings.mesh == (6, 7) and config.check_rate == 5.0 and not config.require_predictions
    assert config.fixed_joints == {"a": 0.1, "b": 0.2}
    assert SessionConfig.from_values(config.values()) == config
    assert config.min_speed_scale == 0.5 and config.growth_rate == config.uncertainty_growth_rate == 0.05


@pytest.mark.parametrize("name", [n for n, s in PARAMETERS.items() if s.min is not None])
def test_validation_uses_the_declared_inclusive_range(name):
    spec = PARAMETERS[name]
    for bound in (spec.min, spec.max):
        config = SessionConfig.from_values({name: _value(spec, bound)})
        assert _ros(config.values()[name]) == _ros(_value(spec, bound))
    for outside in _outside(spec):
        with pytest.raises(InputError, match=name):
            SessionConfig.from_values({name: _value(spec, outside)})


@pytest.mark.parametrize("values,reason", [
    ({"method": "bogus"}, "method"), ({"mesh": [8]}, "mesh"), ({"resolution": 2.5}, "integer"),
    ({"grid": float("nan")}, "finite"), ({"publish_markers": 1}, "true or false"), ({"nope": 1}, "unknown"),
    ({"fixed_joint_names": ["a", "b"]}, "fixed_joint_values"),
    ({"speed_scale_ladder": [0.5, 1.0]}, "speed_scale_ladder must be strictly decreasing"),
    ({"speed_scale_ladder": [1.0, 0.5, 0.5]}, "speed_scale_ladder must be strictly decreasing"),
    ({"speed_scale_ladder": []}, "speed_scale_ladder needs at least one value"),
])
def test_bad_values_are_refused_with_a_reason(values, reason):
    with pytest.raises(InputError, match=reason):
        SessionConfig.from_values(values)


def test_only_rebuilds_sweep_parameters_rebuild_the_sweep(ur5):
    session = WatchdogSession(ur5, SessionConfig())
    for name, spec in PARAMETERS.items():
        if spec.read_only or spec.kind is str:
            continue
        watchdog = session.watchdog
        changed = SessionConfig.from_values({name: _changed(spec)})
        session.set_config(changed)
        assert (session.watchdog is not watchdog) == spec.rebuilds_sweep, name
        session.set_config(SessionConfig())


def _value(spec, scalar):
    """A value of the spec's type holding `scalar` (each value of a list; a strictly decreasing list: it alone)."""
    if not spec.is_list:
        return scalar
    return (scalar,) if spec.decreasing else tuple([scalar] * (spec.length or len(spec.default)))


def _outside(spec):
    if spec.kind is int:
        return spec.min - 1, spec.max + 1
    return spec.min - 0.01 * max(1.0, abs(spec.min)), spec.max + 0.01 * max(1.0, abs(spec.max))


def _changed(spec):
    if spec.kind is bool:
        return not spec.default
    if spec.name == "fixed_joint_values":
        return (0.5,)
    if spec.name == "fixed_joint_names":
        return ("shoulder_pan_joint",)
    return _value(spec, spec.max if spec.min is not None else spec.default[0] + 1)


# ------------------------------------------------------------------ the generated files
def test_yaml_file_is_generated_from_the_schema():
    text = YAML_PATH.read_text()
    values = yaml.safe_load(text)["/**/paci_watchdog"]["ros__parameters"]
    assert list(values) == list(PARAMETERS), FIX
    for name, spec in PARAMETERS.items():
        assert values[name] == _ros(spec.default), f"{name}: {FIX}"
        for item in values[name] if spec.is_list else [values[name]]:
            assert type(item) is spec.kind, f"{name}: {item!r} would be declared with the wrong ROS type; {FIX}"
    assert text == schema.render_yaml(), FIX


def test_readme_table_is_generated_from_the_schema():
    rows = schema.readme_table((REPO / "README.md").read_text())
    assert len(rows) == 2 + len(PARAMETERS), FIX
    for row, spec in zip(rows[2:], PARAMETERS.values(), strict=True):
        cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", row)[1:-1]]
        assert cells[:5] == [f"`{spec.name}`", f"`{schema.yaml_value(spec.default)}`", spec.unit, spec.range_text,
                             spec.on_change], f"{spec.name}: {FIX}"
    assert rows == schema.render_markdown().splitlines(), FIX


# ------------------------------------------------------------------ the node
class _Node:
    """The watchdog node in its own Context; spun only for bounded times."""

    def __init__(self, args: list[str] | None = None) -> None:
        self.context = rclpy.Context()
        rclpy.init(args=args, context=self.context, domain_id=DOMAIN_ID)
        self.node = wd.PaciWatchdogNode(context=self.context, command_line=args)  # as node.main() makes it
        self.executor = SingleThreadedExecutor(context=self.context)  # what node.main() spins
        self.executor.add_node(self.node)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope="module")
def live():
    live = _Node()
    live.spin(0.1)
    yield live
    live.close()


def test_every_parameter_is_declared_with_the_schema_descriptor(live):
    node = live.node
    for name, spec in PARAMETERS.items():
        assert _ros(node.get_parameter(name).value) == _ros(spec.default), name
        d = node.describe_parameter(name)
        assert (d.description, d.read_only) == (spec.text, spec.read_only), name
        ranges = [(r.from_value, r.to_value) for r in [*d.floating_point_range, *d.integer_range]]
        scalar_range = spec.min is not None and not spec.is_list
        assert ranges == ([(spec.min, spec.max)] if scalar_range else []), name
        if spec.is_list or spec.choices:
            assert d.additional_constraints == spec.range_text, name
    internal = [s.name for s in schema.specs(WatchdogSettings) if s.internal]
    assert internal and not any(node.has_parameter(n) for n in internal)


@pytest.mark.parametrize("name", [n for n, s in PARAMETERS.items() if s.min is not None and not s.read_only])
def test_out_of_range_changes_are_refused_with_a_reason(live, name):
    node, spec = live.node, PARAMETERS[name]
    for outside in _outside(spec):
        result = node.set_parameters([Parameter(name, value=_ros(_value(spec, outside)))])[0]
        assert not result.successful and result.reason, (name, outside)
        assert _ros(node.get_parameter(name).value) == _ros(spec.default)
    for bound in (spec.min, spec.max):  # inclusive, as the schema says
        assert node.set_parameters([Parameter(name, value=_ros(_value(spec, bound)))])[0].successful, (name, bound)
        assert _ros(node.config.values()[name]) == _ros(_value(spec, bound))
    assert node.set_parameters([Parameter(name, value=_ros(spec.default))])[0].successful
    live.spin(0.02)


@pytest.mark.parametrize("name,value,reason", [
    ("method", "bogus", "method"), ("mesh", [8], "mesh"), ("mesh", [1, 8], "mesh"),
    ("fixed_joint_names", ["a", "b"], "fixed_joint_values"), ("robot_model", "panda", "read-only"),
    ("speed_scale_ladder", [1.0, 0.25, 0.5], "strictly decreasing"),
])
def test_invalid_changes_are_refused_with_the_reason(live, name, value, reason):
    result = live.node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and reason in result.reason
    assert _ros(live.node.get_parameter(name).value) == _ros(PARAMETERS[name].default)


def test_ros_reads_the_yaml_file_with_the_declared_types(tmp_path):
    """Through rcl's own YAML parser: a value of the wrong type would make declaring it fail."""
    path = tmp_path / "params.yaml"
    path.write_text(YAML_PATH.read_text().replace("check_rate: 20.0", "check_rate: 7.0"))
    node = _Node(["--ros-args", "--params-file", str(path)])
    try:
        assert node.node.config.check_rate == 7.0  # the file was applied
        expected = dataclasses.replace(SessionConfig(), check_rate=7.0)
        assert node.node.config == expected
    finally:
        node.close()


# ------------------------------------------------ the node's parameters file, read for the replay as the node reads it
def test_the_shipped_parameters_file_reads_back_as_the_defaults():
    """config/paci_watchdog.yaml (what a cell passes with --params-file) gives every schema default."""
    assert SessionConfig.from_values(params.parameters_from_file(str(YAML_PATH))) == SessionConfig()


CELL_FILE = """\
/**:
  ros__parameters: {check_rate: 5.0, prediction_timeout: 2.0, publish_frequency: 3.0}
cell:
  paci_watchdog:
    ros__parameters:
      check_rate: 7.0
      use_sim_time: true
      qos_overrides: {/plan: {subscription: {depth: 3}}}
/other/paci_watchdog:
  ros__parameters: {check_rate: 9.0, safety_margin: 0.3}
/cell/other:
  ros__parameters: {check_rate: 11.0}
"""


@pytest.mark.parametrize("node_name,check_rate,prediction_timeout,safety_margin", [
    ("/paci_watchdog", 5.0, 2.0, 0.0), ("/cell/paci_watchdog", 7.0, 2.0, 0.0), ("/other/paci_watchdog", 9.0, 2.0, 0.3)])
def test_a_parameters_file_gives_each_node_name_its_own_entries(tmp_path, node_name, check_rate, prediction_timeout,
                                                                safety_margin):
    """As ROS applies a file to the node: the wildcard entry, then the node's own (the nested namespace form
    too); another namespace's entry and another node's are not its; names it does not declare are ignored."""
    path = tmp_path / "cell.yaml"
    path.write_text(CELL_FILE)
    values = params.parameters_from_file(str(path), node_name)
    assert (values["check_rate"], values["prediction_timeout"], values["safety_margin"]) == (
        check_rate, prediction_timeout, safety_margin)


@pytest.mark.parametrize("text,node_name,unapplied", [
    ("paci_watchdg:\n  ros__parameters: {safety_margin: 0.3}\n", "/paci_watchdog", "paci_watchdg"),
    ("/cel/paci_watchdog:\n  ros__parameters: {safety_margin: 0.3}\n", "/cell/paci_watchdog", "cel/paci_watchdog"),
    ("/**:\n  ros__parameters: {check_rate: 5.0}\ncell:\n  paci_watchdg:\n    ros__parameters: {safety_margin: 0.3}\n",
     "/cell/paci_watchdog", "cell/paci_watchdg"),
    ("/**/paci_watchdg:\n  ros__parameters: {safety_margin: 0.3}\n", "/paci_watchdog", None),  # a wildcard
    ("/**:\n  ros__parameters: {check_rate: 5.0}\npaci_watchdg:\n  ros__parameters: {check_rate: 7.0, "
     "safety_margin: 0.3}\n", "/paci_watchdog", "paci_watchdg"),  # review: check_rate came from /**, not the rest
    (CELL_FILE, "/paci_watchdog", None), (CELL_FILE, "/cell/paci_watchdog", None),
    (CELL_FILE, "/other/paci_watchdog", None)])  # one file for several cells: others' sections are theirs
def test_a_parameters_file_section_that_misses_the_node_is_named(tmp_path, text, node_name, unapplied):
    """ROS gives a section under a misspelt node name or namespace to no node, without a word: the node keeps
    its defaults. Such a section is named (rcl's matching decides what reached the node: its values here)."""
    path = tmp_path / "p.yaml"
    path.write_text(text)
    ignored: list[str] = []
    values = params.parameters_from_file(str(path), node_name, ignored)
    sections = [i for i in ignored if i.startswith("section")]
    if unapplied is None:
        assert sections == []
    else:
        assert values["safety_margin"] == PARAMETERS["safety_margin"].default  # ROS did not apply it
        assert sections == [f"section '{unapplied}' of {path} (safety_margin) is not for node '{node_name}'"]


@pytest.mark.parametrize("text,node_name", [
    ("controller_server:\n  ros__parameters: {use_sim_time: true}\n", "/paci_watchdog"),  # a shared (nav2) file
    ("paci_watchdog:\n  ros__parameters: {safety_margin: 0.3}\npaci_watchdog_viz:\n  ros__parameters: "
     "{use_sim_time: true}\n", "/paci_watchdog"),
    ("watchdog_left:\n  ros__parameters: {safety_margin: 0.3}\nwatchdog_right:\n  ros__parameters: "
     "{check_rate: 5.0}\n", "/watchdog_left")])  # two instances (__node:=) sharing one file
def test_another_nodes_section_is_not_named(tmp_path, text, node_name):
    """Review: a section for another node (another name, not a typo of this one) reaches that node, not no
    node: it is not reported as ignored."""
    path = tmp_path / "p.yaml"
    path.write_text(text)
    ignored: list[str] = []
    params.parameters_from_file(str(path), node_name, ignored)
    assert [i for i in ignored if i.startswith("section")] == []


def test_node_local_cli_args_still_reach_rclpy(tmp_path):
    """Review: PaciWatchdogNode(cli_args=...) is rclpy Node's keyword (node-local ROS arguments): it must still
    reach rclpy, and its parameters files are looked through too."""
    path = tmp_path / "p.yaml"
    path.write_text("paci_watchdg:\n  ros__parameters: {check_rate: 5.0}\n")
    context = rclpy.Context()
    rclpy.init(args=[], context=context, domain_id=DOMAIN_ID)
    try:
        node = wd.PaciWatchdogNode(context=context, cli_args=["--ros-args", "-p", "safety_margin:=0.3",
                                                              "--params-file", str(path)])
        try:
            assert node.get_parameter("safety_margin").value == 0.3
            assert "section 'paci_watchdg'" in (node.session.ignored_parameters or "")
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_the_node_names_a_parameters_file_section_that_missed_it(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("paci_watchdg:\n  ros__parameters: {safety_margin: 0.3, saftey_margin: 1.0}\n"
                    "paci_watchdog:\n  ros__parameters: {saftey_margin: 0.3}\n")
    node = _Node(["paci_watchdog", "--ros-args", "--params-file", str(path)])
    try:
        assert node.node.get_parameter("safety_margin").value == PARAMETERS["safety_margin"].default
        assert node.node.session.ignored_parameters == (
            f"saftey_margin (did you mean safety_margin?), section 'paci_watchdg' of {path} (safety_margin) is "
            "not for node '/paci_watchdog'")
    finally:
        node.close()


@pytest.mark.parametrize("text,value,repeats", [
    ("paci_watchdog:\n  ros__parameters:\n    safety_margin: 0.3\n    check_rate: 5.0\n    safety_margin: 0.1\n",
     0.1, ["'safety_margin' is set 2 times in section 'paci_watchdog' of {path} (lines 3 and 5): ROS uses the last"]),
    # a repeated section: rcl merges the two, and the parameter both set takes the later value
    ("/**:\n  ros__parameters: {safety_margin: 0.3, check_rate: 5.0}\n/**:\n  ros__parameters: {safety_margin: 0.2}\n",
     0.2, ["'safety_margin' is set 2 times in section '**' of {path} (lines 2 and 4): ROS uses the last"]),
    ("paci_watchdog:\n  ros__parameters:\n    safety_margin: 0.3\n    safety_margin: 0.2\n    safety_margin: 0.1\n",
     0.1, ["'safety_margin' is set 3 times in section 'paci_watchdog' of {path} (lines 3, 4 and 5): ROS uses the "
           "last"]),
    # set once per section (the wildcard's and the node's own): ROS's order of precedence, not a repeat
    ("/**:\n  ros__parameters: {safety_margin: 0.3}\npaci_watchdog:\n  ros__parameters: {safety_margin: 0.1}\n",
     0.1, []),
    ("paci_watchdog:\n  ros__parameters: {safety_margin: 0.1}\n", 0.1, []),
])
def test_a_parameter_a_file_sets_twice_is_named(tmp_path, text, value, repeats):
    """rcl keeps a repeated parameter's last value without a word (the value ROS really gave the node is the
    truth here); the earlier one, perhaps the one meant, is named as ignored."""
    path = tmp_path / "p.yaml"
    path.write_text(text)
    ignored: list[str] = []
    values = params.parameters_from_file(str(path), "/paci_watchdog", ignored)
    assert values["safety_margin"] == value
    assert [i for i in ignored if "is set" in i] == [r.format(path=path) for r in repeats]


@pytest.mark.parametrize("node_name,repeats", [
    ("/watchdog_right", ["'check_rate' is set 2 times in section '**' of {path} (lines 10 and 11): ROS uses the last"]),
    ("/watchdog_left", ["'safety_margin' is set 2 times in section 'watchdog_left' of {path} (lines 3 and 4): ROS "
                        "uses the last",
                        "'check_rate' is set 2 times in section '**' of {path} (lines 10 and 11): ROS uses the last"]),
    ("/cell2/watchdog_left", ["'check_rate' is set 2 times in section '**' of {path} (lines 10 and 11): ROS uses "
                              "the last"]),
])
def test_a_parameter_set_twice_for_another_node_is_not_named(tmp_path, node_name, repeats):
    """A file shared by two watchdogs (as unapplied_sections has it): the left one's repeated safety_margin is
    the left one's to report; the right one got neither value, and naming it in the right one's ignored
    parameters sent its operator after a parameter that is not theirs. A section that reaches both (/**) is
    named by both."""
    path = tmp_path / "p.yaml"
    path.write_text("watchdog_left:\n  ros__parameters:\n    safety_margin: 0.3\n    safety_margin: 0.1\n"
                    "watchdog_right:\n  ros__parameters:\n    safety_margin: 0.2\n"
                    "/**:\n  ros__parameters:\n    check_rate: 5.0\n    check_rate: 10.0\n")
    ignored: list[str] = []
    params.parameters_from_file(str(path), node_name, ignored)
    assert [i for i in ignored if "is set" in i] == [r.format(path=path) for r in repeats]


def test_the_node_names_a_parameter_its_file_sets_twice(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("paci_watchdog:\n  ros__parameters:\n    safety_margin: 0.3\n    safety_margin: 0.1\n")
    node = _Node(["paci_watchdog", "--ros-args", "--params-file", str(path)])
    try:
        assert node.node.get_parameter("safety_margin").value == 0.1
        assert node.node.session.ignored_parameters == (
            f"'safety_margin' is set 2 times in section 'paci_watchdog' of {path} (lines 3 and 4): ROS uses the last")
    finally:
        node.close()


@pytest.mark.parametrize("text,reason", [
    ("a: [1, 2\n", "refused by ROS"),
    ("paci_watchdog:\n  ros__parameters: {path_sizes: [1, 2.5, 1]}\n", "refused by ROS"),
    ("paci_watchdog:\n  ros__parameters: {safety_margin: 0}\n", "parameter 'safety_margin'"),
    ("paci_watchdog:\n  ros__parameters: {check_rate: 0.0}\n", "parameter 'check_rate'"),
    ("paci_watchdog:\n  ros__parameters: {path_sizes: []}\n", "write [__none__] for none"),
])
def test_a_parameters_file_the_node_cannot_start_with_is_refused_by_name(tmp_path, text, reason):
    path = tmp_path / "p.yaml"
    path.write_text(text)
    with pytest.raises(InputError, match=re.escape(reason)) as info:
        params.parameters_from_file(str(path))
    assert str(path) in str(info.value)
    with pytest.raises(InputError, match="not found"):
        params.parameters_from_file(str(tmp_path / "missing.yaml"))
