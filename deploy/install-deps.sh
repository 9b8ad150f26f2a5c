#!/usr/bin/env bash
# Installs every Debian 12 package ptsil needs to build, test and run, then the web viewer's npm
# packages (client/web, `npm ci` from the committed package-lock.json).
# Idempotent: packages already installed are skipped, apt-get update runs only when something is
# missing, and npm ci only when package-lock.json changed since the last one. Must run as root
# (or via sudo).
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
  libboost-dev zlib1g-dev  # the web endpoint: Boost.Beast HTTP/WebSocket, gzip
  chromium               # headless browser for the viewer's tests (ctest label browser)
  haproxy                # the gRPC balancer of deploy/cluster.sh (consistent hash on a header)
  python3-yaml           # the deploy check: Kubernetes manifests parse (tests/deploy)
)
# Node.js and npm build the viewer; a machine that has them (any origin) keeps its own.
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
  PACKAGES+=(nodejs npm)
fi
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

# npm ci in client/web unless node_modules matches package-lock.json already.
npm_ci() {
  local web="$root/client/web"
  if [ -f "$web/node_modules/.package-lock.json" ] &&
     [ "$web/node_modules/.package-lock.json" -nt "$web/package-lock.json" ]; then
    echo "install-deps: client/web node_modules up to date"
    return
  fi
  echo "install-deps: npm ci in client/web"
  (cd "$web" && npm ci --no-audit --no-fund)
}

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} packages already installed"
  npm_ci
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install-deps: installing ${missing[*]}"
$SUDO apt-get update -q
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
npm_ci
echo "install-deps: done"
