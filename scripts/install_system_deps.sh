#!/usr/bin/env bash
# Install the Debian packages the stack and its tests use, when they are missing:
# EGL/Mesa for headless MuJoCo rendering, Chromium for the browser test,
# Prometheus (promtool) for rule tests, Alertmanager (amtool) for its config check, wrk for the brain
# benchmark, kubectl for manifests.
set -euo pipefail
pkgs=(libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0 chromium chromium-driver prometheus prometheus-alertmanager wrk kubectl)
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if ! command -v apt-get >/dev/null 2>&1; then
  echo "warning: apt-get not found; install these yourself: ${missing[*]}" >&2; exit 0
fi
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
echo "installing system packages: ${missing[*]}"
# kubectl is not in every Debian release; install the rest even if it is absent.
avail=()
for p in "${missing[@]}"; do apt-cache show "$p" >/dev/null 2>&1 && avail+=("$p"); done
if [ ${#avail[@]} -ne ${#missing[@]} ]; then
  $sudo apt-get update -q || true
  avail=(); for p in "${missing[@]}"; do apt-cache show "$p" >/dev/null 2>&1 && avail+=("$p"); done
fi
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends "${avail[@]}"
