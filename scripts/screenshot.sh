#!/usr/bin/env bash
# Screenshot of a run's replay.html with headless Chromium (for checking a
# replay without a desktop): scripts/screenshot.sh runs/tracking/replay.html out.png
# Needs Debian's `chromium` (apt-get install chromium).
set -eu
html=$(realpath "$1"); out=${2:-${1%.html}.png}
profile=$(mktemp -d)
chromium --headless --no-sandbox --disable-gpu --enable-unsafe-swiftshader \
  --use-angle=swiftshader --disable-quic --no-first-run \
  --disable-background-networking --disable-component-update --disable-sync \
  --user-data-dir="$profile" --window-size=1200,800 \
  --virtual-time-budget=${BUDGET_MS:-8000} --screenshot="$out" "file://$html" 2>/dev/null
rm -rf "$profile"
echo "$out"
