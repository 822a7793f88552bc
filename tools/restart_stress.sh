#!/usr/bin/env bash
# Kill/restart campaign against `uniwm navigate --remote`: while the planner runs its episodes
# through uniwm-backbone, uniwm-memory and uniwm-tokenizer (shared memory on, as in
# deploy/fastdds/loopback.xml), a schedule SIGKILLs one of them at random every MIN-MAX seconds
# (default 1-3)
# and restarts it after a random pause. A round passes when navigate exits 0 with the episodes
# of the in-process run; it stalls when navigate has not finished within --round-timeout.
#   tools/restart_stress.sh [--rounds N] [--seed S] [--kill-every MIN MAX] [--pause MIN MAX]
#                           [--first-kill MIN MAX] [--kills-per-round N] [--victims "memory backbone ..."]
#                           [--all-nodes] [--via-gateway] [--episodes N] [--profiles FILE] [--domain D]
#                           [--out DIR] [--round-timeout S] [--hosts N]
# --all-nodes also starts uniwm-logger, uniwm-gateway and uniwm-planner --serve, as deploy/launch.sh does.
# --via-gateway (implies --all-nodes) runs each episode as an outside client does, one
# `uniwm request` to the gateway, which relays it to uniwm-planner --serve: every node is then
# on the episodes' path, and its poses must be the in-process run's. The smallest
# reproduction of the Fast DDS 2.9 port-reuse stall (components/common/shm_ports.h):
#   --victims memory --first-kill 0.3 0.5 --pause 2.8 2.8 --kills-per-round 1
# --hosts N runs every node in a network namespace of its own among N hosts (tests/net/hosts.sh,
# root only) found through a discovery server on one more host, with deploy/fastdds/multi_host.xml
# pointed at it; a killed node is restarted on another host, chosen at random.
# After each round the memory store's log must hold the entries of a round without kills, run
# first (`uniwm memory-log`): no acknowledged entry lost, none stored twice. With --all-nodes,
# every recording the loggers of a round wrote (one file per start) must read (`uniwm replay
# --summary`, up to the cut of a killed one), and the round says how many of the trajectory
# records of the round without kills its last logger holds.
# Prints one line per round and a summary; exit 1 if any round failed.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${UNIWM_BUILD_DIR:-$root/build}"
rounds=5 seed=1 episodes=8 kill_min=1 kill_max=3 pause_min=0.3 pause_max=3 domain=77 round_timeout=150
first_min="" first_max="" max_kills=1000000 victims="tokenizer backbone memory" all_nodes=0 hosts=0 via_gateway=0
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
    --via-gateway) via_gateway=1; all_nodes=1; shift ;;
    --profiles) profiles="$2"; shift 2 ;;
    --domain) domain="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --round-timeout) round_timeout="$2"; shift 2 ;;
    --hosts) hosts="$2"; shift 2 ;;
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

# On hosts: host 1 runs the discovery server, 2..hosts+1 the nodes, the planner the last one.
net_tag="rs$$"
on_host=()
planner_host=()
if [ "$hosts" -gt 0 ]; then
  [ "$(id -u)" = 0 ] || { echo "restart_stress.sh: --hosts needs root" >&2; exit 2; }
  "$root/tests/net/hosts.sh" up "$net_tag" $((hosts + 2))
  sed "s|<address>127.0.0.1</address>|<address>$("$root/tests/net/hosts.sh" addr 1)</address>|" "$root/deploy/fastdds/multi_host.xml" > "$out/hosts.xml"
  profiles="$out/hosts.xml"
  ip netns exec "$net_tag-h1" fast-discovery-server -i 0 -l "$("$root/tests/net/hosts.sh" addr 1)" -p 11811 > "$out/discovery.log" 2>&1 &
  discovery=$!
  planner_host=(ip netns exec "$net_tag-h$((hosts + 2))")
fi
random_host() { echo $((2 + RANDOM % hosts)); }

