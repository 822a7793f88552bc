#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (ASan + UBSan) in build-fuzz/ and runs each for RUNS
# executions (default 1,000,000) from a seed corpus, one after the other:
#   fuzz/run.sh [--runs N] [--targets "cdr backbone memory tokenizer pickle"] [--jobs N]
# Prints one line per target (executions, seconds, crashes) and exits 1 if any crashed; the
# logs and any crash inputs are in build-fuzz/campaign/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
runs=1000000 targets="cdr backbone memory tokenizer pickle" jobs=2
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) runs="$2"; shift 2 ;;
    --targets) targets="$2"; shift 2 ;;
    --jobs) jobs="$2"; shift 2 ;;
    *) echo "fuzz/run.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
build="$root/build-fuzz"
CC=clang CXX=clang++ cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DUNIWM_FUZZ=ON \
  -DUNIWM_BUILD_TESTS=OFF -DUNIWM_BUILD_BENCH=OFF > /dev/null
ninja -C "$build" -j "$jobs" uniwm $(for t in $targets; do echo "${t}_fuzzer"; done) > "$build/fuzz-build.log"
campaign="$build/campaign"
mkdir -p "$campaign"
# The service harnesses run over a model of the default's vocabulary, layers and settings but a
# width of 16: what they exercise is the handlers' checks, and a request that passes them then
# costs microseconds, not the default model's milliseconds.
fuzz_model="$campaign/model"
if [ ! -f "$fuzz_model/model.safetensors" ]; then
  mkdir -p "$fuzz_model"
  python3 - "$root/models/default/config.json" "$fuzz_model/config.json" <<'PY'
import json, sys
c = json.load(open(sys.argv[1]))
c.update(hidden_size=16, intermediate_size=32, num_attention_heads=2, num_key_value_heads=2)
json.dump(c, open(sys.argv[2], "w"), indent=2)
PY
  for f in tokenizer.json uniwm.json uniwm_vocabulary.json image_tokenizer.safetensors; do cp "$root/models/default/$f" "$fuzz_model/"; done
  "$build/cli/uniwm" model init --config "$fuzz_model/config.json" --out "$fuzz_model" --seed 1 > /dev/null
fi
export UNIWM_FUZZ_MODEL="$fuzz_model"
failed=0
for t in $targets; do
  corpus="$campaign/$t-corpus"
  mkdir -p "$corpus"
  if [ "$t" = pickle ]; then
    for f in "$root"/../shared/data/gnm-samples/*/*/traj_data.pkl; do [ -f "$f" ] && cp "$f" "$corpus/$(md5sum < "$f" | cut -c1-12)"; done
  fi
  began=$SECONDS
  rc=0
  # ASan's allocator reports a request past 2 GB (a decoded count gone wild) as a crash.
  (cd "$campaign" && ASAN_OPTIONS=allocator_may_return_null=0:max_allocation_size_mb=2048 \
     "$build/fuzz/${t}_fuzzer" "$corpus" -runs="$runs" -rss_limit_mb=4096 -timeout=20 -print_final_stats=1 \
     -artifact_prefix="$campaign/$t-" > "$campaign/$t.log" 2>&1) || rc=$?
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$campaign/$t.log" | grep -o '[0-9]*$' || echo 0)
  crashes=$(ls "$campaign" | grep -c "^$t-\(crash\|leak\|oom\|timeout\)-" || true)
  echo "$t: $execs executions in $((SECONDS - began)) s, exit $rc, $crashes crash input(s)"
  [ "$rc" = 0 ] && [ "$crashes" = 0 ] || failed=1
done
exit $failed
