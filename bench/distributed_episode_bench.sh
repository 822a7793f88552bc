#!/usr/bin/env bash
# Whole-episode wall time, in process against distributed (the five nodes of deploy/launch.sh on
# this host, one_host.xml, the logger recording every topic), same model, data and seeds.
#   bench/distributed_episode_bench.sh [--data DIR]... [--memory none|intra|intra+cross]...
#                                      [--episodes N] [--steps N] [--threads N] [--rounds N]
# Each round runs the episodes in process, then distributed (alternating, so a drift of the
# machine's speed affects both). Prints one line per dataset and variant: the median over the
# rounds of the mean seconds per trajectory both ways, and their ratio, read from the per-step
# seconds in each run's trajectories.jsonl (model loading and discovery are not counted).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${UNIWM_BUILD_DIR:-$root/build}"
data=() memory=() episodes=5 steps=20 threads=2 rounds=3
while [ $# -gt 0 ]; do
  case "$1" in
    --data) data+=("$2"); shift 2 ;;
    --memory) memory+=("$2"); shift 2 ;;
    --episodes) episodes="$2"; shift 2 ;;
    --steps) steps="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --rounds) rounds="$2"; shift 2 ;;
    *) echo "distributed_episode_bench.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ ${#data[@]} -gt 0 ] || data=("$root/data/bench/office" "$root/data/bench/park")
[ ${#memory[@]} -gt 0 ] || memory=(none intra+cross)
out="$build/bench-episodes"
rm -rf "$out"
mkdir -p "$out"
args=(--model "$root/models/default" --data "${data[@]}" --memory "${memory[@]}" --max-steps "$steps"
      --max-episodes "$episodes" --image-episodes 0 --closed-loop 0 --threads "$threads")
domain=$((100 + $$ % 100))
"$root/deploy/launch.sh" start --domain "$domain" --run-dir "$out/run" --threads "$threads" > "$out/launch.log"
trap '"$root/deploy/launch.sh" stop --run-dir "$out/run" > /dev/null' EXIT
for r in $(seq "$rounds"); do
  "$build/cli/uniwm" navigate "${args[@]}" --out "$out/local-$r" > "$out/local-$r.log" 2>&1
  "$build/cli/uniwm" navigate "${args[@]}" --remote --domain "$domain" --profiles "$root/deploy/fastdds/one_host.xml" \
    --out "$out/remote-$r" > "$out/remote-$r.log" 2>&1
done
python3 - "$out" "$rounds" <<'PY'
import json, sys, collections, statistics
out, rounds = sys.argv[1], int(sys.argv[2])
def load(path):
    t = collections.defaultdict(list)
    for line in open(path):
        r = json.loads(line)
        t[(r["dataset"], r["variant"])].append(sum(r["step_seconds"]))
    return {k: sum(v) / len(v) for k, v in t.items()}
runs = {w: [load(f"{out}/{w}-{r}/trajectories.jsonl") for r in range(1, rounds + 1)] for w in ("local", "remote")}
print(f"median of {rounds} rounds")
print("| dataset | variant | in process (s / trajectory) | distributed | ratio |")
print("|---|---|---|---|---|")
for k in sorted(runs["local"][0]):
    a = statistics.median(x[k] for x in runs["local"])
    b = statistics.median(x[k] for x in runs["remote"])
    print(f"| {k[0]} | {k[1]} | {a:.3f} | {b:.3f} | {b / a:.2f} |")
print("\nall rounds and datasets pooled:")
for v in sorted({k[1] for k in runs["local"][0]}):
    a = sum(x[k] for x in runs["local"] for k in x if k[1] == v)
    b = sum(x[k] for x in runs["remote"] for k in x if k[1] == v)
    print(f"{v}: {b / a:.2f}")
PY
