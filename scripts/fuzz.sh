#!/usr/bin/env bash
# Builds the libFuzzer targets (fuzz/, in the ASan+UBSan build build-asan/)
# and runs each for a bounded time, starting from its seed corpus
# (fuzz/corpus/<target>/, whose every file is run first: found crashes are
# kept there as regressions). Fails on the first crash, leak, timeout or
# sanitizer report; the input is left in build-asan/fuzz/artifacts/.
#   scripts/fuzz.sh                  every target but opencv_yaml_fuzzer, IRIS_FUZZ_SECONDS (40) each
#   scripts/fuzz.sh 600 rpc_fuzzer   one target for 10 minutes
# New inputs that add coverage go to build-asan/fuzz/corpus/<target>/, not
# to the checked-in seeds.
set -euo pipefail
cd "$(dirname "$0")/.."

seconds=${1:-${IRIS_FUZZ_SECONDS:-40}}
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  # opencv_yaml_fuzzer is left out until OpenCV 4.6's YAML reader no longer
  # hangs on an input it found (README, "Reliability"); run it by name.
  targets=(target_yaml_fuzzer camera_uri_fuzzer calibration_json_fuzzer image_decode_fuzzer add_image_fuzzer
           convert_fuzzer v4l2_ioctl_fuzzer rpc_fuzzer)
fi

export IRIS_SANITIZE=address
build_dir=${IRIS_BUILD_DIR:-build-asan}
IRIS_BUILD_DIR=$build_dir IRIS_TARGETS="${targets[*]}" bash scripts/build.sh
export ASAN_OPTIONS=${ASAN_OPTIONS:-halt_on_error=1:detect_leaks=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}

work="$build_dir/fuzz"
mkdir -p "$work/artifacts"
for target in "${targets[@]}"; do
  corpus="$work/corpus/$target"
  mkdir -p "$corpus"
  echo "fuzz.sh: $target for ${seconds}s"
  # -timeout: an input that takes 10 s is a hang; -rss_limit_mb: one that
  # needs 2 GiB is a memory bomb. Both count as crashes. A fixed seed
  # (IRIS_FUZZ_SEED, default 1) makes a run repeat the last one's inputs, so
  # that CI fails for a change, not for a luckier draw; 0 draws a new seed.
  "$build_dir/fuzz/$target" "$corpus" "fuzz/corpus/$target" \
    -seed="${IRIS_FUZZ_SEED:-1}" \
    -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=65536 \
    -artifact_prefix="$work/artifacts/$target-" -print_final_stats=1 \
    ${IRIS_FUZZ_ARGS:-} 2>"$work/$target.log" || {
    tail -n 60 "$work/$target.log" >&2
    echo "fuzz.sh: $target failed; the input is in $work/artifacts/" >&2
    exit 1
  }
  grep -E '^stat::number_of_executed_units|^stat::peak_rss_mb' "$work/$target.log" |
    sed "s/^/  $target /"
done
