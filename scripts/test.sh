#!/usr/bin/env bash
# Install everything the test suite needs on a fresh machine, then run the whole suite.
# Usage: bash scripts/test.sh [pytest args...]
set -euo pipefail
cd "$(dirname "$0")/.."

# System libraries: EGL/Mesa for offscreen rendering, libusb for open3d's import, Node for the Khronos validator,
# chromium for the browser tests (tests/browser.py), Xvfb + xdotool + ImageMagick for the window tests (view, paint).
need=()
for pkg in libegl1 libgl1-mesa-dri libglx-mesa0 libusb-1.0-0 chromium xvfb xdotool imagemagick; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || need+=("$pkg")
done
# Node may come from Debian (nodejs + npm) or from NodeSource (nodejs, npm included): ask only for what is missing.
command -v node >/dev/null || need+=(nodejs)
command -v npm >/dev/null || need+=(npm)
if [ ${#need[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq && apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
  else
    echo "scripts/test.sh: please install: ${need[*]}" >&2
  fi
fi

# meshlab (pymeshlab, GPL) is not in "all": it is installed here only so the remeshed-proxy tests run.
python3 -m pip install --quiet --disable-pip-version-check -e ".[dev,all,meshlab]"
npm install --prefix tools/validator --no-audit --no-fund --silent
npm install --prefix tools/browser --no-audit --no-fund --silent
npm install --prefix tools/downstream --no-audit --no-fund --silent  # glTF-Transform CLI and gltfpack

exec python3 -m pytest -q "$@"
