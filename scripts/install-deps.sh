#!/usr/bin/env bash
# Installs the Debian 12 packages dualspec builds and tests with, if any is missing. Idempotent:
# when everything is there it changes nothing and needs no root.
set -euo pipefail

packages=(
  cmake g++ make pkg-config
  libeigen3-dev libceres-dev libopencv-dev
  libgoogle-glog-dev libgflags-dev libyaml-cpp-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  # reports and plots (matplotlib), report rendering checks (headless Chromium), and the
  # comparison against mrcal's calibration in the tests
  python3 python3-numpy python3-matplotlib chromium mrcal
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

echo "install-deps: missing: ${missing[*]}"
if [ "$(id -u)" -ne 0 ]; then
  echo "install-deps: not root. Run as root, or: sudo apt-get install -y ${missing[*]}" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -q
apt-get install -y -q --no-install-recommends "${missing[@]}"
echo "install-deps: installed ${#missing[@]} packages"
