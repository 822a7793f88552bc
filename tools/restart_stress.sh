#!/usr/bin/env bash
# Kill/restart campaign against `uniwm navigate --remote`: while the planner runs its episodes
# through uniwm-backbone, uniwm-memory and uniwm-tokenizer (shared memory on, as in
# deploy/fastdds/loopback.xml), a schedule SIGKILLs one of them at random every MIN-MAX seconds
# (default 1-3)
# and restarts it after a random pause. A round passes when navigate exits 0 with the episodes
# of the in-process run; it stalls when navigate has not finished within --round-timeout.
#   tools/restart_stress.sh [--rounds N] [--seed S] [--kill-every MIN MAX] [--pause MIN MAX]
#                           [--first-kill MIN MAX] [--kills-per-round N] [--victims "memory backbone ..."]
#                           [--all-nodes] [--episodes N] [--profiles FILE] [--domain D] [--out DIR]
#                           [--round-timeout S]
# --all-nodes also starts uniwm-logger, uniwm-gateway and uniwm-planner --serve, as deploy/launch.sh does. The smallest
# reproduction of the Fast DDS 2.9 port-reuse stall (components/common/shm_ports.h):
#   --victims memory --first-kill 0.3 0.5 --pause 2.8 2.8 --kills-per-round 1
# Prints one line per round and a summary; exit 1 if any round failed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${UNIWM_BUILD_DIR:-$root/build}"
rounds=5 seed=1 episodes=8 kill_min=1 kill_max=3 pause_min=0.3 pause_max=3 domain=77 round_timeout=150
first_min="" first_max="" max_kills=1000000 victims="tokenizer backbone memory" all_nodes=0
profiles="$root/deploy/fastdds/loopback.xml" out="$build/restart-stress"
while [ $# -gt 0 ]; do
  case "$1" in
    --rounds) rounds="$2"; shift 2 ;;
    --seed) seed="$2"; shift 2 ;;
    --episodes) episodes="$2"; shift 2 ;;
    --kill-every) kill_min="$2"; kill_max="$3"; shift 3 ;;
    --pause) pause_min="$2"; pause_max="$3"; shift 3 ;;
    --first-kill) first_min="$2"; first_max="$3"; shift 3 ;;
    --kills-per-round) max_kills="$2"; shift 2 ;;
    --victims) victims="$2"; shift 2 ;;
    --all-nodes) all_nodes=1; shift ;;
    --profiles) profiles="$2"; shift 2 ;;
    --domain) domain="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --round-timeout) round_timeout="$2"; shift 2 ;;
    *) echo "restart_stress.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
model="$root/models/default" nodes="$build/components" cli="$build/cli/uniwm"
export OMP_WAIT_POLICY=PASSIVE
RANDOM=$seed
uniform() { awk -v a="$1" -v b="$2" -v r="$RANDOM" 'BEGIN { printf "%.2f", a + (b - a) * r / 32767 }'; }

mkdir -p "$out"
data="$out/office-$episodes"
[ -d "$data" ] || "$cli" sim generate --style office --trajectories "$episodes" --seed 5 --out "$data" > /dev/null
args=(--model "$model" --data "$data" --max-episodes "$episodes" --max-steps 8 --memory intra+cross --closed-loop false
      --image-episodes 1 --test-fraction 1)
