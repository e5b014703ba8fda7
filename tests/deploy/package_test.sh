#!/usr/bin/env bash
# The .deb packages: cpack builds them from BUILD_DIR into a temporary folder;
# their names, Depends (irisd and iris: runtime libraries, never a -dev
# package) and files are checked, then irisd and iris run from the files
# dpkg-deb extracts.
#   package_test.sh BUILD_DIR VERSION
set -euo pipefail
build_dir=$(cd "$1" && pwd)
version=$2
tmp=$(mktemp -d "${TMPDIR:-/tmp}/iris_package.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

(cd "$build_dir" && cpack -G DEB -B "$tmp/packages" > "$tmp/cpack.log" 2>&1) ||
  { cat "$tmp/cpack.log"; fail "cpack"; }

deb_of() {
  local debs=("$tmp"/packages/"$1"_*.deb)
  if [ ${#debs[@]} -ne 1 ] || [ ! -f "${debs[0]}" ]; then
    fail "no single $1_*.deb in: $(ls "$tmp/packages")"
  fi
  echo "${debs[0]}"
}
# $1 package, then the paths its data must hold.
expect_files() {
  local deb contents
  deb=$(deb_of "$1")
  shift
  contents=$(dpkg-deb --contents "$deb" | awk '{print $6}')
  for path in "$@"; do
    grep -qx "\./$path" <<<"$contents" || fail "$(basename "$deb") has no /$path"
  done
}

for package in irisd iris iris-dev python3-iris; do
  deb=$(deb_of "$package")
  [ "$(dpkg-deb --field "$deb" Package)" = "$package" ] || fail "$deb: Package field"
  [ "$(dpkg-deb --field "$deb" Version)" = "$version-1" ] || fail "$deb: Version field"
  echo "$(basename "$deb") $(du -k "$deb" | cut -f1) KiB"
  echo "  Depends: $(dpkg-deb --field "$deb" Depends)"
done

for package in irisd iris; do
  depends=$(dpkg-deb --field "$(deb_of "$package")" Depends)
  # dpkg-shlibdeps ran: the libraries the binary links are there (Ceres is
  # linked statically: Debian's libceres-dev has only libceres.a).
  for library in libc6 libgrpc++ libopencv-core; do
    grep -q "$library" <<<"$depends" || fail "$package does not depend on $library: $depends"
  done
  ! grep -qE -- '-dev( |,|$)' <<<"$depends" || fail "$package depends on a -dev package: $depends"
done

expect_files irisd usr/bin/irisd usr/lib/systemd/system/irisd.service etc/iris/irisd.yaml \
  usr/lib/udev/rules.d/99-iris-cameras.rules
expect_files iris usr/bin/iris
expect_files iris-dev usr/include/iris/geometry/camera_models.h usr/lib/cmake/Iris/IrisConfig.cmake \
  usr/lib/cmake/Iris/IrisTargets.cmake usr/lib/libiris_geometry.a
expect_files python3-iris usr/lib/python3/dist-packages/iris/v1/camera_pb2_grpc.py

irisd_deb=$(deb_of irisd)
[ "$(dpkg-deb --info "$irisd_deb" conffiles)" = "/etc/iris/irisd.yaml" ] || fail "irisd conffiles"
for script in postinst prerm postrm; do
  dpkg-deb --info "$irisd_deb" "$script" > /dev/null || fail "irisd has no $script"
done

root=$tmp/root
dpkg-deb -x "$irisd_deb" "$root"
dpkg-deb -x "$(deb_of iris)" "$root"
grep -qx "ExecStart=/usr/bin/irisd --config /etc/iris/irisd.yaml" \
  "$root/usr/lib/systemd/system/irisd.service" || fail "ExecStart of the packaged unit"
# systemd-analyze verify needs the binary where the unit says: a copy naming the extracted one.
if command -v systemd-analyze > /dev/null; then
  mkdir "$tmp/unit"
  sed "s#/usr/bin/irisd#$root/usr/bin/irisd#" "$root/usr/lib/systemd/system/irisd.service" \
    > "$tmp/unit/irisd.service"
  systemd-analyze verify "$tmp/unit/irisd.service" || fail "systemd-analyze verify"
fi
[ "$("$root/usr/bin/irisd" --version)" = "irisd $version" ] || fail "irisd --version"
[ "$("$root/usr/bin/iris" --version)" = "iris $version" ] || fail "iris --version"
echo "PASS"
