// libFuzzer target for the pickle reader: any bytes give a value or a uniwm::Error, never a
// crash, hang or out-of-bounds read. Build with -DUNIWM_FUZZ=ON and clang (see fuzz/README.md).
#include <cstddef>
#include <cstdint>

#include "dataset/pickle.h"
#include "worldmodel/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  try {
    uniwm::dataset::load_pickle({data, size}, "fuzz.pkl");
  } catch (const uniwm::Error&) {
  }
  return 0;
}
