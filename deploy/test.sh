#!/usr/bin/env bash
# Installs what is needed, builds (Release) and runs the whole test suite via CTest.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${UNIWM_BUILD_DIR:-$root/build}"
jobs="${UNIWM_JOBS:-$(nproc)}"

"$root/deploy/setup.sh"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build "$build" -j "$jobs"

# Independent references from npm: Hugging Face's own tokenizers (Rust, via Node.js) for the BPE
# tests and Foxglove's @mcap/core for the recordings; the tests say so and skip that one check
# when npm cannot fetch a package.
if command -v npm >/dev/null && { [ ! -d "$build/npm/node_modules/tokenizers" ] || [ ! -d "$build/npm/node_modules/@mcap/core" ]; }; then
  timeout 180 npm install --prefix "$build/npm" --no-audit --no-fund --silent --fetch-timeout=30000 --fetch-retries=1 \
    tokenizers@0.23.2 @mcap/core@2.2.2 ||
    echo "test.sh: warning: could not install the npm reference packages; those comparisons will skip"
fi
ctest --test-dir "$build" --output-on-failure -j "$jobs" "$@"
