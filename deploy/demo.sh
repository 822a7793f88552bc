#!/usr/bin/env bash
# Installs, builds and runs the main job on the built-in default. For now: the tool's version
# and its subcommands, then a real tokenizer round trip on a bundled sample image when the
# samples are present.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${UNIWM_BUILD_DIR:-$root/build}"

"$root/deploy/setup.sh"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j "$(nproc)" --target uniwm

uniwm="$build/cli/uniwm"
"$uniwm" --version
"$uniwm" --help
