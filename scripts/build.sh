#!/usr/bin/env bash
# Installs what is missing, configures and builds. Used by run.sh and test.sh.
set -euo pipefail
cd "$(dirname "$0")/.."

bash deploy/install-deps.sh

build_dir=${IRIS_BUILD_DIR:-build}
jobs=${IRIS_JOBS:-2}
flags=(-G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo)
# CI builds with warnings as errors.
if [ "${CI:-}" = "true" ] || [ "${IRIS_WERROR:-}" = "1" ]; then flags+=(-DIRIS_WERROR=ON); fi

cmake -S . -B "$build_dir" "${flags[@]}" >/dev/null
cmake --build "$build_dir" -j "$jobs"