declare -A pid where
start() {  # name
  local extra=()
  [ "$1" = memory ] && extra=(--log "$out/round/memory-bank.log")
  [ "$1" = backbone ] && extra=(--threads 1)
  [ "$1" = logger ] && extra=(--out "$out/round/recording")
  [ "$1" = gateway ] && extra=(--out "$out/round/octomaps")
  [ "$1" = planner ] && extra=(--serve)
  local with_model=(--model "$model")
  case "$1" in logger|gateway) with_model=() ;; esac
  on_host=()
  if [ "$hosts" -gt 0 ]; then
    local h; h=$(random_host)
    # A restart goes to another host than the one that lost the node.
    [ "$hosts" -gt 1 ] && while [ "$h" = "${where[$1]:-}" ]; do h=$(random_host); done
    where[$1]=$h
    on_host=(ip netns exec "$net_tag-h$h")
  fi
  "${on_host[@]}" "$nodes/uniwm-$1" "${with_model[@]}" --domain "$domain" --profiles "$profiles" "${extra[@]}" >> "$out/round/$1.out" 2>&1 &
  pid[$1]=$!
}
# SIGTERM (a logger closes its recording), SIGKILL for whatever still runs after 5 s.
stop_all() {
  local n t
  for n in "${!pid[@]}"; do kill -TERM "${pid[$n]}" 2>/dev/null || true; done
  for t in $(seq 50); do
    local alive=0
    for n in "${!pid[@]}"; do kill -0 "${pid[$n]}" 2>/dev/null && alive=1; done
    [ $alive = 0 ] && break
    sleep 0.1
  done
  for n in "${!pid[@]}"; do kill -KILL "${pid[$n]}" 2>/dev/null || true; wait "${pid[$n]}" 2>/dev/null || true; done
}
cleanup() {
  stop_all
  if [ "$hosts" -gt 0 ]; then kill -KILL "$discovery" 2>/dev/null || true; "$root/tests/net/hosts.sh" down "$net_tag"; fi
}
trap cleanup EXIT
# The memory entries (episodes and their steps) a round leaves in the store's log, as
# `uniwm memory-log` lists them: after kills they must be those of a round without any.
# Through the gateway an episode's id comes from its request's id, which differs from round to
# round: there the entries are compared without the ids ("8 entries, steps 0 1 ..." per episode).
entries_of() {
  if [ "$via_gateway" = 0 ]; then "$cli" memory-log "$1" 2>&1 | grep '^episode '; return; fi
  "$cli" memory-log "$1" 2>&1 | grep '^episode ' | sed 's/^episode [0-9]*: //' | sort
}
# Whether every episode of a round without kills is in this round's log ($1: its entries). Through
# the gateway, an episode whose gateway was killed is run again under a new id: the abandoned
# attempt stays in the log beside it, which loses nothing.
entries_kept() {
  [ "$via_gateway" = 0 ] && { [ "$1" = "$want_entries" ]; return; }
  python3 - "$want_entries" "$1" <<'PY'
import collections, sys
want, got = (collections.Counter(s.splitlines()) for s in sys.argv[1:3])
sys.exit(0 if all(got[k] >= n for k, n in want.items()) else 1)
PY
}
# The recordings of a round: "files F, cut C, unreadable U, trajectory records of the last T".
recordings_of() {
  local files=0 cut=0 bad=0 last=0 f="$out/round/recording/uniwm.mcap"
  # In the order of the logger's starts: uniwm.mcap, uniwm-1.mcap, uniwm-2.mcap, ...
  while [ -f "$f" ]; do
    files=$((files + 1))
    f_next="$out/round/recording/uniwm-$files.mcap"
    if ! "$cli" replay "$f" --summary > "$out/round/summary.txt" 2>&1; then bad=$((bad + 1)); f="$f_next"; continue; fi
    grep -q '^cut ' "$out/round/summary.txt" && cut=$((cut + 1))
    last=$(awk '$1 == "uniwm/trajectory" { n = $2 } END { print n + 0 }' "$out/round/summary.txt")
    f="$f_next"
  done
  echo "$files $cut $bad $last"
}

