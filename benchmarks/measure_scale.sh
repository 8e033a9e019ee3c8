#!/usr/bin/env bash
# The "where the time goes / thousands of scenarios / decisions as users run them" tables of
# the README and benchmarks/results.md, one after the other on a quiet machine (about 30
# minutes on 2 cores), then the rendering of the tables from the JSON they wrote.
#   bash benchmarks/measure_scale.sh             # profile, scale, latency
#   bash benchmarks/measure_scale.sh --no-profile  # scale and latency only (the run of
#                                                  # 2026-12-15 behind scale.json and latency.json)
set -euo pipefail
cd "$(dirname "$0")/.."
uptime
if [[ "${1:-}" != "--no-profile" ]]; then
  python -m benchmarks.profile --states 100 --repeats 2
fi
python -m benchmarks.scale
python -m benchmarks.latency
uptime
python -m benchmarks.report
