#!/usr/bin/env bash
# Installs every Debian package the build, the tests and the demo use. Idempotent: when all
# packages are already present it does nothing (no apt-get update, no network).
#   deploy/setup.sh [--fuzz]   (--fuzz adds clang and its libFuzzer and OpenMP runtimes, for fuzz/run.sh)
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git
  libfastrtps-dev libfastcdr-dev fastddsgen fastdds-tools zlib1g-dev
  libeigen3-dev libopencv-dev liboctomap-dev libdnnl-dev
  nlohmann-json3-dev libcli11-dev libspdlog-dev libpcre2-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  python3 python3-numpy python3-torch python3-skimage python3-pil
  iproute2 nftables iputils-ping openssl
)
if [ "${1:-}" = --fuzz ]; then packages+=(clang libclang-rt-14-dev libomp-dev); fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup: all ${#packages[@]} packages present"
  exit 0
fi

sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then sudo_cmd=(sudo); fi

echo "setup: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
