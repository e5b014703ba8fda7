#!/usr/bin/env bash
# Installs irisd from a build as the irisd package does, for machines that do
# not take the .deb (which is simpler: see the README): irisd and iris, the
# config, unit and udev rule under PREFIX (default /usr/local; the config in
# PREFIX/etc/iris, which the installed unit names), the system user `iris`
# (the package's postinst), the unit enabled, not started. Run after
# scripts/build.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
prefix=${PREFIX:-/usr/local}
build=${IRIS_BUILD_DIR:-build}

for component in irisd iris; do
  cmake --install "$build" --prefix "$prefix" --component "$component"
done
# udev reads /etc/udev/rules.d on every system; the copy under the prefix need not be read.
install -m 0644 deploy/udev/99-iris-cameras.rules /etc/udev/rules.d/
sh deploy/debian/postinst configure
if command -v systemctl >/dev/null && [ -d /run/systemd/system ]; then
  systemctl enable "$prefix/lib/systemd/system/irisd.service"
  echo "installed; start with: systemctl start irisd"
else
  echo "installed; no running systemd here, start $prefix/bin/irisd" \
       "--config $prefix/etc/iris/irisd.yaml by hand"
fi
