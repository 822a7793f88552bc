#!/usr/bin/env bash
# Installs what is needed, builds (Release) and runs the whole test suite via CTest.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${UNIWM_BUILD_DIR:-$root/build}"
jobs="${UNIWM_JOBS:-$(nproc)}"

"$root/deploy/setup.sh"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build "$build" -j "$jobs"

# Hugging Face's own tokenizers (Rust, via Node.js) are the reference the BPE tests compare
# against; the tests say so and skip that one check when npm cannot fetch the package.
if command -v npm >/dev/null && [ ! -d "$build/npm/node_modules/tokenizers" ]; then
  timeout 180 npm install --prefix "$build/npm" --no-audit --no-fund --silent --fetch-timeout=30000 --fetch-retries=1 tokenizers@0.23.2 ||
    echo "test.sh: warning: could not install the npm package tokenizers; the Hugging Face comparison will skip"
fi
ctest --test-dir "$build" --output-on-failure -j "$jobs" "$@"
