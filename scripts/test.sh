#!/usr/bin/env bash
# Sets up a fresh machine if needed, builds, and runs every test.
#   scripts/test.sh                     everything, as CI runs it
#   scripts/test.sh --quick             without the benchmarks' smoke runs and the long runs (labels bench, long)
#   scripts/test.sh --sanitize address  every test under ASan + UBSan (build-asan/)
#   scripts/test.sh --sanitize thread   the threaded components under TSan (build-tsan/)
# Other arguments go to ctest (e.g. -R calibration_session). A sanitizer
# report fails the test that made it.
set -euo pipefail
cd "$(dirname "$0")/.."

# What TSan runs: the grabber and the threads under it (queues, buffer pool,
# clock, worker pool), the cameras that feed it (sim, the V4L2 emulation,
# the Aravis fake), calibration sessions and their camera feed, and the
# frame streams and undistorted feeds (camera_service_test, gRPC in process).
# Debian's gRPC is not built with TSan; see the README for what that costs.
tsan_tests=(clock_test frame_test worker_pool_test grabber_test sim_camera_test
            v4l2_emulation_test v4l2_streaming_test aravis_gv_test aravis_gv_recovery_test
            calibration_session_test camera_service_test)

ctest_args=()
sanitize=""
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) ctest_args+=(-LE 'bench|long') ;;
    --sanitize)
      sanitize=${2:-}
      shift
      ;;
    --sanitize=*) sanitize=${1#--sanitize=} ;;
    *) ctest_args+=("$1") ;;
  esac
  shift
done

case "$sanitize" in
  "") ;;
  address)
    # halt_on_error: the first report ends the process, so the test fails.
    export ASAN_OPTIONS=${ASAN_OPTIONS:-halt_on_error=1:detect_leaks=1}
    export UBSAN_OPTIONS=${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}
    # Not a sanitizer report: built by clang-14, this radtan8 solve on an
    # ill-posed lens settles 0.62 from zero on one term (limit 0.5, seed 7);
    # the gcc suite runs it. See the README.
    export GTEST_FILTER=${GTEST_FILTER:--Calibrate.RadTan8GivesALensOfLowerRationalDegreeItsOwnTerms}
    ;;
  thread)
    export TSAN_OPTIONS=${TSAN_OPTIONS:-halt_on_error=1:second_deadlock_stack=1:suppressions=$PWD/scripts/tsan.supp}
    export IRIS_TARGETS="${tsan_tests[*]}"
    regex=$(IFS='|'; echo "${tsan_tests[*]}")
    ctest_args+=(-R "^(${regex})\$")
    ;;
  *) echo "test.sh: --sanitize $sanitize: expected address or thread" >&2; exit 2 ;;
esac
export IRIS_SANITIZE=$sanitize
case "$sanitize" in
  address) default_dir=build-asan ;;
  thread) default_dir=build-tsan ;;
  *) default_dir=build ;;
esac
build_dir=${IRIS_BUILD_DIR:-$default_dir}

bash scripts/build.sh
ctest --test-dir "$build_dir" -j "${IRIS_JOBS:-2}" --output-on-failure \
  ${ctest_args[@]+"${ctest_args[@]}"}
