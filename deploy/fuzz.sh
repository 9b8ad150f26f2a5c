#!/usr/bin/env bash
# Builds the libFuzzer targets (fuzz/, clang with ASan+UBSan) and runs each for SECONDS (default
# 60), all in parallel, one per core, starting from the committed seed corpus fuzz/corpus/NAME.
#   deploy/fuzz.sh [SECONDS] [TARGET...]   e.g. deploy/fuzz.sh 3600 fuzz_ply fuzz_snapshot
# The build goes to ${PTSIL_BUILD_DIR:-./build}-fuzz; what a run finds (the grown corpus, crashing
# inputs, logs) to corpus/, artifacts/ and logs/ there. Exits non-zero if any target crashed,
# leaked or timed out; replay an input with `build-fuzz/fuzz/NAME ARTIFACT`.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${PTSIL_BUILD_DIR:-$root/build}-fuzz"
seconds="${1:-60}"
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(fuzz_ply fuzz_xyz fuzz_off fuzz_views fuzz_snapshot fuzz_ingest)

bash "$root/deploy/install-deps.sh"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_COMPILER=clang++ -DPTSIL_FUZZ=ON -DPTSIL_BUILD_TESTS=OFF -DPTSIL_BUILD_BENCH=OFF >/dev/null
cmake --build "$build" --target "${targets[@]}" -j "$(nproc)"

mkdir -p "$build/corpus" "$build/artifacts" "$build/logs"
run_one() {
  local name="$1" seeds="$root/fuzz/corpus/${1#fuzz_}"
  mkdir -p "$build/corpus/$name"
  if "$build/fuzz/$name" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
      -max_len=65536 -print_final_stats=1 -artifact_prefix="$build/artifacts/$name-" \
      "$build/corpus/$name" "$seeds" >"$build/logs/$name.log" 2>&1; then
    echo "fuzz: $name ok, $(grep -m1 -o 'stat::number_of_executed_units: *[0-9]*' \
      "$build/logs/$name.log" | grep -o '[0-9]*$') runs in ${seconds} s"
  else
    echo "fuzz: $name FAILED, see $build/logs/$name.log and $build/artifacts/" >&2
    grep -m5 -E 'ERROR|SUMMARY|Test unit written' "$build/logs/$name.log" >&2 || true
    return 1
  fi
}
export -f run_one
export build root seconds
printf '%s\n' "${targets[@]}" | xargs -P "$(nproc)" -I{} bash -c 'run_one {}'
echo "fuzz: ${#targets[@]} targets, ${seconds} s each; corpora in $build/corpus, logs in $build/logs"
