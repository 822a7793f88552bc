#!/usr/bin/env bash
# Starts the UniWM nodes on this host, or stops them cleanly.
#   deploy/launch.sh start [--model DIR] [--domain N] [--profiles FILE] [--run-dir DIR] [--threads N]
#   deploy/launch.sh stop  [--run-dir DIR]
# start launches uniwm-tokenizer, uniwm-backbone, uniwm-memory (its durable log in RUN_DIR),
# uniwm-logger (RUN_DIR/recording/uniwm.mcap), uniwm-gateway (RUN_DIR/octomaps; navigation
# requests from outside clients, `uniwm request`) and uniwm-planner --serve, waits until
# each one serves, and records their pids in RUN_DIR/pids. stop sends SIGTERM, waits, and
# removes shared-memory files that killed processes may have left.
# On several machines run the same nodes by hand with deploy/fastdds/multi_host.xml (see README).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${UNIWM_BUILD_DIR:-$root/build}"
command="${1:-}"
shift || true
model="$root/models/default"
domain=0
profiles="$root/deploy/fastdds/one_host.xml"
run_dir="$build/run"
threads=2
while [ $# -gt 0 ]; do
  case "$1" in
    --model) model="$2"; shift 2 ;;
    --domain) domain="$2"; shift 2 ;;
    --profiles) profiles="$2"; shift 2 ;;
    --run-dir) run_dir="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    *) echo "launch.sh: unknown option $1" >&2; exit 2 ;;
  esac
done

stop_all() {
  [ -f "$run_dir/pids" ] || return 0
  while read -r pid name; do
    kill -TERM "$pid" 2>/dev/null || true
  done < "$run_dir/pids"
  for _ in $(seq 50); do
    alive=0
    while read -r pid name; do kill -0 "$pid" 2>/dev/null && alive=1; done < "$run_dir/pids"
    [ "$alive" = 0 ] && break
    sleep 0.1
  done
  while read -r pid name; do
    if kill -0 "$pid" 2>/dev/null; then echo "launch.sh: $name did not stop, killing it" >&2; kill -KILL "$pid" 2>/dev/null || true; fi
  done < "$run_dir/pids"
  rm -f "$run_dir/pids"
  command -v fastdds >/dev/null && fastdds shm clean >/dev/null 2>&1 || true
  echo "launch.sh: stopped"
}

case "$command" in
  start)
    mkdir -p "$run_dir"
    stop_all
    nodes="$build/components"
    # OpenMP's default wait (spin briefly, then sleep) unless the caller sets OMP_WAIT_POLICY:
    # PASSIVE costs the backbone about 30% (measured), ACTIVE starves nodes that share its cores.
    common=(--domain "$domain" --profiles "$profiles")
    start_node() {
      local name="$1"; shift
      "$nodes/$name" "$@" "${common[@]}" > "$run_dir/$name.log" 2>&1 &
      echo "$! $name" >> "$run_dir/pids"
      for _ in $(seq 400); do
        grep -q serving "$run_dir/$name.log" 2>/dev/null && return 0
        kill -0 "$!" 2>/dev/null || { echo "launch.sh: $name exited:" >&2; cat "$run_dir/$name.log" >&2; stop_all; exit 1; }
        sleep 0.1
      done
      echo "launch.sh: $name did not start within 40 s" >&2; stop_all; exit 1
    }
    start_node uniwm-logger --out "$run_dir/recording"
    start_node uniwm-gateway --out "$run_dir/octomaps"
    # The servers answer once the logger hears their answers, so that the recording misses none.
    start_node uniwm-tokenizer --model "$model" --wait-recorders 1
    start_node uniwm-backbone --model "$model" --threads "$threads" --wait-recorders 1
    start_node uniwm-memory --model "$model" --log "$run_dir/memory.log" --wait-recorders 1
    start_node uniwm-planner --serve --model "$model"
    echo "launch.sh: 6 nodes serving on domain $domain (logs and pids in $run_dir)"
    ;;
  stop) stop_all ;;
  *) echo "usage: deploy/launch.sh start|stop [options]" >&2; exit 2 ;;
esac
