#!/usr/bin/env bash
# Every benchmark in one go (not part of the tests): results in bench/results/*.json and SUMMARY.md.
# usage: bash bench/run_all.sh     (about 10 minutes on a 2-core machine)
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || bash scripts/setup.sh
py=.venv/bin/python
[ -f out/generated/labels.json ] || $py bench/generate.py out/generated --count 200 --seed 1
[ -f out/generated_live/labels.json ] || $py bench/generate.py --live out/generated_live --count 36 --seed 1
[ -f out/generated_live2/labels.json ] || $py bench/generate.py --live out/generated_live2 --count 40 --seed 7
$py bench/accuracy.py
$py bench/live_replay.py
$py bench/paper_tables.py
$py bench/timing.py
$py bench/scaling.py
$py bench/key_lookup.py
$py bench/ingest.py --seconds 2
$py bench/plan_ingest.py
$py bench/outputs.py
$py bench/latency.py
$py bench/startup.py
$py bench/soak.py --seconds 30
$py bench/summary.py
