#!/usr/bin/env bash
# Installs every Debian 12 package Iris builds, tests or runs with.
# Idempotent: packages already present are skipped; safe to run repeatedly.
set -euo pipefail

packages=(
  # toolchain
  build-essential cmake ninja-build pkg-config clang-format git
  # sanitizer and fuzzing builds: clang, and its ASan/UBSan/TSan and libFuzzer runtimes
  clang-14 libclang-rt-14-dev
  # vision and numerics
  libopencv-dev libopencv-contrib-dev libceres-dev libeigen3-dev libapriltag-dev
  # image decoding (header read before the pixels)
  libjpeg62-turbo-dev libpng-dev
  # camera stacks
  libaravis-dev aravis-tools libusb-1.0-0-dev libcamera-dev
  # RPC
  libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc
  libabsl-dev libssl-dev openssl python3 python3-grpcio python3-protobuf
  # config, output, command line
  libyaml-cpp-dev nlohmann-json3-dev libfmt-dev libcli11-dev
  # irisd's systemd unit: sd_notify (Type=notify, watchdog); systemd-analyze
  # rates and verifies the unit in the tests
  libsystemd-dev systemd
  # packages: dpkg-shlibdeps finds the runtime Depends (cpack -G DEB)
  dpkg-dev file
  # metrics (irisd --metrics): the Prometheus registry and text format, and
  # the HTTP server that serves them
  prometheus-cpp-dev libcpp-httplib-dev
  # tests and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" ||
    missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
sudo_cmd=()
[ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -q
"${sudo_cmd[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
