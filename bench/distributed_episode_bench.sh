#!/usr/bin/env bash
# Whole-episode wall time, in process against distributed (the five nodes of deploy/launch.sh on
# this host, one_host.xml, the logger recording every topic), same model, data and seeds.
#   bench/distributed_episode_bench.sh [--data DIR]... [--memory none|intra|intra+cross]...
#                                      [--episodes N] [--steps N] [--threads N]
# Prints one line per dataset and variant: seconds per trajectory both ways and the ratio, read
# from the per-step seconds in each run's trajectories.jsonl (model loading is not counted).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${UNIWM_BUILD_DIR:-$root/build}"
data=() memory=() episodes=5 steps=20 threads=2
while [ $# -gt 0 ]; do
  case "$1" in
    --data) data+=("$2"); shift 2 ;;
    --memory) memory+=("$2"); shift 2 ;;
    --episodes) episodes="$2"; shift 2 ;;
    --steps) steps="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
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
"$build/cli/uniwm" navigate "${args[@]}" --out "$out/local" > "$out/local.log"
domain=$((100 + $$ % 100))
"$root/deploy/launch.sh" start --domain "$domain" --run-dir "$out/run" --threads "$threads" > "$out/launch.log"
trap '"$root/deploy/launch.sh" stop --run-dir "$out/run" > /dev/null' EXIT
"$build/cli/uniwm" navigate "${args[@]}" --remote --domain "$domain" --profiles "$root/deploy/fastdds/one_host.xml" \
  --out "$out/remote" > "$out/remote.log"
python3 - "$out/local/trajectories.jsonl" "$out/remote/trajectories.jsonl" <<'PY'
import json, sys, collections
def load(path):
    t = collections.defaultdict(list)
    for line in open(path):
        r = json.loads(line)
        t[(r["dataset"], r["variant"])].append(sum(r["step_seconds"]))
    return {k: sum(v) / len(v) for k, v in t.items()}
local, remote = load(sys.argv[1]), load(sys.argv[2])
print("| dataset | variant | in process (s / trajectory) | distributed | ratio |")
print("|---|---|---|---|---|")
for k in sorted(local):
    print(f"| {k[0]} | {k[1]} | {local[k]:.3f} | {remote[k]:.3f} | {remote[k] / local[k]:.2f} |")
PY
