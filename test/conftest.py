"""Shared fixtures: robots are loaded once per session; the labelled corpus lives in test/scenarios."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = Path(os.environ.get("PACI_SCENARIOS", REPO / "test" / "scenarios"))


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
