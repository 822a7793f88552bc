#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (ASan + UBSan) in build-fuzz/ and runs each for RUNS
# executions (default 1,000,000) from a seed corpus, one after the other:
#   fuzz/run.sh [--runs N] [--targets "cdr backbone memory tokenizer pickle"] [--jobs N]
# (--jobs: targets run side by side, and the build's parallelism)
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
"$root/deploy/setup.sh" --fuzz > /dev/null
CC=clang CXX=clang++ cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DUNIWM_FUZZ=ON \
  -DUNIWM_BUILD_TESTS=OFF -DUNIWM_BUILD_BENCH=OFF > /dev/null
ninja -C "$build" -j "$jobs" uniwm fuzz_seed_corpus $(for t in $targets; do echo "${t}_fuzzer"; done) > "$build/fuzz-build.log"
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
# Seeds: one short episode of that model through the real nodes (the regular build in
# build/), recorded by uniwm-logger; every recorded request, with its K/V blocks, seeds its
# service's corpus and every message the CDR corpus.
seed_run="$campaign/seed-run"
if [ ! -f "$seed_run/recording/uniwm.mcap" ]; then
  regular="${UNIWM_BUILD_DIR:-$root/build}"
  [ -f "$regular/build.ninja" ] || cmake -S "$root" -B "$regular" -G Ninja -DCMAKE_BUILD_TYPE=Release > /dev/null
  ninja -C "$regular" -j "$jobs" uniwm uniwm-tokenizer uniwm-backbone uniwm-memory uniwm-logger uniwm-gateway uniwm-planner >> "$build/fuzz-build.log"
  "$regular/cli/uniwm" sim generate --style office --trajectories 2 --seed 1 --out "$seed_run/data" > /dev/null
  domain=$((150 + $$ % 50))
  UNIWM_BUILD_DIR="$regular" "$root/deploy/launch.sh" start --model "$fuzz_model" --domain "$domain" --run-dir "$seed_run" > "$seed_run.log" 2>&1
  "$regular/cli/uniwm" navigate --remote --domain "$domain" --profiles "$root/deploy/fastdds/one_host.xml" --model "$fuzz_model" \
    --data "$seed_run/data" --out "$seed_run/eval" --max-episodes 1 --max-steps 3 --test-fraction 0.5 >> "$seed_run.log" 2>&1 || \
    { UNIWM_BUILD_DIR="$regular" "$root/deploy/launch.sh" stop --run-dir "$seed_run"; echo "fuzz/run.sh: the seed episode failed ($seed_run.log)" >&2; exit 1; }
  UNIWM_BUILD_DIR="$regular" "$root/deploy/launch.sh" stop --run-dir "$seed_run" >> "$seed_run.log" 2>&1
fi
"$build/fuzz/fuzz_seed_corpus" "$seed_run/recording/uniwm.mcap" "$campaign"
# One target: its corpus, its run, and one line of figures in $campaign/$t.result.
run_target() {
  local t="$1" corpus="$campaign/$1-corpus" began=$SECONDS rc=0 old
  mkdir -p "$corpus" "$campaign/fixed"
  # Crash inputs of earlier runs are replayed first: one that no longer fails moves to fixed/,
  # one that still does stays and fails this run.
  for old in "$campaign/$t"-crash-* "$campaign/$t"-leak-* "$campaign/$t"-oom-* "$campaign/$t"-timeout-*; do
    [ -f "$old" ] || continue
    (cd "$campaign" && OMP_NUM_THREADS=1 TMPDIR=/dev/shm "$build/fuzz/${t}_fuzzer" "$old" -rss_limit_mb=4096 -timeout=20 > "$old.replay.log" 2>&1) &&
      mv "$old" "$old.replay.log" "$campaign/fixed/"
  done
  if [ "$t" = pickle ]; then
    for f in "$root"/../shared/data/gnm-samples/*/*/traj_data.pkl; do [ -f "$f" ] && cp "$f" "$corpus/$(md5sum < "$f" | cut -c1-12)"; done
  fi
  # ASan reports an allocation past 2 GB (a decoded count gone wild) as a crash; UBSan stops at
  # the first undefined behaviour, so that counts as one too. One thread each (the model's
  # OpenMP team costs more than it gains on a 16-wide model), and the memory store's log on
  # tmpfs, where its fsync per append is cheap.
  (cd "$campaign" && OMP_NUM_THREADS=1 TMPDIR=/dev/shm \
     ASAN_OPTIONS=allocator_may_return_null=0:max_allocation_size_mb=2048 UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
     "$build/fuzz/${t}_fuzzer" "$corpus" -runs="$runs" -rss_limit_mb=4096 -timeout=20 -print_final_stats=1 \
     -artifact_prefix="$campaign/$t-" > "$campaign/$t.log" 2>&1) || rc=$?
  local execs crashes
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$campaign/$t.log" | grep -o '[0-9]*$' || echo 0)
  crashes=$(ls "$campaign" | grep -c "^$t-\(crash\|leak\|oom\|timeout\)-" || true)
  local verdict=ok
  [ "$rc" = 0 ] && [ "$crashes" = 0 ] || verdict=FAILED
  echo "$t: $execs executions in $((SECONDS - began)) s, exit $rc, $crashes crash input(s): $verdict" > "$campaign/$t.result"
}
# The targets run side by side, --jobs at a time; the verdicts come from their result lines.
for t in $targets; do
  rm -f "$campaign/$t.result"
  while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n || true; done
  run_target "$t" &
done
wait
failed=0
for t in $targets; do
  cat "$campaign/$t.result" 2>/dev/null || echo "$t: no result (see $campaign/$t.log)"
  grep -q ': ok$' "$campaign/$t.result" 2>/dev/null || failed=1
done
exit $failed
