#!/usr/bin/env bash
# Installs the Debian packages the test suite needs, if any is missing, and nothing else:
#   libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 — headless OpenGL (Mesa llvmpipe through EGL)
#   xvfb                                        — a real X server for the HDMI window sink test
#   chromium chromium-driver                    — the service's web page, tested in a real browser
# With --render-only (the demo) only the OpenGL packages are checked.
# Needs root (or passwordless sudo) and apt-get; otherwise it only reports what is missing.
set -euo pipefail
need=()
dpkg -s libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 >/dev/null 2>&1 || need+=(libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1)
if [ "${1:-}" != "--render-only" ]; then
  command -v Xvfb >/dev/null 2>&1 || need+=(xvfb)
  command -v chromium >/dev/null 2>&1 || need+=(chromium)
  command -v chromedriver >/dev/null 2>&1 || need+=(chromium-driver)
fi
[ ${#need[@]} -eq 0 ] && exit 0
echo "comet-hil: installing system packages: ${need[*]}"
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo -n"
if ! command -v apt-get >/dev/null 2>&1; then
  echo "comet-hil: apt-get not found; install these by hand: ${need[*]}" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
