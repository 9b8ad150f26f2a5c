#!/usr/bin/env bash
# A local cluster on 127.0.0.1: N ptsil-server replicas sharing one snapshot store (--store)
# behind HAProxy (deploy/cluster/haproxy.cfg.in: consistent hash on x-ptsil-dataset).
#
#   deploy/cluster.sh up N [--port P] [--store DIR] [-- SERVER_ARGS...]
#       starts N replicas (free ports) and the balancer on 127.0.0.1:P (default: the first free
#       port from 50050), waits until every replica serves, prints "front 127.0.0.1:P".
#       DIR defaults to $run/store; SERVER_ARGS go to every replica (e.g. --no-demo,
#       --auth-tokens FILE).
#   deploy/cluster.sh start I     starts replica I (1..N) again, on its port, if it is not running
#   deploy/cluster.sh status      prints each process, its pid and whether it runs
#   deploy/cluster.sh down        stops exactly what `up` and `start` started (by their pids)
#
# State (pids, ports, logs, the balancer's config) lives in $PTSIL_CLUSTER_DIR, default
# ./out/cluster. Binaries: $PTSIL_SERVER_BINARY, else $PTSIL_BUILD_DIR/server/ptsil-server
# (default ./build), built first if missing; haproxy from deploy/install-deps.sh.
set -Eeuo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
run="${PTSIL_CLUSTER_DIR:-$root/out/cluster}"
build="${PTSIL_BUILD_DIR:-$root/build}"
server_bin="${PTSIL_SERVER_BINARY:-$build/server/ptsil-server}"

usage() {
  sed -n '5,14p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//' >&2
  exit 2
}
starting=0  # set while `up` runs: a failure then stops what it started
die() {
  echo "cluster: $*" >&2
  if [ "$starting" = 1 ]; then starting=0; cmd_down >&2; fi
  exit 1
}

running() { [ -n "${1:-}" ] && kill -0 "$1" 2>/dev/null; }

# pid_of NAME: the pid recorded for NAME (replica-I or haproxy), or nothing.
pid_of() { cat "$run/$1.pid" 2>/dev/null || true; }

