#!/usr/bin/env bash
# The main job on the built-in default: installs, builds, regenerates the built-in benchmark
# (the same seeds the default model was trained with), and evaluates models/default on its
# held-out in-domain split, on the held-out offroad style and on ../shared/data/gnm-samples,
# printing the table. UNIWM_DEMO_EPISODES sets the episodes per dataset (default 2).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${UNIWM_BUILD_DIR:-$root/build}"
episodes="${UNIWM_DEMO_EPISODES:-2}"

"$root/deploy/setup.sh"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j "$(nproc)" --target uniwm
uniwm="$build/cli/uniwm"
"$uniwm" --version

data="$build/demo-data"
for style in corridor office campus park; do
  [ -f "$data/$style/dataset.json" ] || "$uniwm" sim generate --style "$style" --trajectories 150 --seed 1 --out "$data/$style"
done
[ -f "$data/offroad/dataset.json" ] || "$uniwm" sim generate --style offroad --trajectories 40 --seed 2 --out "$data/offroad"

sets=("$data/corridor" "$data/office" "$data/campus" "$data/park" "$data/offroad")
for samples in "$root/../shared/data/gnm-samples" /work/shared/data/gnm-samples; do
  if [ -d "$samples/recon" ]; then
    sets+=("$samples/go_stanford" "$samples/recon" "$samples/sacson" "$samples/scand" "$samples/tartan_drive")
    break
  fi
done

"$uniwm" eval --model "$root/models/default" --data "${sets[@]}" --out "$build/demo-eval" \
  --max-episodes "$episodes" --max-steps 20 --image-episodes 1 --test-fraction 0.1 --split-seed 0
echo "reports: $build/demo-eval (metrics.json, trajectories.jsonl, table.md, PNG plots)"
