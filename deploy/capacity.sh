#!/usr/bin/env bash
# Capacity of ptsil-server on this machine, measured with `ptsil-client load` (README
# "Capacity"). Builds the two programs, starts a server on a free loopback port with its data
# under ./out/capacity/ (snapshots make re-runs skip preprocessing), makes sure the datasets are
# there (demo is built in; sphere1m, a 10^6-point Fibonacci sphere, and torus1m, 10^6 uniform-
# random points on a torus, are generated and ingested once), then for each dataset climbs a
# ladder of viewer counts at RATE Hz and reports the largest count whose run stays within
# p99 <= P99 ms with no errors, every stream verified and at least 95 % of the asked rate
# answered. Optional steps: server memory per stream (many idle streams) and RSS across viewer
# churn.
#
#   bash deploy/capacity.sh [--datasets demo,sphere1m,torus1m] [--ladder "8 16 32 ..."] [--rate 60]
#                           [--duration 10] [--p99-ms 16] [--memory-streams 0]
#                           [--churn-minutes 0] [--churn-viewers 64]
#
# --ladder "" skips the capacity runs (e.g. to measure only memory or churn).
# Every run's JSON report goes to out/capacity/runs.jsonl; a Markdown table goes to stdout.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${PTSIL_BUILD_DIR:-$root/build}"
out="$root/out/capacity"

datasets="demo,sphere1m,torus1m"
ladder="8 16 24 32 48 64 96 128 160 192 256"
rate=60
duration=10
p99_limit=16
memory_streams=0
churn_minutes=0
churn_viewers=64
while [ $# -gt 0 ]; do
  case "$1" in
    --datasets) datasets="$2"; shift 2 ;;
    --ladder) ladder="$2"; shift 2 ;;
    --rate) rate="$2"; shift 2 ;;
    --duration) duration="$2"; shift 2 ;;
    --p99-ms) p99_limit="$2"; shift 2 ;;
    --memory-streams) memory_streams="$2"; shift 2 ;;
    --churn-minutes) churn_minutes="$2"; shift 2 ;;
    --churn-viewers) churn_viewers="$2"; shift 2 ;;
    *) echo "capacity: unknown option '$1' (see the comment at the top of $0)" >&2; exit 2 ;;
  esac
done

bash "$root/deploy/install-deps.sh"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build "$build" -j "$(nproc)" --target ptsil-server ptsil-client
server_bin="$build/server/ptsil-server"
client_bin="$build/client/ptsil-client"
source "$root/deploy/lib.sh"

mkdir -p "$out"
runs="$out/runs.jsonl"
: >"$runs"
start_server "$out/data" "$out/server.log"
echo "capacity: ptsil-server on $PTSIL_SERVER, $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"

# The 10^6-point dataset: a Fibonacci sphere (near-uniform, deterministic), written once.
if [[ ",$datasets," == *",sphere1m,"* ]] && [ -z "$(dataset_state sphere1m)" ]; then
  sphere="$out/sphere1m.xyz"
  if [ ! -s "$sphere" ]; then
    awk -v n=1000000 'BEGIN {
      g = 3.14159265358979 * (3 - sqrt(5))
      for (i = 0; i < n; i++) {
        z = 1 - (2 * i + 1) / n; r = sqrt(1 - z * z)
        printf "%.9f %.9f %.9f\n", r * cos(g * i), r * sin(g * i), z
      }
    }' >"$sphere"
  fi
  "$client_bin" ingest "$sphere" --name sphere1m
fi

# The uniform-random 10^6-point torus (R = 1, r = 0.35, as ptsil-bench-preprocess's): area-uniform
# by rejection on the tube angle, from a MINSTD generator (exact in awk's doubles, so every awk
# writes the same file).
if [[ ",$datasets," == *",torus1m,"* ]] && [ -z "$(dataset_state torus1m)" ]; then
  torus="$out/torus1m.xyz"
  if [ ! -s "$torus" ]; then
    awk -v n=1000000 'function u() { s = (s * 48271) % 2147483647; return s / 2147483647 }
    BEGIN {
      s = 1; R = 1; r = 0.35; tau = 2 * 3.14159265358979
      for (i = 0; i < n; i++) {
        phi = tau * u()
        do { t = tau * u() } while (u() * (R + r) > R + r * cos(t))
        rho = R + r * cos(t)
        printf "%.9f %.9f %.9f\n", rho * cos(phi), rho * sin(phi), r * sin(t)
      }
    }' >"$torus"
  fi
  "$client_bin" ingest "$torus" --name torus1m
fi

json() {  # json KEY: the value of KEY in the report held in $report (objects whole)
  sed -n -e "s/.*\"$1\": \({[^}]*}\).*/\1/p" -e "t" -e "s/.*\"$1\": \([^,}]*\).*/\1/p" \
    <<<"$report"
}
server_ticks() { awk '{print $14 + $15}' "/proc/$server_pid/stat"; }
server_rss_kib() { awk '/^VmRSS:/ {print $2}' "/proc/$server_pid/status"; }

