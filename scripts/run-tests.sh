#!/usr/bin/env bash
# Set up (if needed) and run everything CI runs: lint (ruff), types (mypy, the package),
# the colcon build, and the three test layers.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
echo "==> ruff"
.venv/bin/ruff check .
echo "==> mypy (the package)"
.venv/bin/python -m mypy
echo "==> colcon build (the ament_python install path a ROS install uses)"
.venv/bin/python -m pip install --disable-pip-version-check -q colcon-common-extensions
bash scripts/check-colcon.sh
echo "==> pytest"
.venv/bin/python -m pytest -q "$@"
