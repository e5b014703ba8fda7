#!/usr/bin/env bash
# The main job: the synthetic camera end to end. Lists the cameras, grabs
# frames with ground truth and says what it saw.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh >/dev/null
iris=${IRIS_BUILD_DIR:-build}/service/iris
out=${1:-out/grab}

"$iris" list
uri="sim:checkerboard?width=1280&height=960&fx=900&fy=900&cx=639.5&cy=479.5&model=radtan5&dist=-0.28,0.09,0.0008,-0.0005,0&seed=1&blur=0.7&noise=2&fps=30"
"$iris" grab "$uri" --count 30 --out "$out"
echo "frames, camera.json (true lens) and frame_*.json (pose and corners) are in $out"
