#!/usr/bin/env bash
# The GPU check, for when a device is lent (run from the repository root; under 5 minutes on
# one GPU): install the CUDA wheel of the installed jax, run the tests that matter on the
# device (the JAX forest equals scikit-learn; batched equals looped; the closed loop on the
# device equals the CPU within tolerance), then the closed-loop benchmark at 1,000 and 10,000
# states for both paths. Results: $OUT/device_check.json (OUT defaults to ./device_results).
set -euo pipefail
OUT="${OUT:-device_results}"
mkdir -p "$OUT"
python -m pip install --quiet -e ".[test]"
JAX_VERSION="$(python -c 'import jax; print(jax.__version__)')"
python -m pip install --quiet "jax[cuda12]==${JAX_VERSION}"
python -c 'import jax; print(jax.devices())' | tee "$OUT/devices.txt"
python -m pytest -q -p no:cacheprovider tests/test_forest.py tests/test_closed_loop.py \
    2>&1 | tee "$OUT/tests.txt"
python -m benchmarks.device_check --out "$OUT" --sizes 1000 10000 --chunk 10000 \
    2>&1 | tee "$OUT/device_check.log"