start_round() {
  rm -rf "$out/round"; mkdir -p "$out/round"
  nodes_now=(tokenizer backbone memory)
  [ "$all_nodes" = 1 ] && nodes_now=(logger gateway tokenizer backbone memory planner)
  for n in "${nodes_now[@]}"; do start $n; done
  for n in "${nodes_now[@]}"; do
    for _ in $(seq 200); do grep -q serving "$out/round/$n.out" 2>/dev/null && break; sleep 0.1; done
  done
}
# The round's episodes, into $out/round/nav: `navigate --remote`, or one gateway request each.
run_episodes() {
  if [ "$via_gateway" = 0 ]; then
    "${planner_host[@]}" "$cli" navigate --remote --discovery-timeout 20 --resend-after 3 "${args[@]}" --out "$out/round/nav" \
      --domain "$domain" --profiles "$profiles" > "$out/round/navigate.log" 2>&1
    return
  fi
  mkdir -p "$out/round/nav"
  local t
  for t in $(python3 -c 'import json,sys
for l in open(sys.argv[1]): print(json.loads(l)["trajectory"])' "$out/reference-$episodes/trajectories.jsonl"); do
    "${planner_host[@]}" "$cli" request --json --timeout "$round_timeout" --resend-after 3 --data "$data" --trajectory "$t" \
      --max-steps 8 --memory intra+cross --domain "$domain" --profiles "$profiles" > "$out/round/nav/$t.json" 2>> "$out/round/navigate.log" || return 1
  done
}
# Whether the round's episodes are the in-process run's (poses to 1e-9 through the gateway).
same_as_reference() {
  if [ "$via_gateway" = 0 ]; then [ "$(strip "$out/round/nav/trajectories.jsonl")" = "$want" ]; return; fi
  python3 - "$out/reference-$episodes/trajectories.jsonl" "$out/round/nav" <<'PY'
import json, os, sys
for line in open(sys.argv[1]):
    want = json.loads(line)
    try:
        got = json.load(open(os.path.join(sys.argv[2], want["trajectory"] + ".json")))
    except (OSError, ValueError):
        sys.exit(1)
    if got["stopped"] != want["stopped"] or len(got["poses"]) != len(want["predicted"]):
        sys.exit(1)
    for a, b in zip(got["poses"], want["predicted"]):
        if any(abs(x - y) > 1e-9 for x, y in zip(a, b)):
            sys.exit(1)
PY
}

# A round without kills: the memory entries every round must leave.
start_round
run_episodes && same_as_reference ||
  { echo "restart_stress: the round without kills failed:" >&2; tail -5 "$out/round/navigate.log" >&2; exit 1; }
want_entries="$(entries_of "$out/round/memory-bank.log")"
stop_all; pid=()
want_records=0
[ "$all_nodes" = 1 ] && read -r _ _ _ want_records <<< "$(recordings_of)"
fastdds shm clean > /dev/null 2>&1 || true

passed=0 stalled=0 wrong=0 kills=0
for round in $(seq "$rounds"); do
  start_round
  run_episodes &
  nav=$!
  began=$SECONDS round_kills=0 killed_names=""
  next=$(uniform "$kill_min" "$kill_max")
  [ -n "$first_min" ] && next=$(uniform "$first_min" "$first_max")
  read -r -a pool <<< "$victims"
  while kill -0 $nav 2>/dev/null && [ $((SECONDS - began)) -lt "$round_timeout" ]; do
    sleep "$next"
    kill -0 $nav 2>/dev/null || break
    [ "$round_kills" -ge "$max_kills" ] && continue
    victim=${pool[$((RANDOM % ${#pool[@]}))]}
    killed_names="${killed_names:+$killed_names }$victim"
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
    pkill -KILL -P $nav 2>/dev/null || true; kill -KILL $nav; wait $nav 2>/dev/null || true
    stalled=$((stalled + 1)); verdict="STALLED (no exit within ${round_timeout} s)"
    cp -r "$out/round" "$out/stalled-round-$round"
  elif rc=0; wait $nav || rc=$?; [ $rc != 0 ] && grep -q "no reply to request" "$out/round/navigate.log"; then
    stalled=$((stalled + 1)); verdict="STALLED ($(grep -o 'no reply to request.*' "$out/round/navigate.log" | head -1))"
    cp -r "$out/round" "$out/stalled-round-$round"
  elif [ $rc = 0 ] && same_as_reference; then
    got_entries="$(entries_of "$out/round/memory-bank.log")"
    if entries_kept "$got_entries"; then
      passed=$((passed + 1)); verdict="passed"
      extra=$(( $(printf '%s\n' "$got_entries" | grep -c .) - $(printf '%s\n' "$want_entries" | grep -c .) ))
      [ "$extra" -gt 0 ] && verdict="passed ($extra abandoned attempt(s) kept in the log)"
    else
      wrong=$((wrong + 1)); verdict="FAILED (the memory log's entries differ from a round without kills)"
      cp -r "$out/round" "$out/failed-round-$round"
    fi
  else
    wrong=$((wrong + 1)); verdict="FAILED (exit or trajectories differ)"
    cp -r "$out/round" "$out/failed-round-$round"
  fi
  stop_all; pid=()
  if [ "$all_nodes" = 1 ]; then
    read -r files cut bad last <<< "$(recordings_of)"
    if [ "$bad" != 0 ] && [ "$verdict" = passed ]; then
      passed=$((passed - 1)) wrong=$((wrong + 1)); verdict="FAILED ($bad recording(s) unreadable)"
      cp -r "$out/round" "$out/failed-round-$round"
    fi
    verdict="$verdict; recordings $files ($cut cut by a kill), the last holds $last of $want_records trajectory records"
  fi
  echo "round $round: $round_kills kills (${killed_names:-none}), $((SECONDS - began)) s, $verdict"
  fastdds shm clean > /dev/null 2>&1 || true
done
echo "restart_stress: $passed of $rounds rounds passed, $stalled stalled, $wrong failed; $kills kills (seed $seed, profiles $(basename "$profiles")$([ "$hosts" -gt 0 ] && echo ", $hosts hosts"))"
[ "$passed" = "$rounds" ]
