#!/usr/bin/env bash
# Sets up a fresh machine if needed, builds, and runs every test.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh
ctest --test-dir "${IRIS_BUILD_DIR:-build}" -j "${IRIS_JOBS:-2}" --output-on-failure "$@"