# port_free PORT: nothing accepts connections on 127.0.0.1:PORT.
port_free() { ! (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }

# start_replica I PORT: starts replica I listening on 127.0.0.1:PORT (0 = a free one), records
# its pid and, once it logged it, its port.
start_replica() {
  local i="$1" port="$2" log="$run/replica-$1.log"
  local args=()
  mapfile -t args <"$run/server-args"
  : >>"$log"
  "$server_bin" --listen "127.0.0.1:$port" --store "$(cat "$run/store-path")" "${args[@]}" \
    >>"$log" 2>&1 &
  local pid=$!
  echo "$pid" >"$run/replica-$i.pid"
  local logged=""
  for _ in $(seq 1 300); do
    logged="$(sed -n 's/.*listening on .* (port \([0-9]*\)).*/\1/p' "$log" | tail -n 1)"
    if [ -n "$logged" ] && { [ "$port" = 0 ] || [ "$logged" = "$port" ]; }; then break; fi
    logged=""
    running "$pid" || die "replica $i did not start (see $log): $(tail -n 3 "$log")"
    sleep 0.05
  done
  [ -n "$logged" ] || die "replica $i did not report its port (see $log)"
  echo "$logged" >"$run/replica-$i.port"
}

cmd_up() {
  [ $# -ge 1 ] || usage
  local n="$1" port="" store=""
  shift
  [[ "$n" =~ ^[1-9][0-9]?$ ]] || die "N must be a number of replicas in [1, 99], got '$n'"
  while [ $# -gt 0 ]; do
    case "$1" in
      --port) [ $# -ge 2 ] || usage; port="$2"; shift 2 ;;
      --store) [ $# -ge 2 ] || usage; store="$2"; shift 2 ;;
      --) shift; break ;;
      *) die "unknown option '$1' (see deploy/cluster.sh --help)" ;;
    esac
  done
  if [ -n "$port" ] && ! [[ "$port" =~ ^[0-9]+$ && "$port" -ge 1 && "$port" -le 65535 ]]; then
    die "--port must be a TCP port in [1, 65535], got '$port'"
  fi
  for f in "$run"/*.pid; do
    [ -e "$f" ] || continue
    running "$(cat "$f")" && die "a cluster already runs from $run (deploy/cluster.sh down first)"
  done
  command -v haproxy >/dev/null || die "haproxy is not installed (bash deploy/install-deps.sh)"
  if [ ! -x "$server_bin" ]; then
    cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
    cmake --build "$build" -j "$(nproc)" --target ptsil-server
  fi
  mkdir -p "$run"
  rm -f "$run"/*.pid "$run"/*.port "$run"/*.log
  store="${store:-$run/store}"
  mkdir -p "$store"
  (cd "$store" && pwd) >"$run/store-path"
  printf '%s\n' "$@" >"$run/server-args"
  [ $# -gt 0 ] || : >"$run/server-args"
  echo "$n" >"$run/replicas"
  starting=1
  trap 'die "up failed at line $LINENO"' ERR

  for i in $(seq 1 "$n"); do start_replica "$i" 0; done

  if [ -z "$port" ]; then
    port=50050
    while ! port_free "$port"; do port=$((port + 1)); done
  fi
  port_free "$port" || die "port $port on 127.0.0.1 is in use"
  local servers=""
  for i in $(seq 1 "$n"); do
    servers+="    server replica-$i 127.0.0.1:$(cat "$run/replica-$i.port")"$'\n'
  done
  awk -v front="$port" -v dir="$run" -v servers="$servers" '
    { gsub(/@FRONT@/, front); gsub(/@DIR@/, dir) }
    /^@SERVERS@$/ { printf "%s", servers; next }
    { print }' "$root/deploy/cluster/haproxy.cfg.in" >"$run/haproxy.cfg"
  haproxy -c -q -f "$run/haproxy.cfg" || die "haproxy rejects $run/haproxy.cfg"
  haproxy -db -f "$run/haproxy.cfg" >"$run/haproxy.log" 2>&1 &
  echo $! >"$run/haproxy.pid"
  for _ in $(seq 1 100); do
    port_free "$port" || break
    running "$(pid_of haproxy)" || die "haproxy did not start: $(cat "$run/haproxy.log")"
    sleep 0.05
  done
  port_free "$port" && die "haproxy does not accept connections on 127.0.0.1:$port"
  echo "$port" >"$run/front.port"
  trap - ERR
  starting=0
  echo "cluster: $n replica(s) sharing $(cat "$run/store-path"), logs in $run"
  echo "front 127.0.0.1:$port"
}

cmd_start() {
  [ $# -eq 1 ] || usage
  local i="$1"
  [ -f "$run/replica-$i.port" ] || die "no replica $i in $run"
  running "$(pid_of "replica-$i")" && die "replica $i runs already (pid $(pid_of "replica-$i"))"
  start_replica "$i" "$(cat "$run/replica-$i.port")"
  echo "cluster: replica $i started again on 127.0.0.1:$(cat "$run/replica-$i.port")"
}

cmd_status() {
  local any=0
  for f in "$run"/*.pid; do
    [ -e "$f" ] || continue
    any=1
    local name pid
    name="$(basename "$f" .pid)"
    pid="$(cat "$f")"
    if running "$pid"; then echo "$name pid $pid running"; else echo "$name pid $pid stopped"; fi
  done
  [ "$any" = 1 ] || echo "cluster: nothing started from $run"
  [ -f "$run/front.port" ] && echo "front 127.0.0.1:$(cat "$run/front.port")"
  return 0
}

# SIGTERM to each recorded pid (the replicas drain), SIGKILL after 10 s; only pids we started.
cmd_down() {
  local pids=()
  for f in "$run"/haproxy.pid "$run"/replica-*.pid; do
    [ -e "$f" ] || continue
    local pid
    pid="$(cat "$f")"
    if running "$pid"; then
      kill -TERM "$pid" 2>/dev/null || true
      pids+=("$pid")
    fi
    rm -f "$f"
  done
  for _ in $(seq 1 200); do
    local alive=0
    for pid in "${pids[@]}"; do running "$pid" && alive=1; done
    [ "$alive" = 0 ] && break
    sleep 0.05
  done
  for pid in "${pids[@]}"; do running "$pid" && kill -KILL "$pid" 2>/dev/null || true; done
  rm -f "$run/front.port"
  echo "cluster: stopped ${#pids[@]} process(es)"
}

case "${1:-}" in
  up) shift; cmd_up "$@" ;;
  start) shift; cmd_start "$@" ;;
  status) shift; cmd_status ;;
  down) shift; cmd_down ;;
  -h|--help|"") usage ;;
  *) die "unknown command '$1' (up, start, status, down)" ;;
esac
