#!/usr/bin/env bash
# Benchmark v2's evaluation of one model (the tables of docs/RESULTS.md, "Benchmark v2"):
#   OUT/in-domain   held-out trajectories of the training worlds (the datasets' test split), every
#                   memory variant open loop and intra+cross closed loop
#   OUT/unseen      worlds never seen in training (all their trajectories), intra+cross open and
#                   closed loop
#   OUT/offroad     the held-out style (all its trajectories), intra+cross open and closed loop
# Each folder gets metrics.json, table.md, trajectories.jsonl and maps/. Tasks of 10 steps, cut
# from the test trajectories (dataset.json's task_steps); 95 % bootstrap intervals in the tables.
# --test-fraction: the in-domain test split (default 0.1, as the training run held out).
#   tools/eval_v2.sh --model DIR [--data DIR] [--out DIR] [--tasks N] [--threads T] [--test-fraction F] [-- extra eval options]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
uniwm="${UNIWM_CLI:-$root/build/cli/uniwm}"
model="" data="$root/data/v2" out="" tasks=200 threads=2 in_domain_fraction=0.1
while [ $# -gt 0 ]; do
  case "$1" in
    --model) model="$2"; shift 2 ;;
    --data) data="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --tasks) tasks="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --test-fraction) in_domain_fraction="$2"; shift 2 ;;
    --) shift; break ;;
    *) echo "eval_v2.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -n "$model" ] || { echo "eval_v2.sh: --model DIR is required" >&2; exit 2; }
[ -x "$uniwm" ] || { echo "eval_v2.sh: no $uniwm (build first, or set UNIWM_CLI)" >&2; exit 2; }
out="${out:-$root/build/eval-v2/$(basename "$model")}"
styles=(corridor office campus park)
for s in "${styles[@]}" "${styles[@]/%/-unseen}" offroad; do
  [ -f "$data/$s/dataset.json" ] || { echo "eval_v2.sh: no $data/$s (run tools/make_benchmark_v2.sh)" >&2; exit 2; }
done
run() {  # name memory-variants test-fraction data...
  local name=$1 memory=$2 fraction=$3
  shift 3
  echo "== $name: $*"
  # shellcheck disable=SC2086
  "$uniwm" eval --model "$model" --data "$@" --out "$out/$name" --memory $memory --max-episodes "$tasks" --test-fraction "$fraction" \
    --image-episodes 20 --map-episodes 3 --threads "$threads" "${extra[@]}"
}
extra=("$@")
in_domain=() unseen=()
for s in "${styles[@]}"; do
  in_domain+=("$data/$s")
  unseen+=("$data/$s-unseen")
done
# In-domain: the test tenth of each training dataset; unseen worlds and offroad: every trajectory.
run in-domain "none intra intra+cross" "$in_domain_fraction" "${in_domain[@]}"
run unseen intra+cross 1 "${unseen[@]}"
run offroad intra+cross 1 "$data/offroad"
echo "eval_v2.sh: tables in $out/{in-domain,unseen,offroad}/table.md"
