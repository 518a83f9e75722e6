#!/usr/bin/env bash
# System packages uavlab uses at run time:
# - Drake's headless VTK renderer (EGL, Mesa software rasteriser) loads
#   libEGL.so.1 (libegl1), libEGL_mesa.so.0 (libegl-mesa0),
#   dri/swrast_dri.so (libgl1-mesa-dri), libgbm1, libgomp1;
# - every run draws its diagram.svg with Graphviz's `dot` (graphviz);
# - the fast-loop kernels (uavlab/systems/native.py) are built with `cc` (gcc;
#   without it the systems run their slower Python references);
# - the test suite opens the --live ground station page in Debian's
#   headless Chromium through Selenium (chromium, chromium-driver).
# Installs them with apt-get only when one is missing and we are root; says
# what to install otherwise. Safe to run repeatedly (a no-op when present).
set -u
missing=0
for lib in libEGL.so.1 libEGL_mesa.so.0 libgbm.so.1 libgomp.so.1; do
  ldconfig -p 2>/dev/null | grep -q "$lib" || missing=1
done
found_dri=0
for f in /usr/lib/*/dri/swrast_dri.so /usr/lib/dri/swrast_dri.so; do
  [ -e "$f" ] && found_dri=1
done
[ "$found_dri" = 1 ] || missing=1
pkgs=""
[ "$missing" = 0 ] || pkgs="libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libgl1 libgomp1"
command -v dot >/dev/null 2>&1 || pkgs="$pkgs graphviz"
command -v cc >/dev/null 2>&1 || pkgs="$pkgs gcc"
[ -x /usr/bin/chromium ] || pkgs="$pkgs chromium"
[ -x /usr/bin/chromedriver ] || pkgs="$pkgs chromium-driver"
pkgs="${pkgs# }"
[ -z "$pkgs" ] && exit 0
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "installing system packages (headless rendering, diagram.svg, browser tests): $pkgs" >&2
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $pkgs) >/dev/null 2>&1 \
    || echo "warning: apt-get could not install $pkgs; rendering tests may fail, runs write diagram.dot instead of diagram.svg, the browser test is skipped" >&2
else
  echo "warning: please install $pkgs (headless rendering, diagram.svg and the browser test need them)" >&2
fi
exit 0
