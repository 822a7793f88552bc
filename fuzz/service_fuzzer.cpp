// libFuzzer targets for the request handlers of the backbone, memory and tokenizer nodes, fed as
// the nodes' servers feed them: a CDR request and the K/V blocks that came with it, assembled.
// Built once per service (UNIWM_FUZZ_SERVICE = 1 backbone, 2 memory, 3 tokenizer), over the
// committed default model ($UNIWM_FUZZ_MODEL, else models/default). Input: two bytes giving
// the request's length, the request's serialized payload, then KvBlock payloads, each after two
// length bytes. Any input must give an answer or a uniwm::Error, never a crash, a hang or
// unbounded memory.
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <unistd.h>
#include <vector>

#include "UniwmPubSubTypes.h"
#include "components/backbone/backbone_service.h"
#include "components/common/kv_blocks.h"
#include "components/memory/memory_service.h"
#include "components/tokenizer/tokenizer_service.h"
#include "planner/model_bundle.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"
#include "worldmodel/model_config.h"

namespace {

using eprosima::fastrtps::rtps::SerializedPayload_t;
namespace fs = std::filesystem;

fs::path model_dir() {
  const char* env = std::getenv("UNIWM_FUZZ_MODEL");
  return env && *env ? fs::path(env) : fs::path(UNIWM_SOURCE_DIR) / "models/default";
}

// Takes the next length-prefixed payload from [data, end) and decodes it; false at the end or on bytes that do not decode.
template <class PubSub>
bool next(const std::uint8_t*& data, const std::uint8_t* end, typename PubSub::type& value) {
  if (end - data < 2) return false;
  const std::size_t size = std::min<std::size_t>(data[0] | (data[1] << 8), static_cast<std::size_t>(end - data - 2));
  data += 2;
  SerializedPayload_t payload(static_cast<std::uint32_t>(size));
  if (size > 0) std::memcpy(payload.data, data, size);  // an empty payload has no buffer
  payload.length = static_cast<std::uint32_t>(size);
  data += size;
  try {
    return PubSub().deserialize(&payload, &value);
  } catch (...) {
    return false;
  }
}

// The K/V blocks after the request, through the servers' assembler (nothing waited for).
std::vector<uniwm::worldmodel::LayerKv> blocks(const std::uint8_t* data, const std::uint8_t* end, std::uint64_t request_id, std::uint32_t count) {
  uniwm::components::KvAssembler assembler;
  uniwm::msg::KvBlock block;
  while (next<uniwm::msg::KvBlockPubSubType>(data, end, block)) assembler.add(block);
  if (count == 0) return {};
  return assembler.take(request_id, count, std::chrono::milliseconds(0));
}

#if UNIWM_FUZZ_SERVICE == 1
using Request = uniwm::msg::BackboneRequestPubSubType;
struct Service {
  uniwm::planner::ModelBundle bundle = uniwm::planner::ModelBundle::load(model_dir(), {});
  uniwm::components::BackboneService service{bundle, std::size_t{64} << 20};
  void handle(const Request::type& rq, std::vector<uniwm::worldmodel::LayerKv>&& kv) { service.handle(rq, std::move(kv)); }
};
#elif UNIWM_FUZZ_SERVICE == 2
using Request = uniwm::msg::MemoryRequestPubSubType;
struct Service {
  fs::path log = fs::temp_directory_path() / ("uniwm_memory_fuzz_" + std::to_string(::getpid()) + ".log");
  uniwm::worldmodel::ModelConfig config = uniwm::worldmodel::ModelConfig::load(model_dir() / "config.json");
  std::unique_ptr<uniwm::components::MemoryService> service = make();
  std::unique_ptr<uniwm::components::MemoryService> make() {
    const auto settings = uniwm::worldmodel::read_json_file(model_dir() / "uniwm.json", "model settings").at("memory");
    return std::make_unique<uniwm::components::MemoryService>(log, uniwm::memory::MemoryConfig::from_json(settings, "uniwm.json"),
                                                              config.num_key_value_heads);
  }
  void handle(const Request::type& rq, std::vector<uniwm::worldmodel::LayerKv>&& kv) {
    service->handle(rq, std::move(kv));
    // Bounded: the log starts again past 64 MB (what a campaign of appends may leave behind).
    std::error_code ec;
    if (fs::file_size(log, ec) > (std::uintmax_t{64} << 20)) service.reset(), fs::remove(log), service = make();
  }
};
#elif UNIWM_FUZZ_SERVICE == 3
using Request = uniwm::msg::TokenizerRequestPubSubType;
struct Service {
  uniwm::components::TokenizerService service{model_dir()};
  void handle(const Request::type& rq, std::vector<uniwm::worldmodel::LayerKv>&&) { service.handle(rq); }
};
#else
#error "UNIWM_FUZZ_SERVICE must be 1 (backbone), 2 (memory) or 3 (tokenizer)"
#endif

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static Service service;
  const std::uint8_t* end = data + size;
  Request::type rq;
  if (!next<Request>(data, end, rq)) return 0;
  try {
    service.handle(rq, blocks(data, end, rq.request_id(), rq.kv_blocks()));
  } catch (const uniwm::Error&) {
  }
  return 0;
}
