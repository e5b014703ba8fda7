#!/usr/bin/env bash
# The main job: irisd on the simulated camera, calibrated end to end through
# the gRPC client. Starts irisd on a free loopback port, calibrates the camera
# live, commits the result to the store, restarts irisd and reads the stored
# intrinsics back, compares them with the simulator's true lens, and streams
# undistorted frames. Everything it writes goes to OUT (default out/).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh >/dev/null
bin=${IRIS_BUILD_DIR:-build}/service
out=${1:-out}
rm -rf "$out" && mkdir -p "$out"

# A 1280x960 radtan5 lens; the board moves as a hand would (the simulator's
# default), pausing at each pose, so the session sees still views.
camera="sim:checkerboard?width=1280&height=960&fx=900&fy=905&cx=642&cy=478&model=radtan5"
camera+="&dist=-0.28,0.09,0.0008,-0.0005,0&blur=0.7&noise=2&fps=30&seed=7"
cat >"$out/target.yaml" <<'EOF'
target_type: checkerboard
targetCols: 9
targetRows: 6
rowSpacingMeters: 0.03
colSpacingMeters: 0.03
EOF

irisd_pid=""
stop_irisd() {
  if [ -n "$irisd_pid" ]; then
    kill "$irisd_pid" 2>/dev/null || true
    wait "$irisd_pid" 2>/dev/null || true
    irisd_pid=""
  fi
}
trap stop_irisd EXIT

# Starts irisd on a free port (its log in $out/irisd-N.log); sets $server once
# it listens.
start_irisd() {
  local log="$out/irisd-$1.log"
  "$bin/irisd" --listen 127.0.0.1:0 --camera "$camera" --store "$out/store" >"$log" 2>&1 &
  irisd_pid=$!
  for _ in $(seq 100); do
    port=$(sed -n 's/^irisd listening on .*(port \([0-9]*\)).*/\1/p' "$log")
    if [ -n "$port" ]; then
      server="127.0.0.1:$port"
      echo "irisd (pid $irisd_pid) listening on $server"
      return
    fi
    kill -0 "$irisd_pid" 2>/dev/null || { cat "$log"; echo "irisd did not start" >&2; exit 1; }
    sleep 0.1
  done
  echo "irisd did not start listening within 10 s" >&2
  exit 1
}

echo "== cameras on this host"
"$bin/iris" list

echo "== irisd on the simulated camera"
start_irisd 1
"$bin/iris" cameras --server "$server"

echo "== live calibration over gRPC (views are captured when sharp, still and new)"
"$bin/iris" calibrate --server "$server" --camera cam0 --target "$out/target.yaml" \
  --views 15 --json "$out/calib.json"

echo "== irisd restarted: the committed intrinsics come back from the store"
stop_irisd
start_irisd 2
"$bin/iris" intrinsics cam0 --server "$server" --format opencv >"$out/calib.yaml"
"$bin/iris" intrinsics cam0 --server "$server" --format json >"$out/stored.json"
/usr/bin/python3 - "$out/stored.json" <<'EOF'
import json, sys
stored = json.load(open(sys.argv[1]))
truth = {"fx": 900, "fy": 905, "cx": 642, "cy": 478}
std = stored.get("std") or {}
print("parameter   true   stored ± std   error")
for name, value in truth.items():
    print(f"{name:>9} {value:6.1f} {stored[name]:9.2f} ± {std.get(name) or float('nan'):.2f} "
          f"{stored[name] - value:+7.2f}")
print("distortion true  -0.28 0.09 0.0008 -0.0005 0")
print("distortion found", " ".join(f"{d:.4g}" for d in stored["distortion"]))
print(f"RMS {stored['rms_px']:.3f} px")
worst = max(abs(stored[name] - value) for name, value in truth.items())
if worst > 1.0:
    sys.exit(f"the stored intrinsics are {worst:.2f} px from the true lens")
EOF

echo "== undistorted frames"
"$bin/iris" stream cam0 --server "$server" --undistort --count 5 --encoding png \
  --out "$out/undistorted"
"$bin/iris" stream cam0 --server "$server" --undistort --count 60

echo "done: $out/calib.json (the session's result), $out/calib.yaml (OpenCV), $out/store, $out/undistorted"
