#!/usr/bin/env bash
# Every maintained benchmark in one go (not part of the tests): each writes its latest bench/results/NAME.json,
# then bench/summary.py writes SUMMARY.md. A/B and per-revision tools are in bench/diagnose (run them by hand).
# usage: bash bench/run_all.sh     (about 10 minutes on a 2-core machine)
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || bash scripts/setup.sh
py=".venv/bin/python -m"
[ -f out/generated/labels.json ] || $py bench.generate out/generated --count 200 --seed 1
[ -f out/generated_live/labels.json ] || $py bench.generate --live out/generated_live --count 36 --seed 1
[ -f out/generated_live2/labels.json ] || $py bench.generate --live out/generated_live2 --count 40 --seed 7
$py bench.accuracy
$py bench.live_replay
$py bench.paper_tables
$py bench.timing
$py bench.sweep_build
$py bench.scaling
$py bench.latency
$py bench.startup
$py bench.soak --seconds 30
$py bench.summary
