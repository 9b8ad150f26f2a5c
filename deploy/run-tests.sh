#!/usr/bin/env bash
# Installs what is missing, builds everything and runs the whole test suite with ctest.
# Idempotent; the build goes to ./build (override with PTSIL_BUILD_DIR), the real meshes of the
# quality harness to $PTSIL_MESH_DIR (default: the build's meshes/ folder).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${PTSIL_BUILD_DIR:-$root/build}"
bash "$root/deploy/install-deps.sh"
export PTSIL_MESH_DIR="${PTSIL_MESH_DIR:-$build/meshes}"
bash "$root/deploy/fetch-meshes.sh" "$PTSIL_MESH_DIR"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo
cmake --build "$build" -j "$(nproc)"
ctest --test-dir "$build" --output-on-failure -j "$(nproc)" --timeout 900 | tee "$build/ctest.log"
echo "run-tests: build in $build, test log in $build/ctest.log"
