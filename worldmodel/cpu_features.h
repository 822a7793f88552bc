#pragma once
// Whether this process may use the CPU's BF16 instructions: what the hardware has, capped by
// ONEDNN_MAX_CPU_ISA (oneDNN's documented switch, so one variable turns the BF16 path off for a
// run or a test).
namespace uniwm::worldmodel {

bool cpu_runs_bf16();  // AVX-512 BF16 (vdpbf16ps, oneDNN's avx512_core_bf16)

}  // namespace uniwm::worldmodel
