#!/usr/bin/env bash
# Create .venv (Python 3.11) and install paci_watchdog with everything it needs from PyPI:
# real rclpy and the Jazzy messages as wheels, pinocchio (pin), example-robot-data, rosbags.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-}
if [ -z "$PYTHON" ]; then
  for candidate in python3.11 python3; do
    if command -v "$candidate" >/dev/null 2>&1; then PYTHON=$candidate; break; fi
  done
fi
version=$("$PYTHON" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
if [ "$version" != "3.11" ]; then
  echo "paci_watchdog: needs Python 3.11 (the ROS Jazzy wheels are built for it); found $PYTHON = $version" >&2
  exit 2
fi
if [ ! -x .venv/bin/python ]; then
  echo "==> creating .venv with $PYTHON"
  "$PYTHON" -m venv .venv
fi
echo "==> installing paci_watchdog and its dependencies into .venv (first time: about a minute)"
.venv/bin/python -m pip install --disable-pip-version-check --progress-bar on --upgrade pip
.venv/bin/python -m pip install --disable-pip-version-check --progress-bar on ".[pypi,test]"
echo "==> compiling the check kernel once for this install (numba caches it beside the package)"
# -P: the installed package, not this source tree; without numba the node still runs, on numpy
# (the MarkerArray re-read kernel, in ros/, is compiled with it once imported: it imports no ROS)
.venv/bin/python -P -c "from paci_watchdog.check import kernels; from paci_watchdog.ros import reread_kernel; \
raise SystemExit(not kernels.ready())" \
  || echo "warning: the compiled check is unavailable; paci_watchdog will run its numpy check" >&2
echo "==> ready: .venv/bin/paci-watchdog, .venv/bin/paci_watchdog"
