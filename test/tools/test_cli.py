"""The CLI on bad files: exit 2 (bad input) with one stderr line naming the file; never a traceback,
never 0 ("no collision") or 1 ("collision") for a file it could not judge.

Runs `cli.main` in-process (fast enough for hypothesis) and once as a real process.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import io
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from paci_watchdog.check import kernels
from paci_watchdog.tools import bag, cli
from paci_watchdog.tools.scenario import load_scenario, parse_scenario

from ..conftest import SCENARIOS

SCENARIO = SCENARIOS / "s101_0002_ur5_time_shift.yaml"  # one obstacle, short plan
TWO_OBSTACLES = next(p for p in sorted(SCENARIOS.glob("*.yaml"))  # a712_0001_panda_advice: block style
                     if len(yaml.safe_load(p.read_text())["obstacles"]) > 1)
FUZZ = settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                      HealthCheck.too_slow])


def run(*argv: str) -> tuple[int, str, str]:
    """cli.main in-process: exit code (SystemExit included), stdout, stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = cli.main(list(argv))
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


def assert_bad_input(result: tuple[int, str, str], name: str) -> None:
    code, _, err = result
    assert code == cli.EXIT_BAD_INPUT, result
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("paci-watchdog: error: "), err
    assert name in lines[0] and "Traceback" not in err, err


@FUZZ
@given(content=st.binary(max_size=3000))
def test_random_bytes_are_bad_input(tmp_path, content):
    path = tmp_path / "random.yaml"
    path.write_bytes(content)
    assert_bad_input(run("check", str(path)), str(path))


# block style (one number a line, as the version-3 files are written): a sample's position up to its last number
_BLOCK_SAMPLE_END = re.compile(r"\n *position:\n(?: *- \S+\n){2} *- -?\d[\d.]*(?:[eE][-+]\d+)?\s*$")


def _complete_prefix(text: str, cut: int) -> bool:
    """A cut right after a whole sample inside the obstacles leaves a valid, shorter prediction: a file
    cut there is a well-formed scenario, which no reader can tell from one written that way. In block style
    so does a cut inside a sample's last number: what is left of it is a number."""
    head = text[:cut]
    return cut > text.index("\nobstacles:") and (head.rstrip().endswith("]") or bool(_BLOCK_SAMPLE_END.search(head)))


@FUZZ
@given(data=st.data())
def test_truncated_scenarios_are_bad_input(tmp_path, data):
    source = data.draw(st.sampled_from([SCENARIO, TWO_OBSTACLES]))
    text = source.read_text()
    cut = data.draw(st.integers(0, len(text) - 1))
    assume(not _complete_prefix(text, cut))
    path = tmp_path / "cut.yaml"
    path.write_text(text[:cut])
    assert_bad_input(run("check", str(path)), str(path))


