#!/usr/bin/env bash
# The main job on the built-in default: installs, builds, regenerates the built-in benchmark
# (the same seeds the default model was trained with), starts the distributed system on this
# host (deploy/launch.sh: tokenizer, backbone, memory store, logger, gateway as separate
# processes on Fast DDS) and runs models/default through it on the held-out in-domain split,
# the held-out offroad style and ../shared/data/gnm-samples, printing the table; the recording
# (MCAP), the OctoMaps and the memory log stay in build/run. UNIWM_DEMO_EPISODES sets the
# episodes per dataset (default 2).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${UNIWM_BUILD_DIR:-$root/build}"
episodes="${UNIWM_DEMO_EPISODES:-2}"

"$root/deploy/setup.sh"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j "$(nproc)" --target uniwm uniwm-tokenizer uniwm-backbone uniwm-memory uniwm-logger uniwm-gateway uniwm-planner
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

domain=$((100 + $$ % 100))
"$root/deploy/launch.sh" start --model "$root/models/default" --domain "$domain" --run-dir "$build/run"
trap '"$root/deploy/launch.sh" stop --run-dir "$build/run"' EXIT
"$uniwm" navigate --remote --domain "$domain" --profiles "$root/deploy/fastdds/one_host.xml" \
  --model "$root/models/default" --data "${sets[@]}" --out "$build/demo-eval" \
  --max-episodes "$episodes" --max-steps 20 --image-episodes 1 --test-fraction 0.1 --split-seed 0
# What an outside client does: one navigation request to the gateway (views and start pose of
# the first evaluated office trajectory), answered by the planner service through the same nodes.
first=$(python3 -c 'import json,sys; print(next(j["trajectory"] for j in map(json.loads, open(sys.argv[1])) if j["dataset"] == "office"))' \
  "$build/demo-eval/trajectories.jsonl")
echo "navigation request for office/$first through uniwm-gateway:"
"$uniwm" request --domain "$domain" --profiles "$root/deploy/fastdds/one_host.xml" --data "$data/office" --trajectory "$first" --max-steps 20
echo "reports: $build/demo-eval (metrics.json, trajectories.jsonl, table.md, PNG plots)"
echo "recording: $build/run/recording (uniwm.mcap; uniwm-N.mcap after a restart); OctoMaps: $build/run/octomaps; memory log: $build/run/memory.log"
