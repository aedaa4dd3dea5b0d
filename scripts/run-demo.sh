#!/usr/bin/env bash
# Set up (if needed) and run the main job: the watchdog node on the UR5 with a plan publisher and a
# simulated person, the paper's three situations, pictures in out/demo/. Extra arguments go to
# `paci-watchdog demo` (e.g. --forever).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/paci-watchdog demo "$@"