@pytest.mark.parametrize("source", [SCENARIO, TWO_OBSTACLES], ids=["flow", "block"])
def test_cuts_the_fuzz_skips_are_complete_scenarios(source):
    text = source.read_text()
    cuts = [k for k in range(0, len(text), 7) if _complete_prefix(text, k)]
    assert cuts
    for k in cuts[:: max(1, len(cuts) // 5)]:
        parse_scenario(yaml.safe_load(text[:k]))  # valid: fewer samples (or a shorter last number)


@pytest.mark.parametrize("content,reason", [
    (b"\x89PNG\r\n\x1a\n\x00\x00", "not a text file"),
    (b"", "empty scenario file"),
    (b"a: [1, 2\n", "malformed YAML"),
    (b"when: 2001-13-45\n", "malformed YAML"),
    (b"[" * 5000, "malformed YAML"),
    (b"- 1\n- 2\n", "must be a mapping"),
    (b"robot: {model: ur5}\nplan: {joint_names: [shoulder_pan_joint], points: [{t: 0, positions: [0]}, "
     b"{t: 1, positions: [1]}]}\n", "missing field 'scenario.obstacles'"),
    (b"plan: {joint_names: [a], points: [{t: 1" + b"0" * 400 + b", positions: [0]}]}\nobstacles: []\n",
     "too large"),
    # the semantics hold a joint neither planned nor fixed at 0, the URDF moves this one with finger 1
    (b"robot: {model: panda, fixed_joints: {panda_finger_joint1: 0.04}}\nplan: {joint_names: [panda_joint1], "
     b"points: [{t: 0, positions: [0]}, {t: 1, positions: [1]}]}\nobstacles: []\n",
     "'panda_finger_joint2' mimics 'panda_finger_joint1'"),
    (b"plan: {joint_names: [shoulder_pan_joint], points: [{t: 0, positions: [0]}, {t: 1, positions: [1]}]}\n"
     b"obstacles: []\nexecution: {start_delay: .nan}\n", "execution needs start_delay in [0, 3600]"),
    (b"plan: {joint_names: [shoulder_pan_joint], points: [{t: 0, positions: [0]}, {t: 1, positions: [1]}]}\n"
     b"obstacles: []\nexecution: {speed_scale: 1.0e-300}\n", "speed_scale in [0.01, 1]"),
])
def test_malformed_scenarios_give_a_reason(tmp_path, content, reason):
    path = tmp_path / "bad.yaml"
    path.write_bytes(content)
    result = run("check", str(path))
    assert_bad_input(result, str(path))
    assert reason in result[2]


def test_a_directory_or_missing_file_is_bad_input(tmp_path):
    assert_bad_input(run("check", str(tmp_path)), str(tmp_path))
    assert_bad_input(run("check", str(tmp_path / "nope.yaml")), "nope.yaml")


def test_one_bad_file_among_good_ones_still_exits_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"\xff\xfe")
    code, out, err = run("check", str(SCENARIO), str(bad))
    assert code == 2 and "s101_0002_ur5_time_shift" in out and len(err.splitlines()) == 1


@pytest.mark.parametrize("module", ["paci_watchdog.tools.cli", "paci_watchdog"])
def test_binary_file_through_the_real_process(tmp_path, module):
    path = tmp_path / "image.bin"
    path.write_bytes(bytes(range(256)) * 4)
    proc = subprocess.run([sys.executable, "-m", module, "check", str(path)], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2, proc
    assert proc.stderr.count("\n") == 1 and str(path) in proc.stderr and "Traceback" not in proc.stderr


# ----------------------------------------------------------------------- bags
@pytest.fixture(scope="module")
def good_bags(tmp_path_factory):
    scenario = load_scenario(str(SCENARIO))
    root = tmp_path_factory.mktemp("bags")
    out = {}
    for storage in ("mcap", "sqlite3"):
        out[storage] = root / storage
        bag.scenario_to_bag(scenario, str(out[storage]), storage)
    return out


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_broken_bags_are_bad_input(tmp_path_factory, good_bags, data):
    storage = data.draw(st.sampled_from(sorted(good_bags)))
    target = tmp_path_factory.mktemp("broken") / "bag"
    shutil.copytree(good_bags[storage], target)
    payload = next(p for p in target.iterdir() if p.suffix in (".mcap", ".db3"))
    how = data.draw(st.sampled_from(["truncate", "garbage data", "garbage metadata", "file"]))
    if how == "truncate":
        raw = payload.read_bytes()
        payload.write_bytes(raw[:data.draw(st.integers(0, len(raw) - 1))])
    elif how == "garbage data":
        payload.write_bytes(data.draw(st.binary(max_size=4000)))
    elif how == "garbage metadata":
        (target / "metadata.yaml").write_bytes(data.draw(st.binary(max_size=2000)))
    else:
        shutil.rmtree(target)
        target.write_bytes(data.draw(st.binary(max_size=2000)))
    assert_bad_input(run("replay", str(target)), str(target))


def test_a_sqlite_bag_cut_short_is_bad_input_though_sqlite_reads_it(tmp_path, good_bags):
    """A few bytes cut off an SQLite bag's end: sqlite reads every message still, the header says it is short."""
    target = tmp_path / "bag"
    shutil.copytree(good_bags["sqlite3"], target)
    payload = next(target.glob("*.db3"))
    payload.write_bytes(payload.read_bytes()[:-63])
    code, _, err = run("replay", str(target))
    assert code == cli.EXIT_BAD_INPUT and "truncated" in err and "bytes of the" in err


def test_a_bag_with_fewer_messages_than_its_metadata_lists_is_bad_input(tmp_path, good_bags):
    for storage in ("mcap", "sqlite3"):
        target = tmp_path / storage
        shutil.copytree(good_bags[storage], target)
        metadata = target / "metadata.yaml"
        text = metadata.read_text()
        assert "message_count: 62" in text  # the obstacle snapshots
        metadata.write_text(text.replace("message_count: 62", "message_count: 63"))
        code, _, err = run("replay", str(target))
        assert code == cli.EXIT_BAD_INPUT and "fewer messages than its metadata lists (/obstacles 62 of 63)" in err


def test_a_bag_with_undecodable_obstacle_messages_is_bad_input(tmp_path):
    from rosbags.rosbag2 import Writer

    from paci_watchdog.ros.build import plan_to_msg
    from paci_watchdog.ros.cdr import jazzy_typestore

    scenario = load_scenario(str(SCENARIO))
    path = tmp_path / "corrupt"
    store = jazzy_typestore()
    start = bag.BAG_EPOCH_NS + 10**9
    with Writer(path, version=9) as writer:
        plan = writer.add_connection("/plan", bag.PLAN_TYPE, typestore=store)
        writer.write(plan, bag.BAG_EPOCH_NS, bag._serialize(plan_to_msg(scenario.plan, start)))
        obstacles = writer.add_connection("/obstacles", bag.OBSTACLES_TYPE, typestore=store)
        writer.write(obstacles, bag.BAG_EPOCH_NS + 10**7, b"\x00\x01\x00\x00\x05\x00\x00\x00garbage")
    code, out, err = run("replay", str(path))
    assert_bad_input((code, out, err), str(path))
    assert "cannot be decoded" in err and "ERROR" in out  # the timeline shows it failed safe on it
    assert Path(path).exists()
    written = tmp_path / "written"  # read through: the output bag is whole, the fail-safe verdict in it
    code, out, err = run("replay", str(path), "--out", str(written))
    assert_bad_input((code, out, err), str(path))
    assert "removed" not in err and (written / "metadata.yaml").exists()


def test_a_bag_with_an_undecodable_plan_fails_safe_as_the_node_does_and_is_read_through(tmp_path):
    """The node takes a plan whose bytes it cannot decode as a plan that cannot be judged: every segment flagged
    until the next plan. The replay does the same and goes on (it used to stop there), then says the bag is bad."""
    from rosbags.rosbag2 import Writer

    from paci_watchdog.ros.build import obstacles_to_markers, plan_to_msg
    from paci_watchdog.ros.cdr import jazzy_typestore

    scenario = load_scenario(str(SCENARIO))
    path = tmp_path / "corrupt_plan"
    store = jazzy_typestore()
    start = bag.BAG_EPOCH_NS + 10**9
    good = bag._serialize(plan_to_msg(scenario.plan, start))
    snapshot = bag._serialize(obstacles_to_markers(scenario.obstacles, start))
    with Writer(path, version=9) as writer:
        plan = writer.add_connection("/plan", bag.PLAN_TYPE, typestore=store)
        obstacles = writer.add_connection("/obstacles", bag.OBSTACLES_TYPE, typestore=store)
        writer.write(plan, bag.BAG_EPOCH_NS, good)
        writer.write(obstacles, bag.BAG_EPOCH_NS + 10**7, snapshot)
        writer.write(plan, bag.BAG_EPOCH_NS + 2 * 10**7, good[:40])  # cut short: cannot be decoded
        writer.write(obstacles, bag.BAG_EPOCH_NS + 3 * 10**7, snapshot)
        writer.write(plan, bag.BAG_EPOCH_NS + 4 * 10**7, good)
        writer.write(obstacles, bag.BAG_EPOCH_NS + 5 * 10**7, snapshot)
    written = tmp_path / "written"
    code, out, err = run("replay", str(path), "--json", "--out", str(written))
    assert_bad_input((code, out, err), str(path))
    assert "1 plan or obstacle message(s) cannot be decoded" in err and "on /plan at" in err
    assert "removed" not in err and (written / "metadata.yaml").exists()  # read through: kept
    timeline = [json.loads(line) for line in out.splitlines()]
    count = len(scenario.plan.times) - 1
    by_stamp = {v["stamp_ns"]: v for v in timeline if v["trigger"] == "obstacles"}
    after_bad = by_stamp[bag.BAG_EPOCH_NS + 3 * 10**7]
    assert after_bad["status"] == "ERROR" and set(range(count)) <= set(after_bad["at_risk_segments"])  # all
    assert "invalid plan" in after_bad["message"]
    judged_again = by_stamp[bag.BAG_EPOCH_NS + 5 * 10**7]  # the next good plan is judged again
    assert judged_again["status"] != "ERROR"
    assert judged_again["at_risk_segments"] == by_stamp[bag.BAG_EPOCH_NS + 10**7]["at_risk_segments"]


def test_a_replay_that_stops_part_way_removes_its_output_bag(tmp_path, good_bags):
    """--out of a bag that cannot be read to its end would end where the replay stopped and pass for a whole
    one: it is removed, and the error says so. A bag read through whose bad messages failed safe is kept."""
    for storage in ("mcap", "sqlite3"):
        target = tmp_path / storage
        shutil.copytree(good_bags[storage], target)
        metadata = target / "metadata.yaml"
        metadata.write_text(metadata.read_text().replace("message_count: 62", "message_count: 63"))
        out = tmp_path / f"out-{storage}"
        result = run("replay", str(target), "--out", str(out))
        assert_bad_input(result, str(target))
        assert f"({out} removed: the replay stopped part way)" in result[2] and not out.exists()
    target = tmp_path / "short"
    shutil.copytree(good_bags["sqlite3"], target)
    payload = next(target.glob("*.db3"))
    payload.write_bytes(payload.read_bytes()[:-63])
    out = tmp_path / "out-short"
    result = run("replay", str(target), "--out", str(out))
    assert_bad_input(result, str(target))
    assert "truncated" in result[2] and "removed" not in result[2] and not out.exists()  # refused before writing


def test_a_folder_without_metadata_yaml_is_named_as_such(tmp_path, good_bags):
    """Not rosbags' "Expected metadata file ... does not exist", which names the folder as if it were the file."""
    target = tmp_path / "nometa"
    shutil.copytree(good_bags["mcap"], target)
    (target / "metadata.yaml").unlink()
    result = run("replay", str(target))
    assert_bad_input(result, str(target))
    assert "no metadata.yaml" in result[2] and "Expected metadata file" not in result[2]


# ------------------------------------------------------------------ outputs
def _unwritable(tmp_path: Path, name: str) -> Path:
    """A path no one can write, root included: under a regular file."""
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    return blocker / name


def _assert_cannot_write(result: tuple[int, str, str], path: Path, reason: str) -> None:
    """Exit 2 and one line naming the output and the OS's reason; the input's name is not blamed."""
    code, _, err = result
    assert code == cli.EXIT_BAD_INPUT, result
    assert err.count("\n") == 1 and f"paci-watchdog: error: cannot write {path}: {reason}" in err, err


def test_a_picture_that_cannot_be_written_is_bad_input_naming_it(tmp_path, good_bags):
    picture = _unwritable(tmp_path, "x.png")
    _assert_cannot_write(run("plot", str(SCENARIO), "-o", str(picture)), picture, "Not a directory")
    _assert_cannot_write(run("check", str(SCENARIO), "--plot", str(picture)), picture, "Not a directory")
    _assert_cannot_write(run("check", str(SCENARIO), "--plot", str(picture), "--json"), picture, "Not a directory")
    code, out, err = run("replay", str(good_bags["mcap"]), "--plot", str(picture))
    assert "WARN" in out  # the timeline, then the one line: exit 2, not 1 ("collision")
    _assert_cannot_write((code, "", err), picture, "Not a directory")
    for bad in ("fig.xyz", "figs/fig.xyz"):  # refused before anything is judged: no table, no timeline
        for argv in (("plot", str(SCENARIO), "-o"), ("check", str(SCENARIO), "--plot"),
                     ("replay", str(good_bags["mcap"]), "--plot")):
            code, out, err = run(*argv, str(tmp_path / bad))
            _assert_cannot_write((code, "", err), tmp_path / bad, "no picture format 'xyz'")
            assert out == ""


def test_a_picture_is_written_exactly_at_the_path_given(tmp_path):
    """One file: the path as given, whatever its suffix says (matplotlib alone would append .png to `fig`)."""
    for name, magic in (("fig", b"\x89PNG"), ("fig.png", b"\x89PNG"), ("fig.svg", b"<?xml"), ("sub/fig.pdf", b"%PDF")):
        picture = tmp_path / name
        code, out, _ = run("check", str(SCENARIO), "--plot", str(picture))
        assert code == cli.EXIT_COLLISION and f"picture: {picture}" in out
        assert picture.read_bytes().startswith(magic)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig", "fig.png", "fig.svg", "sub"]


def test_a_picture_shades_the_approach_over_the_approach_only(tmp_path, monkeypatch):
    """Segment -1 (the approach from the measured state to point 0) was shaded from the plan's last point to its
    first (times[-1] to times[0]: the whole plan); its band is from the plan's start to point 0."""
    import matplotlib.axes

    from paci_watchdog.check.watchdog import Watchdog, WatchdogSettings
    from paci_watchdog.tools.plot import plot_judgement

    scenario = load_scenario(str(SCENARIOS / "s104_0006_ur5_approach.yaml"))
    dog = Watchdog(scenario.robot, WatchdogSettings())
    dog.set_plan(scenario.plan)
    assert dog.check(scenario.obstacles).at_risk_segments == [-1]  # its labelled collision is on the approach
    bands: list[tuple[float, float]] = []
    shade = matplotlib.axes.Axes.axvspan
    monkeypatch.setattr(matplotlib.axes.Axes, "axvspan",
                        lambda self, lo, hi, **kw: bands.append((lo, hi)) or shade(self, lo, hi, **kw))
    plot_judgement(scenario.robot, scenario.plan, scenario.obstacles, WatchdogSettings(), str(tmp_path / "a.png"))
    assert bands == [(0.0, float(scenario.plan.times[0]))]


def test_check_json_writes_its_pictures_too(tmp_path):
    """--json used to skip the picture silently; stdout stays one JSON line per scenario."""
    picture = tmp_path / "fig.png"
    code, out, err = run("check", str(SCENARIO), "--json", "--plot", str(picture))
    assert code == cli.EXIT_COLLISION
    assert [json.loads(line)["scenario"] for line in out.splitlines()] == [SCENARIO.stem]
    assert picture.stat().st_size > 10_000 and err == f"picture: {picture}\n"


def test_check_plot_with_several_files_names_a_directory(tmp_path):
    files = [str(SCENARIO), str(TWO_OBSTACLES)]
    folder = tmp_path / "figs"
    code, out, _ = run("check", *files, "--plot", str(folder))
    assert code == cli.EXIT_COLLISION
    want = sorted(f"{Path(f).stem}.png" for f in files)
    assert sorted(p.name for p in folder.iterdir()) == want
    assert all(f"picture: {folder / name}" in out for name in want)
    one = tmp_path / "one"
    one.mkdir()
    run("check", str(SCENARIO), "--plot", str(one))  # one file into an existing directory: DIR/<file name>.png
    assert [p.name for p in one.iterdir()] == [f"{SCENARIO.stem}.png"]
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    for target in (tmp_path / "x.png", blocker):  # a picture's name or a file: refused before judging, not replaced
        code, out, err = run("check", *files, "--plot", str(target))
        assert_bad_input((code, out, err), f"--plot {target}: with several scenario files --plot names a directory")
        assert out == "" and not (tmp_path / "x.png").exists()
    twin = tmp_path / "twin" / SCENARIO.name
    twin.parent.mkdir()
    shutil.copy(SCENARIO, twin)
    assert_bad_input(run("check", str(SCENARIO), str(twin), "--plot", str(folder)),
                     f"several scenario files are named {SCENARIO.stem}")


def test_a_bag_that_cannot_be_written_names_itself_not_the_input(tmp_path, good_bags):
    out = _unwritable(tmp_path, "xbag")
    _assert_cannot_write(run("scenario-to-bag", str(SCENARIO), str(out)), out, "Not a directory")
    _assert_cannot_write(run("replay", str(good_bags["mcap"]), "--out", str(out)), out, "Not a directory")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_the_disk_refuses_midway_names_itself_and_is_not_left_half_written(tmp_path, good_bags, monkeypatch,
                                                                                 storage):
    from rosbags.rosbag2 import Writer

    def full(self, *args):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(Writer, "write", full)
    out = tmp_path / "full"
    _assert_cannot_write(run("scenario-to-bag", str(SCENARIO), str(out), "--storage", storage), out,
                         "No space left on device")
    assert not out.exists()
    code, _, err = run("replay", str(good_bags[storage]), "--out", str(out), "--storage", storage)
    _assert_cannot_write((code, "", err), out, "No space left on device")


# ------------------------------------------------------------------ topics
@pytest.mark.parametrize("topic,reason", [("bad topic!", "must not contain characters"), ("/a//b", "repeated '/'"),
                                          ("/a/", "must not end with a forward slash"), ("", "must not be empty")])
def test_topic_options_that_are_no_ros_topic_name_are_refused(tmp_path, good_bags, topic, reason):
    out = tmp_path / "never"
    result = run("scenario-to-bag", str(SCENARIO), str(out), "--joint-states-topic", topic)
    assert_bad_input(result, f"--joint-states-topic {topic!r} is not a ROS topic name")
    assert reason in result[2] and not out.exists()
    for option in ("--joint-states-topic", "--plan-topic"):
        result = run("replay", str(good_bags["mcap"]), option, topic)
        assert_bad_input(result, f"{option} {topic!r} is not a ROS topic name")
        assert result[1] == ""


def _timings(out: str) -> set:
    return {json.loads(line)["timing"].get("timing") for line in out.splitlines()
            if json.loads(line)["plan_index"] == 0}


MEASURED, NOMINAL = "measured (joint_states)", "nominal (no joint_states)"


def test_scenario_to_bag_resolves_a_relative_topic_as_replay_does(tmp_path):
    """`robot/joint_states` is written as /robot/joint_states: what `replay --joint-states-topic robot/joint_states`
    reads (the default --node-name's namespace, /), so the round trip is timed by the joint states."""
    path = tmp_path / "b"
    assert run("scenario-to-bag", str(SCENARIO), str(path), "--joint-states-topic", "robot/joint_states")[0] == 0
    from rosbags.rosbag2 import Reader

    with Reader(path) as reader:
        assert bag.JOINT_STATES_TYPE in {c.msgtype for c in reader.connections if c.topic == "/robot/joint_states"}
    code, out, err = run("replay", str(path), "--json", "--joint-states-topic", "robot/joint_states")
    assert code == cli.EXIT_COLLISION and _timings(out) == {MEASURED} and err == ""


def test_replay_warns_once_of_joint_states_it_does_not_read(tmp_path):
    path = tmp_path / "b"
    run("scenario-to-bag", str(SCENARIO), str(path), "--joint-states-topic", "/robot/joint_states")
    for argv in ((), ("--json",)):
        code, out, err = run("replay", str(path), *argv)
        assert code == cli.EXIT_COLLISION
        assert err.splitlines() == [f"paci-watchdog: warning: bag {path} has sensor_msgs/msg/JointState on "
                                    "/robot/joint_states, which this replay does not read (it reads /joint_states); "
                                    "to time the plan by them, give --joint-states-topic /robot/joint_states"]
    assert _timings(out) == {NOMINAL}
    code, out, err = run("replay", str(path), "--json", "--joint-states-topic", "/robot/joint_states")
    assert _timings(out) == {MEASURED} and err == ""


def test_a_relative_topic_in_a_bag_is_read_as_ros2_bag_play_publishes_it(tmp_path):
    """A hand-written bag's `joint_states` (no leading slash) is played on /joint_states, so the node hears it there:
    the replay reads it, timed by the joint states, and warns of nothing."""
    from rosbags.rosbag2 import Reader, Writer

    source, relative = tmp_path / "source", tmp_path / "relative"
    run("scenario-to-bag", str(SCENARIO), str(source))
    with Reader(source) as reader, Writer(relative, version=9) as writer:
        conns = {c.id: writer.add_connection(c.topic.lstrip("/"), c.msgtype, typestore=bag.jazzy_typestore())
                 for c in reader.connections}
        for conn, stamp, data in reader.messages():
            writer.write(conns[conn.id], stamp, data)
    code, out, err = run("replay", str(relative), "--json")
    assert code == cli.EXIT_COLLISION and _timings(out) == {MEASURED} and err == ""


# ------------------------------------------------------------------ timing, entry points, help, README
def test_the_first_check_of_a_run_does_not_count_the_kernels_load(tmp_path):
    """A fresh process: the compiled check is loaded before anything is timed, so the same scenario checked
    twice reports about the same check time (the load, hundreds of ms, used to land on the first)."""
    proc = subprocess.run([sys.executable, "-m", "paci_watchdog", "check", str(SCENARIO), str(SCENARIO), "--json"],
                          capture_output=True, text=True, timeout=300)
    first, second = (json.loads(line)["timing_ms"]["check"] for line in proc.stdout.splitlines())
    assert first < max(50.0, 10 * second), (first, second)


def _options(parser) -> dict[str, argparse.Action]:
    """Every option and positional of every command: 'command --option' -> its argparse action."""
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
    return {f"{name} {action.option_strings[-1] if action.option_strings else action.dest}": action
            for name, sub in commands.items() for action in sub._actions if action.dest != "help"}


def test_every_option_says_what_it_does_and_its_default():
    options = _options(cli.build_parser())
    assert "scenario-to-bag --storage" in options and "demo --out" in options
    silent = [name for name, action in options.items() if not action.help]
    assert not silent, silent
    unstated = [name for name, action in options.items() if action.option_strings and action.default not in
                (None, False, argparse.SUPPRESS) and not action.required and "(default: " not in action.help]
    assert not unstated, unstated


def _command_line_section() -> str:
    text = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    return text[text.index("## Command line"):text.index("\n## ", text.index("## Command line") + 3)]


def test_the_readme_synopsis_names_every_option_of_check_scenario_to_bag_and_demo():
    """(replay's synopsis names its node parameters as a class: `--<any node parameter>`.)"""
    section = _command_line_section()
    synopsis = section[section.index("paci-watchdog check"):section.index("```", section.index("paci-watchdog check"))]
    options = [name.split(" ") for name in _options(cli.build_parser())]
    missing = [option for command, option in options if command in ("check", "scenario-to-bag", "demo")
               and option.startswith("--") and f"[{option}" not in synopsis]
    assert not missing, missing


def _rounded(value):
    """Floats to 9 places, in any JSON value: the compiled and the numpy check agree to rounding."""
    if isinstance(value, float):
        return round(value, 9)
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return {k: _rounded(v) for k, v in value.items()} if isinstance(value, dict) else value


def test_the_readme_check_json_example_is_real_output():
    """Everything but the timings (this machine's) as `check --json` prints it for that scenario."""
    section = _command_line_section()
    block = section[section.index("```json") + len("```json"):]
    shown = json.loads(block[:block.index("```")])
    result = run("check", str(SCENARIOS / f"{shown['scenario']}.yaml"), "--json")
    assert result[0] == (cli.EXIT_COLLISION if shown["collision"] else cli.EXIT_CLEAR), result
    real = json.loads(result[1])
    assert set(shown.pop("timing_ms")) == set(real.pop("timing_ms"))
    if not kernels.ready(wait=False):  # numpy judges a run in contact in full; the compiled early check to its
        for run_at in real["speed_scales"]:  # first contact, its min_separation null (docs/advice.md)
            run_at["min_separation"] = None if run_at["clear"] is False else run_at["min_separation"]
    assert _rounded(shown) == _rounded(real)


def test_segment_ranges_read_unambiguously():
    """[-1, 0] was written '-1-0' (minus one to zero? minus one minus zero?): the approach stands on its own."""
    from paci_watchdog.check.watchdog import segments_text

    assert [segments_text(s) for s in ([], [4], [3, 4, 5, 9], [-1], [-1, 0], [-1, 0, 1, 2, 7])] == [
        "-", "4", "3-5,9", "-1", "-1,0", "-1,0-2,7"]
