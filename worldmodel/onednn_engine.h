#pragma once
// The one oneDNN CPU engine this process's convolutions and matmuls run on.
#include <dnnl.hpp>

namespace uniwm::worldmodel {

const dnnl::engine& onednn_engine();

}  // namespace uniwm::worldmodel
