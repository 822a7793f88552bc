#!/usr/bin/env bash
# The main job on the built-in default: installs, builds, regenerates the built-in benchmark
# v2 (the same seeds the default model was trained with), starts the distributed system on this
# host (deploy/launch.sh: tokenizer, backbone, memory store, logger, gateway as separate
# processes on Fast DDS) and runs models/default through it on held-out in-domain tasks, the
# held-out offroad style and ../shared/data/gnm-samples, printing the table and drawing each
# simulated episode over its world's map; the recording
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

# Benchmark v2 (the paper's protocol: operator-driven trajectories, tasks of 10 steps): the first
# 100 trajectories of each training set (tools/make_benchmark_v2.sh: seed 1, 20 per world; a
# trajectory depends only on its index), whose test tenth the default model never saw, and the
# held-out offroad style.
data="$build/demo-data/v2"
for style in corridor office campus park; do
  [ -f "$data/$style/dataset.json" ] ||
    "$uniwm" sim generate --benchmark v2 --style "$style" --trajectories 100 --per-world 20 --seed 1 --out "$data/$style"
done
[ -f "$data/offroad/dataset.json" ] ||
  "$uniwm" sim generate --benchmark v2 --style offroad --trajectories 100 --per-world 20 --seed 1 --out "$data/offroad"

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
  --max-episodes "$episodes" --max-steps 10 --image-episodes 1 --map-episodes 1 --test-fraction 0.1 --split-seed 0
# What an outside client does: one navigation request to the gateway (views and start pose of
# the first evaluated office task), answered by the planner service through the same nodes.
read -r first frame < <(python3 -c 'import json,sys; j=next(j for j in map(json.loads, open(sys.argv[1])) if j["dataset"] == "office"); print(j["trajectory"], j.get("first_frame", 0))' \
  "$build/demo-eval/trajectories.jsonl")
echo "navigation request for office/$first (the task from frame $frame) through uniwm-gateway:"
"$uniwm" request --domain "$domain" --profiles "$root/deploy/fastdds/one_host.xml" --data "$data/office" --trajectory "$first" \
  --first-frame "$frame" --max-steps 10
echo "reports: $build/demo-eval (metrics.json, trajectories.jsonl, table.md; maps/: each episode over its world's map, with its real and imagined views)"
echo "recording: $build/run/recording (uniwm.mcap; uniwm-N.mcap after a restart); OctoMaps: $build/run/octomaps; memory log: $build/run/memory.log"
