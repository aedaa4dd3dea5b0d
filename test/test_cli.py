"""The CLI on bad files: exit 2 (bad input) with one stderr line naming the file; never a traceback,
never 0 ("no collision") or 1 ("collision") for a file it could not judge.

Runs `cli.main` in-process (fast enough for hypothesis) and once as a real process.
"""

from __future__ import annotations

import contextlib
import io
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from paci_watchdog import bag, cli
from paci_watchdog.scenario import load_scenario, parse_scenario

from .conftest import SCENARIOS

SCENARIO = SCENARIOS / "s101_0002_ur5_time_shift.yaml"  # one obstacle, short plan
TWO_OBSTACLES = next(p for p in sorted(SCENARIOS.glob("*.yaml"))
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


def _complete_prefix(text: str, cut: int) -> bool:
    """A cut right after a whole sample inside the obstacles leaves a valid, shorter prediction: a file
    cut there is a well-formed scenario, which no reader can tell from one written that way."""
    return cut > text.index("\nobstacles:") and text[:cut].rstrip().endswith("]")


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


def test_cuts_the_fuzz_skips_are_complete_scenarios():
    text = SCENARIO.read_text()
    cuts = [k for k in range(0, len(text), 7) if _complete_prefix(text, k)]
    assert cuts
    for k in cuts[:: max(1, len(cuts) // 5)]:
        parse_scenario(yaml.safe_load(text[:k]))  # valid: fewer samples of the obstacle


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


def test_binary_file_through_the_real_process(tmp_path):
    path = tmp_path / "image.bin"
    path.write_bytes(bytes(range(256)) * 4)
    proc = subprocess.run([sys.executable, "-m", "paci_watchdog.cli", "check", str(path)], capture_output=True,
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

    from paci_watchdog import conversions as conv

    scenario = load_scenario(str(SCENARIO))
    path = tmp_path / "corrupt"
    store = conv.jazzy_typestore()
    start = bag.BAG_EPOCH_NS + 10**9
    with Writer(path, version=9) as writer:
        plan = writer.add_connection("/plan", bag.PLAN_TYPE, typestore=store)
        writer.write(plan, bag.BAG_EPOCH_NS, bag._serialize(conv.plan_to_msg(scenario.plan, start)))
        obstacles = writer.add_connection("/obstacles", bag.OBSTACLES_TYPE, typestore=store)
        writer.write(obstacles, bag.BAG_EPOCH_NS + 10**7, b"\x00\x01\x00\x00\x05\x00\x00\x00garbage")
    code, out, err = run("replay", str(path))
    assert_bad_input((code, out, err), str(path))
    assert "cannot be decoded" in err and "ERROR" in out  # the timeline shows it failed safe on it
    assert Path(path).exists()
