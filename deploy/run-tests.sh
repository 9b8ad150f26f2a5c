#!/usr/bin/env bash
# Installs what is missing, builds everything and runs the whole test suite with ctest, then every
# fuzz target for $PTSIL_FUZZ_SECONDS (default 60) each (deploy/fuzz.sh; 0 skips them).
#   deploy/run-tests.sh [--sanitize]
# --sanitize: the whole suite (CLI and binary tests included) built with ASan+UBSan in its own
# build dir, ${PTSIL_BUILD_DIR:-./build}-sanitize; any sanitizer report fails its test.
# Idempotent; the build goes to ./build (override with PTSIL_BUILD_DIR), the real meshes of the
# quality harness to $PTSIL_MESH_DIR (default: the build's meshes/ folder).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${PTSIL_BUILD_DIR:-$root/build}"
sanitize=0
for arg in "$@"; do
  case "$arg" in
    --sanitize) sanitize=1 ;;
    *) echo "usage: deploy/run-tests.sh [--sanitize]" >&2; exit 2 ;;
  esac
done
extra=()
if [ "$sanitize" = 1 ]; then
  export PTSIL_MESH_DIR="${PTSIL_MESH_DIR:-$build/meshes}"
  build="$build-sanitize"
  extra=(-DPTSIL_SANITIZE=ON -DPTSIL_BUILD_BENCH=OFF)
  # The servers and clients the tests spawn inherit these.
  export ASAN_OPTIONS="${ASAN_OPTIONS:-abort_on_error=1:detect_leaks=1}"
  export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
fi
bash "$root/deploy/install-deps.sh"
export PTSIL_MESH_DIR="${PTSIL_MESH_DIR:-$build/meshes}"
bash "$root/deploy/fetch-meshes.sh" "$PTSIL_MESH_DIR"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "${extra[@]}"
cmake --build "$build" -j "$(nproc)"
ctest --test-dir "$build" --output-on-failure -j "$(nproc)" --timeout 900 | tee "$build/ctest.log"
echo "run-tests: build in $build, test log in $build/ctest.log"
if [ "$sanitize" = 0 ] && [ "${PTSIL_FUZZ_SECONDS:-60}" != 0 ]; then
  bash "$root/deploy/fuzz.sh" "${PTSIL_FUZZ_SECONDS:-60}" | tee "$build/fuzz.log"
fi
