#!/usr/bin/env bash
# Installs irisd as a systemd service: binaries under PREFIX (default
# /usr/local), the example config in /etc/iris, a system user `iris` in group
# `video`, and the unit (enabled, not started). Run after scripts/build.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
prefix=${PREFIX:-/usr/local}

cmake --install "${IRIS_BUILD_DIR:-build}" --prefix "$prefix"
install -d /etc/iris
[ -f /etc/iris/irisd.yaml ] || install -m 0644 deploy/irisd.yaml /etc/iris/irisd.yaml
id iris >/dev/null 2>&1 || useradd --system --no-create-home --groups video iris
install -m 0644 deploy/udev/99-iris-cameras.rules /etc/udev/rules.d/ 2>/dev/null || true
sed "s#/usr/bin/irisd#$prefix/bin/irisd#" deploy/systemd/irisd.service \
  > /etc/systemd/system/irisd.service
if command -v systemctl >/dev/null && [ -d /run/systemd/system ]; then
  systemctl daemon-reload
  systemctl enable irisd.service
  echo "installed; start with: systemctl start irisd"
else
  echo "installed; no running systemd here, start irisd --config /etc/iris/irisd.yaml by hand"
fi
