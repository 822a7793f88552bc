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
ninja -C "$build" -j "$jobs" $(for t in $targets; do echo "${t}_fuzzer"; done) > "$build/fuzz-build.log"
campaign="$build/campaign"
mkdir -p "$campaign"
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