[ -f "$out/reference-$episodes/trajectories.jsonl" ] || "$cli" navigate "${args[@]}" --out "$out/reference-$episodes" --threads 1 > /dev/null
strip() { python3 -c 'import json,sys
for l in open(sys.argv[1]):
    j = json.loads(l); j.pop("step_seconds", None); print(json.dumps(j, sort_keys=True))' "$1"; }
want="$(strip "$out/reference-$episodes/trajectories.jsonl")"

declare -A pid
start() {  # name
  local extra=()
  [ "$1" = memory ] && extra=(--log "$out/round/memory-bank.log")
  [ "$1" = backbone ] && extra=(--threads 1)
  [ "$1" = logger ] && extra=(--out "$out/round/recording")
  [ "$1" = gateway ] && extra=(--out "$out/round/octomaps")
  [ "$1" = planner ] && extra=(--serve)
  local with_model=(--model "$model")
  case "$1" in logger|gateway) with_model=() ;; esac
  "$nodes/uniwm-$1" "${with_model[@]}" --domain "$domain" --profiles "$profiles" "${extra[@]}" >> "$out/round/$1.out" 2>&1 &
  pid[$1]=$!
}
stop_all() { for n in "${!pid[@]}"; do kill -KILL "${pid[$n]}" 2>/dev/null || true; wait "${pid[$n]}" 2>/dev/null || true; done; }
trap stop_all EXIT

passed=0 stalled=0 wrong=0 kills=0
for round in $(seq "$rounds"); do
  rm -rf "$out/round"; mkdir -p "$out/round"
  nodes_now=(tokenizer backbone memory)
  [ "$all_nodes" = 1 ] && nodes_now=(logger gateway tokenizer backbone memory planner)
  for n in "${nodes_now[@]}"; do start $n; done
  for n in "${nodes_now[@]}"; do
    for _ in $(seq 200); do grep -q serving "$out/round/$n.out" 2>/dev/null && break; sleep 0.1; done
  done
  "$cli" navigate --remote --discovery-timeout 20 --resend-after 3 "${args[@]}" --out "$out/round/nav" \
    --domain "$domain" --profiles "$profiles" > "$out/round/navigate.log" 2>&1 &
  nav=$!
  began=$SECONDS round_kills=0
  next=$(uniform "$kill_min" "$kill_max")
  [ -n "$first_min" ] && next=$(uniform "$first_min" "$first_max")
  read -r -a pool <<< "$victims"
  while kill -0 $nav 2>/dev/null && [ $((SECONDS - began)) -lt "$round_timeout" ]; do
    sleep "$next"
    kill -0 $nav 2>/dev/null || break
    [ "$round_kills" -ge "$max_kills" ] && continue
    victim=${pool[$((RANDOM % ${#pool[@]}))]}
    kill -KILL "${pid[$victim]}" 2>/dev/null || true
    wait "${pid[$victim]}" 2>/dev/null || true
    sleep "$(uniform "$pause_min" "$pause_max")"
    start "$victim"
    round_kills=$((round_kills + 1))
    next=$(uniform "$kill_min" "$kill_max")
    [ "$round_kills" -ge "$max_kills" ] && next=0.2
  done
  kills=$((kills + round_kills))
  if kill -0 $nav 2>/dev/null; then
    kill -KILL $nav; wait $nav 2>/dev/null || true
    stalled=$((stalled + 1)); verdict="STALLED (no exit within ${round_timeout} s)"
    cp -r "$out/round" "$out/stalled-round-$round"
  elif rc=0; wait $nav || rc=$?; [ $rc != 0 ] && grep -q "no reply to request" "$out/round/navigate.log"; then
    stalled=$((stalled + 1)); verdict="STALLED ($(grep -o 'no reply to request.*' "$out/round/navigate.log" | head -1))"
    cp -r "$out/round" "$out/stalled-round-$round"
  elif [ $rc = 0 ] && [ "$(strip "$out/round/nav/trajectories.jsonl")" = "$want" ]; then
    passed=$((passed + 1)); verdict="passed"
  else
    wrong=$((wrong + 1)); verdict="FAILED (exit or trajectories differ)"
    cp -r "$out/round" "$out/failed-round-$round"
  fi
  echo "round $round: $round_kills kills, $((SECONDS - began)) s, $verdict"
  stop_all; pid=()
  fastdds shm clean > /dev/null 2>&1 || true
done
echo "restart_stress: $passed of $rounds rounds passed, $stalled stalled, $wrong failed; $kills kills (seed $seed, profiles $(basename "$profiles"))"
[ "$passed" = "$rounds" ]
