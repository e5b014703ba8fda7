#!/usr/bin/env bash
# Installs what is missing, configures and builds. Used by run.sh, test.sh
# and fuzz.sh.
#   IRIS_BUILD_DIR   build folder (default build, or build-asan / build-tsan)
#   IRIS_SANITIZE    address (ASan+UBSan, with the libFuzzer targets) or
#                    thread (TSan); built with clang-14, without benchmarks
#   IRIS_TARGETS     build only these targets (space-separated)
set -euo pipefail
cd "$(dirname "$0")/.."

bash deploy/install-deps.sh

sanitize=${IRIS_SANITIZE:-}
case "$sanitize" in
  "") default_dir=build ;;
  address) default_dir=build-asan ;;
  thread) default_dir=build-tsan ;;
  *) echo "build.sh: IRIS_SANITIZE=$sanitize: expected address or thread" >&2; exit 2 ;;
esac
build_dir=${IRIS_BUILD_DIR:-$default_dir}
jobs=${IRIS_JOBS:-2}
flags=(-G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo)
# CI builds with warnings as errors.
if [ "${CI:-}" = "true" ] || [ "${IRIS_WERROR:-}" = "1" ]; then flags+=(-DIRIS_WERROR=ON); fi
if [ -n "$sanitize" ]; then
  flags+=(-DCMAKE_C_COMPILER=clang-14 -DCMAKE_CXX_COMPILER=clang++-14
          -DIRIS_SANITIZE="$sanitize" -DIRIS_BUILD_BENCH=OFF)
  # One ASan build serves the tests and the fuzzers.
  if [ "$sanitize" = "address" ]; then flags+=(-DIRIS_FUZZ=ON); fi
fi

cmake -S . -B "$build_dir" "${flags[@]}" >/dev/null
targets=()
for target in ${IRIS_TARGETS:-}; do targets+=(--target "$target"); done
cmake --build "$build_dir" -j "$jobs" ${targets[@]+"${targets[@]}"}
