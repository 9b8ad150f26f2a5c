# Shared by the deploy scripts (sourced, not run): start ptsil-server on a free loopback port,
# wait for a dataset to be READY, stop the server. Expects $client_bin and $server_bin.

# start_server DATA_DIR LOG [ARGS...]: starts the server in the background on 127.0.0.1 with
# port 0 (it binds a free port and logs it), sets server_pid and exports PTSIL_SERVER, and stops
# the server when the calling script exits.
start_server() {
  local data_dir="$1" log="$2"
  shift 2
  "$server_bin" --listen 127.0.0.1:0 --data-dir "$data_dir" --log-level info "$@" >"$log" 2>&1 &
  server_pid=$!
  trap 'stop_server || true' EXIT
  local port=""
  for _ in $(seq 1 300); do
    port="$(sed -n 's/.*listening on .* (port \([0-9]*\)).*/\1/p' "$log" | head -n 1)"
    [ -n "$port" ] && break
    if ! kill -0 "$server_pid" 2>/dev/null; then
      echo "ptsil-server did not start; its log:" >&2
      cat "$log" >&2
      exit 1
    fi
    sleep 0.1
  done
  [ -n "$port" ] || { echo "ptsil-server did not report its port (see $log)" >&2; exit 1; }
  export PTSIL_SERVER="127.0.0.1:$port"
}

# stop_server: SIGTERM and wait; fails if the server exits with a non-zero status.
stop_server() {
  if [ -n "${server_pid:-}" ] && kill -0 "$server_pid" 2>/dev/null; then
    kill -TERM "$server_pid"
    wait "$server_pid" || { echo "ptsil-server exited with status $?" >&2; return 1; }
  fi
}

# dataset_state NAME: READY, PREPROCESSING, ... or nothing if the server does not know NAME.
dataset_state() {
  "$client_bin" info "$1" 2>/dev/null | sed -n "s/^dataset $1: \([A-Z]*\).*/\1/p"
}

# wait_ready NAME: waits up to 10 minutes for NAME to be READY; exits the script otherwise.
wait_ready() {
  local state=""
  for _ in $(seq 1 1200); do
    state="$(dataset_state "$1")"
    [ "$state" = READY ] && return 0
    [ "$state" = FAILED ] && break
    sleep 0.5
  done
  echo "dataset $1 is not READY (state '${state:-unknown}'):" >&2
  "$client_bin" info "$1" >&2 || true
  exit 1
}
