#!/usr/bin/env bash
# Benchmark v2's datasets, the paper's protocol (uniwm sim generate --benchmark v2):
#   OUT/<style>             training worlds of each in-domain style; its held-out trajectories
#                           (the datasets' test split) are the in-domain test set
#   OUT/<style>-unseen      worlds numbered past every training world: never seen in training
#   OUT/offroad             the held-out style, evaluation only
#   tools/make_benchmark_v2.sh [--out DIR] [--trajectories N] [--unseen N] [--per-world K] [--seed S]
# Each dataset is written once (an existing dataset.json is kept); prints the folders.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
uniwm="${UNIWM_CLI:-$root/build/cli/uniwm}"
out="$root/data/v2" trajectories=2000 unseen=250 per_world=20 seed=1
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="$2"; shift 2 ;;
    --trajectories) trajectories="$2"; shift 2 ;;
    --unseen) unseen="$2"; shift 2 ;;
    --per-world) per_world="$2"; shift 2 ;;
    --seed) seed="$2"; shift 2 ;;
    *) echo "make_benchmark_v2.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -x "$uniwm" ] || { echo "make_benchmark_v2.sh: no $uniwm (build first, or set UNIWM_CLI)" >&2; exit 2; }
# The unseen worlds start past the last training world.
first_unseen=$(( (trajectories + per_world - 1) / per_world ))
make() {  # style trajectories out [extra...]
  local style=$1 n=$2 dir=$3
  shift 3
  [ -f "$dir/dataset.json" ] && { echo "$dir (kept)"; return; }
  "$uniwm" sim generate --benchmark v2 --style "$style" --trajectories "$n" --per-world "$per_world" --seed "$seed" --out "$dir" "$@"
  echo "$dir"
}
for style in corridor office campus park; do
  make "$style" "$trajectories" "$out/$style"
  make "$style" "$unseen" "$out/$style-unseen" --first-world "$first_unseen"
done
make offroad "$unseen" "$out/offroad"
