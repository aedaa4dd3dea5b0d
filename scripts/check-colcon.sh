#!/usr/bin/env bash
# Build the package with colcon in a scratch workspace and run the installed executables from there.
set -euo pipefail
cd "$(dirname "$0")/.."
ws=$(mktemp -d)
trap 'rm -rf "$ws"' EXIT
mkdir -p "$ws/src/paci_watchdog"
cp -r package.xml setup.py setup.cfg resource paci_watchdog config "$ws/src/paci_watchdog/"
repo=$PWD
(cd "$ws" && "$repo/.venv/bin/colcon" --log-base log build >"$ws/colcon.out" 2>&1) || { cat "$ws/colcon.out"; exit 1; }
lib="$ws/install/paci_watchdog/lib/paci_watchdog"
for exe in paci_watchdog paci-watchdog; do
  [ -x "$lib/$exe" ] || { echo "colcon: $lib/$exe missing" >&2; exit 1; }
done
[ -f "$ws/install/paci_watchdog/share/paci_watchdog/config/paci_watchdog.yaml" ] || { echo "colcon: config not installed" >&2; exit 1; }
[ -f "$ws/install/paci_watchdog/share/ament_index/resource_index/packages/paci_watchdog" ] || { echo "colcon: no ament index marker" >&2; exit 1; }
site="$ws/install/paci_watchdog/lib/python3.11/site-packages"
scenario=$(ls test/scenarios/*.yaml 2>/dev/null | head -1 || true)
(cd "$ws" && PYTHONPATH="$site" "$repo/.venv/bin/python" -c "import paci_watchdog, sys; assert paci_watchdog.__file__.startswith('$site'), paci_watchdog.__file__")
if [ -n "$scenario" ]; then
  scenario=$(readlink -f "$scenario")
  # the numpy check: this step checks the install's layout and entry points; the compiled kernel is tested in the
  # venv (test/check/test_kernels.py), and compiling it cold again here cost ~60 s of CPU beside pytest
  (cd "$ws" && PACI_WATCHDOG_NUMBA=0 PYTHONPATH="$site" "$repo/.venv/bin/python" "$lib/paci-watchdog" check "$scenario" >/dev/null) || [ $? -eq 1 ]
fi
echo "colcon build OK: executables in install/paci_watchdog/lib/paci_watchdog/"
