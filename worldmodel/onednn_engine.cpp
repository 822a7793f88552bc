#include "worldmodel/onednn_engine.h"

namespace uniwm::worldmodel {

const dnnl::engine& onednn_engine() {
  static const dnnl::engine engine(dnnl::engine::kind::cpu, 0);
  return engine;
}

}  // namespace uniwm::worldmodel
