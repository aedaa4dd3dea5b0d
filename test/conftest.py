"""Shared fixtures: robots are loaded once per session; the labelled corpus lives in test/scenarios."""

from __future__ import annotations

import json
import os
import random
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = Path(os.environ.get("PACI_SCENARIOS", REPO / "test" / "scenarios"))


DOMAIN_BLOCKS = 21  # ROS domains 20-229 in blocks of ten (Fast DDS takes domain ids up to 232)


def domain_base() -> int:
    """The first of the ten ROS domains this test process uses (ros_harness.DOMAIN_ID + 0..9), in 20-229.

    PACI_TEST_DOMAIN_ID if set, else a block drawn from the pid (other engineers' concurrent runs on this machine
    draw theirs: 21 blocks make two runs' meeting unlikely). pytest-xdist workers inherit the controller's
    value; worker gwN takes the block N above it, so two workers of a run never share a DDS domain (a node
    would hear the other worker's plans)."""
    base = int(os.environ.get("PACI_TEST_DOMAIN_ID") or 20 + 10 * random.Random(os.getpid()).randrange(DOMAIN_BLOCKS))
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    if worker.startswith("gw") and worker[2:].isdigit():
        base = 20 + (base - 20 + 10 * int(worker[2:])) % (10 * DOMAIN_BLOCKS)
    return base


os.environ["PACI_TEST_DOMAIN_ID"] = str(domain_base())


def capsule_segments(robot, q):
    """World endpoints A, B (P, C, 3) of every bounding capsule at coordinates (P, ncoord): the sweep's
    capsule_ends, point-major, for tests that compare capsules pose by pose."""
    a, b = robot.capsule_ends(np.atleast_2d(np.asarray(q, dtype=float)).T)
    return a.transpose(2, 1, 0), b.transpose(2, 1, 0)


@pytest.fixture(scope="session")
def ur5():
    from paci_watchdog.tools.scenario import cached_robot

    return cached_robot("ur5", None, ())


@pytest.fixture(scope="session")
def panda():
    from paci_watchdog.tools.scenario import cached_robot

    return cached_robot("panda", None, ())


@pytest.fixture(scope="session")
def corpus_files() -> list[Path]:
    files = sorted(SCENARIOS.glob("*.yaml"))
    if not files:
        pytest.fail(f"no labelled scenarios found in {SCENARIOS} (set PACI_SCENARIOS)")
    return files


@pytest.fixture(scope="session")
def labels() -> dict:
    return json.loads((SCENARIOS / "labels.json").read_text())


# Test files holding the longest tests (wall time under pytest -n 2, longest first: a live demo, cold kernel
# compilations, bags played into a live node, CLI processes), run first so that no worker is left running one of
# them alone at the end while the other idles; scripts/run-tests.sh hands tests out two at a time
# (--maxschedchunk 2) so that these go to every worker. Each file keeps its own order; files not named follow.
LONG_FIRST = ("tools/test_demo.py", "check/test_kernels.py", "tools/test_bag.py", "tools/test_scenario_keys.py",
              "ros/test_execution.py", "process/test_processes.py", "check/test_sweep_build.py", "tools/test_cli.py",
              "process/test_faults.py", "tools/test_arms_corpus.py", "tools/test_corpus.py", "tools/test_fuzz.py",
              "ros/test_node.py", "session/test_fail_safe_scope.py", "ros/test_ingest.py", "check/test_reference.py")


def pytest_collection_modifyitems(config, items) -> None:
    """Collection order with LONG_FIRST's files first (a stable sort: every file's tests stay in their order)."""
    rank = {name: i for i, name in enumerate(LONG_FIRST)}
    root = REPO / "test"

    def place(item) -> int:
        try:
            return rank.get(item.path.relative_to(root).as_posix(), len(rank))
        except ValueError:  # a test outside test/ (PACI_SCENARIOS or a path given on the command line)
            return len(rank)

    items.sort(key=place)
