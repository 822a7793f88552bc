#include "worldmodel/cpu_features.h"

#include <dnnl.hpp>

namespace uniwm::worldmodel {
namespace {

// oneDNN's ISA values are nested bit sets: an ISA includes another when it holds all its bits.
bool effective_isa_includes(dnnl::cpu_isa isa) {
  static const auto effective = static_cast<unsigned>(dnnl::get_effective_cpu_isa());
  const auto wanted = static_cast<unsigned>(isa);
  return (effective & wanted) == wanted;
}

}  // namespace

bool cpu_runs_bf16() { return effective_isa_includes(dnnl::cpu_isa::avx512_core_bf16); }

}  // namespace uniwm::worldmodel
