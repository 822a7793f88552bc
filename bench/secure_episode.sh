#!/usr/bin/env bash
# The time cost of DDS Security on whole episodes: the same `uniwm navigate --remote` episodes
# through the tokenizer, backbone and memory nodes, plain (BASE profiles) and secure
# (deploy/security/make_security.sh over the same BASE), in alternation, ROUNDS times each.
# Each run must give the episodes of the in-process run; prints each run's seconds and the
# medians, and the machine's peak (AES-256-GCM throughput from `openssl speed`) in the same run.
#   bench/secure_episode.sh [--rounds N] [--episodes N] [--base PROFILES.xml] [--out DIR]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${UNIWM_BUILD_DIR:-$root/build}"
rounds=3 episodes=3 base="$root/deploy/fastdds/loopback.xml" out="$build/secure-episode" domain=71
while [ $# -gt 0 ]; do
  case "$1" in
    --rounds) rounds="$2"; shift 2 ;;
    --episodes) episodes="$2"; shift 2 ;;
    --base) base="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    *) echo "secure_episode.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
model="$root/models/default" nodes="$build/components" cli="$build/cli/uniwm"
export OMP_WAIT_POLICY=PASSIVE
rm -rf "$out"; mkdir -p "$out"
"$root/deploy/security/make_security.sh" "$out/security" --base "$base" > "$out/make_security.log"
"$cli" sim generate --style office --trajectories "$episodes" --seed 5 --out "$out/data" > /dev/null
args=(--model "$model" --data "$out/data" --max-episodes "$episodes" --max-steps 8 --memory intra+cross --closed-loop false
      --image-episodes 0 --test-fraction 1)
"$cli" navigate "${args[@]}" --out "$out/reference" --threads 1 > /dev/null
strip() { python3 -c 'import json,sys
for l in open(sys.argv[1]):
    j = json.loads(l); j.pop("step_seconds", None); print(json.dumps(j, sort_keys=True))' "$1"; }
want="$(strip "$out/reference/trajectories.jsonl")"

pids=()
stop_nodes() { for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done; for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done; pids=(); }
trap stop_nodes EXIT
profile_of() {  # mode principal
  if [ "$1" = plain ]; then echo "$base"; else echo "$out/security/$2/profiles.xml"; fi
}
start_nodes() {  # mode
  local n extra
  for n in tokenizer backbone memory; do
    extra=()
    [ $n = backbone ] && extra=(--threads 1)
    [ $n = memory ] && extra=(--log "$out/run/memory-bank.log")
    "$nodes/uniwm-$n" --model "$model" --domain "$domain" --profiles "$(profile_of "$1" $n)" "${extra[@]}" > "$out/run/$n.log" 2>&1 &
    pids+=($!)
  done
  for n in tokenizer backbone memory; do
    for _ in $(seq 300); do grep -q serving "$out/run/$n.log" && break; sleep 0.1; done
    grep -q serving "$out/run/$n.log" || { echo "secure_episode: uniwm-$n did not start ($1):" >&2; tail -3 "$out/run/$n.log" >&2; exit 1; }
  done
}
run_once() {  # mode -> seconds
  rm -rf "$out/run"; mkdir -p "$out/run"
  start_nodes "$1"
  local t0 t1
  t0=$(date +%s.%N)
  "$cli" navigate --remote --discovery-timeout 30 "${args[@]}" --out "$out/run/nav" --domain "$domain" \
    --profiles "$(profile_of "$1" planner)" > "$out/run/navigate.log" 2>&1 ||
    { echo "secure_episode: the $1 run failed:" >&2; tail -5 "$out/run/navigate.log" >&2; exit 1; }
  t1=$(date +%s.%N)
  [ "$(strip "$out/run/nav/trajectories.jsonl")" = "$want" ] || { echo "secure_episode: the $1 episodes differ from the in-process run" >&2; exit 1; }
  stop_nodes
  fastdds shm clean > /dev/null 2>&1 || true
  awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.2f", b - a }'
}

echo "machine peak: $(openssl speed -evp aes-256-gcm -seconds 1 -bytes 16384 2>/dev/null | awk '/^AES-256-GCM/ { v = $2; sub(/k$/, "", v); printf "%.2f GB/s AES-256-GCM (openssl speed, 1 core, 16 KiB blocks)", v * 1000 / 1e9 }')"
plain=() secure=()
for r in $(seq "$rounds"); do
  p=$(run_once plain); s=$(run_once secure)
  plain+=("$p") secure+=("$s")
  echo "round $r: plain $p s, secure $s s"
done
median() { printf '%s\n' "$@" | sort -n | awk '{ a[NR] = $1 } END { print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2 }'; }
mp=$(median "${plain[@]}") ms=$(median "${secure[@]}")
echo "median of $rounds: plain $mp s, secure $ms s ($(awk -v p="$mp" -v s="$ms" 'BEGIN { printf "%+.1f %%", 100 * (s - p) / p }')); $episodes episodes of 8 steps, base $(basename "$base")"
