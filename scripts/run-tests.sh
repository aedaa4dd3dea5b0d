#!/usr/bin/env bash
# Set up (if needed) and run everything CI runs: lint (ruff), the layers contract (import-linter), then types
# (mypy, the package) and the colcon build beside the tests, three pytest-xdist workers on the two cores (their live
# tests wait on DDS and real time about half of theirs: pytest 6:33 with 2 workers in CI, 4:47 with 3; PACI_TEST_WORKERS
# sets it, 0: one process). Each xdist worker has ROS domains of its own (test/conftest.py).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
echo "==> ruff"
.venv/bin/ruff check .
echo "==> import-linter (pyproject.toml: each layer imports only those below it; no ROS below the edge)"
.venv/bin/lint-imports
.venv/bin/python -m pip install --disable-pip-version-check -q colcon-common-extensions
# mypy (a cold cache, as in CI: ~15-30 s) and the colcon build (~5 s) run beside pytest, niced, on the CPU its live tests leave idle while they wait on DDS and
# real time; their output is shown, and any failure fails the command, when pytest is done.
logs=$(mktemp -d)
trap 'rm -rf "$logs"' EXIT
echo "==> mypy (the package) and the colcon build (the ament_python install path a ROS install uses), beside pytest"
nice -n 10 .venv/bin/python -m mypy >"$logs/mypy" 2>&1 &
mypy_pid=$!
nice -n 10 bash scripts/check-colcon.sh >"$logs/colcon" 2>&1 &
colcon_pid=$!
echo "==> pytest (${PACI_TEST_WORKERS:-3} workers)"
# --maxschedchunk 2: tests handed out two at a time, so the long ones test/conftest.py puts first go to every worker
pytest_rc=0
.venv/bin/python -m pytest -q -n "${PACI_TEST_WORKERS:-3}" --maxschedchunk 2 "$@" || pytest_rc=$?
mypy_rc=0
wait "$mypy_pid" || mypy_rc=$?
echo "==> mypy (the package): exit $mypy_rc"
cat "$logs/mypy"
colcon_rc=0
wait "$colcon_pid" || colcon_rc=$?
echo "==> colcon build: exit $colcon_rc"
cat "$logs/colcon"
[ "$pytest_rc" -eq 0 ] && [ "$mypy_rc" -eq 0 ] && [ "$colcon_rc" -eq 0 ]