# run DATASET VIEWERS [extra load flags]: one load run; sets report, ok (1 when within target)
# and prints a table row.
run() {
  local dataset="$1" viewers="$2"
  shift 2
  local t0 t1 cpu_us
  t0="$(server_ticks)"
  report="$("$client_bin" load --dataset "$dataset" --viewers "$viewers" --rate "$rate" \
    --duration "$duration" --json "$@" || true)"
  t1="$(server_ticks)"
  [ -n "$report" ] || { echo "capacity: the load run printed no report" >&2; exit 1; }
  echo "{\"dataset\": \"$dataset\", \"report\": $report}" >>"$runs"
  local answered
  answered="$(json answered)"
  cpu_us="$(awk -v t="$((t1 - t0))" -v a="$answered" -v hz="$(getconf CLK_TCK)" \
    'BEGIN { if (a > 0) printf "%.0f", t / hz * 1e6 / a; else print "-" }')"
  ok="$(awk -v p99="$(json p99_ms)" -v lim="$p99_limit" -v hz="$(json achieved_hz)" -v r="$rate" \
    -v v="$(json verified)" -v e="$(json errors)" \
    'BEGIN { print (p99 <= lim && hz >= 0.95 * r && v == "true" && e == "{}") ? 1 : 0 }')"
  printf "| %s | %s | %.1f | %.2f | %.2f | %.2f | %.1f | %s | %s | %s | %s |\n" "$dataset" \
    "$viewers" "$(json achieved_hz)" "$(json p50_ms)" "$(json p95_ms)" "$(json p99_ms)" \
    "$(json max_ms)" "$(json coalesced)" "$cpu_us" "$(json verified)" \
    "$([ "$ok" = 1 ] && echo yes || echo no)"
}

# Server memory per stream, before any other run so the heap holds little freed stream state:
# N streams at 1 Hz, then N more; the RSS step between the two plateaus over N is the cost of
# one more stream (free memory the heap already held is mostly taken by the first N).
if [ "$memory_streams" -gt 0 ]; then
  dataset="${datasets%%,*}"
  wait_ready "$dataset"
  "$client_bin" load --dataset "$dataset" --viewers "$memory_streams" --channels 8 --rate 1 \
    --duration 40 --json >"$out/memory-1.json" &
  first_pid=$!
  sleep 15
  rss1="$(server_rss_kib)"
  "$client_bin" load --dataset "$dataset" --viewers "$memory_streams" --channels 8 --rate 1 \
    --duration 20 --json >"$out/memory-2.json" &
  second_pid=$!
  sleep 15
  rss2="$(server_rss_kib)"
  wait "$first_pid" "$second_pid" || true
  for f in "$out/memory-1.json" "$out/memory-2.json"; do
    report="$(cat "$f")"
    echo "{\"dataset\": \"$dataset\", \"memory_report\": $report}" >>"$runs"
    [ "$(json verified)" = true ] || echo "capacity: a memory run did not verify: $report" >&2
  done
  set_kib="$(awk -v s="$(json mean_set_size)" 'BEGIN { printf "%.1f", s * 4 / 1024 }')"
  awk -v a="$rss1" -v b="$rss2" -v n="$memory_streams" -v s="$set_kib" 'BEGIN {
    per = (b - a) / n
    printf "capacity: server RSS with %d streams %d KiB, with %d streams %d KiB: %.1f KiB per " \
           "stream, of which the silhouette set (%.1f KiB on average) leaves %.1f KiB\n",
           n, a, 2 * n, b, per, s, per - s }'
fi

if [ -n "${ladder// /}" ]; then
  declare -A capacity
  echo
  echo "| dataset | viewers | achieved Hz | p50 ms | p95 ms | p99 ms | max ms | coalesced | server CPU µs/update | verified | within target |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|"
  for dataset in ${datasets//,/ }; do
    wait_ready "$dataset"
    best=0
    last_fail=""
    for v in $ladder; do
      run "$dataset" "$v"
      if [ "$ok" = 1 ]; then best="$v"; else last_fail="$v"; break; fi
    done
    # Bisect between the last count within target and the first beyond it, to a step of 4.
    if [ -n "$last_fail" ]; then
      lo="$best" hi="$last_fail"
      while [ $((hi - lo)) -gt 4 ]; do
        mid=$(((lo + hi) / 2))
        run "$dataset" "$mid"
        if [ "$ok" = 1 ]; then lo="$mid"; else hi="$mid"; fi
      done
      best="$lo"
    fi
    capacity[$dataset]="$best"
  done
  echo
  for dataset in ${datasets//,/ }; do
    echo "capacity: $dataset holds ${capacity[$dataset]} viewers at $rate Hz within p99 <= $p99_limit ms"
  done
fi

# RSS across churn: streams open and close for M minutes; RSS sampled every 10 s.
if [ "$churn_minutes" -gt 0 ]; then
  dataset="${datasets%%,*}"
  wait_ready "$dataset"
  samples="$out/churn-rss.tsv"
  echo -e "seconds\trss_kib" >"$samples"
  "$client_bin" load --dataset "$dataset" --viewers "$churn_viewers" --rate "$rate" \
    --duration "$((churn_minutes * 60))" --churn 5 --json >"$out/churn.json" &
  load_pid=$!
  t=0
  while kill -0 "$load_pid" 2>/dev/null; do
    echo -e "$t\t$(server_rss_kib)" >>"$samples"
    sleep 10
    t=$((t + 10))
  done
  wait "$load_pid" || true
  report="$(cat "$out/churn.json")"
  echo "{\"dataset\": \"$dataset\", \"churn_report\": $report}" >>"$runs"
  # After a one-minute warm-up: the spread of RSS relative to its first sample.
  awk -F'\t' 'NR > 1 && $1 >= 60 { if (!n++) first = $2; if ($2 > max) max = $2; last = $2 }
    END { if (n) printf "capacity: churn RSS from 60 s: first %d KiB, max %d KiB (+%.1f %%), " \
          "last %d KiB (%+.1f %%), %d samples\n", first, max, 100 * (max - first) / first, last,
          100 * (last - first) / first, n }' "$samples"
  echo "capacity: churn run: streams $(json streams), verified $(json verified), errors $(json errors), p99 $(json p99_ms) ms"
fi

stop_server
trap - EXIT
echo "capacity: reports in $runs"
