#!/usr/bin/env bash
# The README's main-job command: installs what is missing, builds ptsil-server and ptsil-client,
# starts the server with its built-in demo dataset on a free loopback port (data under ./out/),
# waits until demo is READY, streams the orbit in deploy/views/orbit.txt with
# `ptsil-client --stream-views ... --arcs`, exports the demo's umbrellas as a PLY, prints a
# summary, renders pictures and exports lines of one view, stops the server and prints where the
# outputs went. The server also serves the web viewer (--http-listen 127.0.0.1:8080, or a free
# port if 8080 is taken) and prints its URL; on a terminal it keeps serving until Enter.
# Idempotent: every run rebuilds incrementally and overwrites ./out/demo-*.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${PTSIL_BUILD_DIR:-$root/build}"
out="$root/out"
views="$root/deploy/views/orbit.txt"

bash "$root/deploy/install-deps.sh"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo
cmake --build "$build" -j "$(nproc)" --target ptsil-server ptsil-client
server_bin="$build/server/ptsil-server"
client_bin="$build/client/ptsil-client"

mkdir -p "$out"
log="$out/demo-server.log"
stream="$out/demo-stream.jsonl"
ply="$out/demo.ply"
rm -f "$log" "$stream" "$ply"

source "$root/deploy/lib.sh"
# The web viewer on 127.0.0.1:8080, or on a free port when 8080 is taken.
http_port=8080
if (exec 3<>/dev/tcp/127.0.0.1/8080) 2>/dev/null; then http_port=0; fi
start_server "$out/demo-data" "$log" --http-listen "127.0.0.1:$http_port"
viewer_url="$(sed -n 's/.*web viewer on \(http:[^ ]*\) .*/\1/p' "$log" | head -n 1)"
echo "demo: ptsil-server listening on $PTSIL_SERVER (log: $log)"
echo "demo: web viewer at ${viewer_url:-(not started, see $log)}"
echo "demo: waiting for the demo dataset to be READY..."
wait_ready demo
"$client_bin" info demo

"$client_bin" --stream-views "$views" --dataset demo --arcs --out "$stream"
"$client_bin" export demo --out "$ply" --faces

# Summary from the JSONL: views, mean silhouette size, client latency p50/p99, server time p50.
summary() {
  sed -n 's/.*"size": \([0-9]*\), "latency_ms": \([0-9.e+-]*\), "server_ms": \([0-9.e+-]*\).*/\1 \2 \3/p' \
    "$stream" >"$out/.demo-columns"
  local n mean p50 p99 s50
  n="$(wc -l <"$out/.demo-columns")"
  mean="$(awk '{s += $1} END {if (NR) printf "%.1f", s / NR}' "$out/.demo-columns")"
  pct() {  # pct COLUMN FRACTION: nearest-rank percentile
    cut -d' ' -f"$1" "$out/.demo-columns" | sort -g |
      awk -v f="$2" '{v[NR] = $1} END {i = int(f * NR + 0.999999); if (i < 1) i = 1; print v[i]}'
  }
  p50="$(pct 2 0.50)"; p99="$(pct 2 0.99)"; s50="$(pct 3 0.50)"
  rm -f "$out/.demo-columns"
  echo
  echo "demo summary"
  echo "  views streamed        $n"
  echo "  mean silhouette size  $mean points"
  echo "  latency p50 / p99     $p50 / $p99 ms (client round trip)"
  echo "  server time p50       $s50 ms"
}
summary

# Pictures from one orbit view (its fov widened to 50° to fit the whole solid): the paper's
# Figure 12 layout (normal thresholding left, SGS right) and an SGS picture with every layer; the
# boundary, sharp-feature and silhouette lines of that view as a PLY for MeshLab / CloudCompare.
picture_view="$(grep -v '^#' "$views" | sed -n '10p' | awk '{$10 = 50; print}')"
compare_png="$out/demo-compare.png"
sgs_png="$out/demo-sgs.png"
lines_ply="$out/demo-lines.ply"
echo
"$client_bin" render --dataset demo --view "$picture_view" --compare --size 1000x460 \
  --out "$compare_png"
"$client_bin" render --dataset demo --view "$picture_view" --size 640x520 --out "$sgs_png"
"$client_bin" export demo --lines "$lines_ply" --view "$picture_view"

if [ -t 0 ] && [ -t 1 ] && [ "${CI:-}" != "true" ]; then
  echo
  echo "demo: open $viewer_url and orbit the demo; press Enter to stop the server"
  read -r _ || true
fi
stop_server
trap - EXIT
echo
echo "demo: outputs"
echo "  $compare_png  normal thresholding (left) vs SGS (right), one orbit view"
echo "  $sgs_png      SGS silhouette, consensus arcs, boundary and features"
echo "  $lines_ply    boundary, sharp-feature and silhouette lines (PLY edges)"
echo "  $stream   one JSON object per view (deltas, arcs, latency)"
echo "  $ply             the demo cloud with normals, boundary, feature, umbrella triangles"
echo "  $log      the server log"
echo "  $viewer_url  the web viewer (served while the demo ran)"
