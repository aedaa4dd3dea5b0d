#!/usr/bin/env bash
# Set up (if needed) and run everything CI runs: lint (ruff), types (mypy, the package), the layers contract
# (import-linter), the colcon build, and the tests over both cores (pytest-xdist; PACI_TEST_WORKERS=0: one
# process). Each xdist worker has ROS domains of its own (test/conftest.py).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
echo "==> ruff"
.venv/bin/ruff check .
echo "==> mypy (the package)"
.venv/bin/python -m mypy
echo "==> import-linter (pyproject.toml: each layer imports only those below it; no ROS below the edge)"
.venv/bin/lint-imports
echo "==> colcon build (the ament_python install path a ROS install uses)"
.venv/bin/python -m pip install --disable-pip-version-check -q colcon-common-extensions
bash scripts/check-colcon.sh
echo "==> pytest (${PACI_TEST_WORKERS:-2} workers)"
.venv/bin/python -m pytest -q -n "${PACI_TEST_WORKERS:-2}" "$@"
