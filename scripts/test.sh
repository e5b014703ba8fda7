#!/usr/bin/env bash
# Sets up a fresh machine if needed, builds, and runs every test.
#   scripts/test.sh            everything, as CI runs it
#   scripts/test.sh --quick    without the benchmarks' smoke runs (label bench)
# Other arguments go to ctest (e.g. -R calibration_session).
set -euo pipefail
cd "$(dirname "$0")/.."
ctest_args=()
for arg in "$@"; do
  if [ "$arg" = "--quick" ]; then ctest_args+=(-LE bench); else ctest_args+=("$arg"); fi
done
bash scripts/build.sh
ctest --test-dir "${IRIS_BUILD_DIR:-build}" -j "${IRIS_JOBS:-2}" --output-on-failure \
  ${ctest_args[@]+"${ctest_args[@]}"}
