#!/usr/bin/env bash
# Installs every Debian 12 package ptsil needs to build, test and run.
# Idempotent: packages already installed are skipped, and apt-get update runs
# only when something is missing. Must run as root (or via sudo).
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build pkg-config git clang-format
  libeigen3-dev          # dense linear algebra (core)
  libnanoflann-dev       # k-d tree for kNN (core, private)
  libspdlog-dev          # logging (server, client)
  prometheus-cpp-dev     # the server's /metrics (--metrics-listen)
  libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc  # wire
  libgtest-dev libgmock-dev  # tests
  libbenchmark-dev       # benchmarks
  libcairo2-dev          # PNG/SVG pictures (client render)
  openssl                # test certificates for the TLS tests
  clang libclang-rt-dev  # libFuzzer and the sanitizer runtimes (deploy/fuzz.sh)
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages already installed"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install-deps: installing ${missing[*]}"
$SUDO apt-get update -q
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
echo "install-deps: done"
