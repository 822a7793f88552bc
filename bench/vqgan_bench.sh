#!/usr/bin/env bash
# The VQGAN speed comparison in one run: this project's encode/decode (with the machine's GEMM
# peak) and then PyTorch's CPU convolutions on the same network, 1 and 2 threads.
# usage: bench/vqgan_bench.sh [BUILD_DIR]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-$root/build}"
"$build/bench/vqgan_bench"
# PyTorch's own OpenBLAS settings must not be slowed by this machine's safety overrides.
for threads in 1 2; do
  env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE /usr/bin/python3 "$root/bench/vqgan_torch_peer.py" "$threads" 448
done
