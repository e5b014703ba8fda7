#!/usr/bin/env bash
# `cmake --install` into a temporary prefix puts everything under it (binaries,
# config, systemd unit, udev rule, Python stubs, headers, CMake config), and a
# project outside Iris builds against it with find_package(Iris).
#   find_package_test.sh BUILD_DIR
set -euo pipefail
build_dir=$1
consumer_dir=$(cd "$(dirname "$0")/consumer" && pwd)
tmp=$(mktemp -d "${TMPDIR:-/tmp}/iris_find_package.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
prefix=$tmp/prefix

cmake --install "$build_dir" --prefix "$prefix" > "$tmp/install.log"
for file in bin/irisd bin/iris etc/iris/irisd.yaml lib/systemd/system/irisd.service \
    lib/udev/rules.d/99-iris-cameras.rules lib/python3/dist-packages/iris/v1/camera_pb2_grpc.py \
    include/iris/geometry/camera_models.h include/iris/proto/iris/v1/camera.pb.h \
    lib/cmake/Iris/IrisConfig.cmake; do
  [ -e "$prefix/$file" ] || { echo "FAIL: $file not installed under the prefix"; exit 1; }
done
# The unit names this prefix's binary and config, not the .deb's.
grep -qx "ExecStart=$prefix/bin/irisd --config $prefix/etc/iris/irisd.yaml" \
  "$prefix/lib/systemd/system/irisd.service" ||
  { echo "FAIL: ExecStart of the installed unit:"; grep ExecStart "$prefix/lib/systemd/system/irisd.service"; exit 1; }
"$prefix/bin/irisd" --version

cmake -S "$consumer_dir" -B "$tmp/build" -G Ninja -DCMAKE_PREFIX_PATH="$prefix" \
  > "$tmp/configure.log" || { cat "$tmp/configure.log"; exit 1; }
cmake --build "$tmp/build" || exit 1
"$tmp/build/consumer"
echo "PASS"
