#!/usr/bin/env bash
# Installs exactly the Debian 12 packages sail needs that are missing. Idempotent:
# a machine that has them all runs no apt-get at all. Run as root (or with sudo).
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  clang libclang-rt-14-dev            # libFuzzer targets and the fuzz smoke test
  libeigen3-dev libsqlite3-dev libboost-dev
  libopencv-dev                       # plots and the arm picture (core, imgproc, imgcodecs)
  libsndfile1-dev libsamplerate0-dev
  nlohmann-json3-dev libcli11-dev libspdlog-dev libxxhash-dev libsystemd-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libhnswlib-dev libfaiss-dev         # benchmark peers
  espeak-ng sox                       # the built-in corpus (sailctl corpus synth)
  python3 python3-numpy               # the independent MFCC reference (tests)
  jq                                  # tables of the teach experiments (bench/teach, demo)
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages present"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install-deps: installing ${missing[*]}"
$SUDO apt-get update -q
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
