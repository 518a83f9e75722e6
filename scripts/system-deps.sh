#!/usr/bin/env bash
# System libraries that Drake's headless VTK renderer (EGL) loads at run time.
# Installs them with apt-get only when one is missing and we are root; prints
# what to install otherwise. Safe to run repeatedly.
set -u
missing=0
for lib in libEGL.so.1 libGL.so.1 libX11.so.6 libXt.so.6 libgomp.so.1; do
  ldconfig -p 2>/dev/null | grep -q "$lib" || missing=1
done
[ "$missing" = 0 ] && exit 0
pkgs="libegl1 libgl1 libx11-6 libxt6 libgomp1"
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
  echo "installing system libraries for headless rendering: $pkgs" >&2
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $pkgs) >/dev/null 2>&1 \
    || echo "warning: apt-get could not install $pkgs; rendering tests may fail" >&2
else
  echo "warning: please install $pkgs (rendering needs them)" >&2
fi
exit 0
