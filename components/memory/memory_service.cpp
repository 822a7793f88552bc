#include "components/memory/memory_service.h"

#include "worldmodel/error.h"

namespace uniwm::components {

MemoryService::MemoryService(const std::filesystem::path& log, memory::MemoryConfig config, int kv_heads)
    : log_(log), config_(std::move(config)), kv_heads_(kv_heads) {}

MemoryServer::Answer MemoryService::handle(const uniwm::msg::MemoryRequest& rq, std::vector<worldmodel::LayerKv>&& kv) {
  MemoryServer::Answer a;
  const std::uint64_t ep = rq.episode();
  memory::IntraStepMemory entry;
  entry.step = rq.step();
  entry.layers = std::move(kv);
  switch (rq.op()) {
    case uniwm::msg::MEMORY_RESET:
      log_.reset(ep, rq.request_id());
      break;
    case uniwm::msg::MEMORY_FUSE: {
      if (!log_.knows(ep)) throw Error("memory request: unknown episode " + std::to_string(ep) + " (send RESET first)");
      memory::MemoryLog::validate(entry, &log_.bank(ep));
      const auto fused = memory::fuse(entry, log_.bank(ep), config_);
      a.blocks = to_blocks(fused.layers, {rq.request_id(), ep, rq.step(), 0, kv_heads_});
      break;
    }
    case uniwm::msg::MEMORY_APPEND:
      if (!log_.knows(ep)) throw Error("memory request: unknown episode " + std::to_string(ep) + " (send RESET first)");
      log_.append(ep, entry, rq.request_id());
      break;
    case uniwm::msg::MEMORY_STATS:
      break;
    default:
      throw Error("memory request: unknown op " + std::to_string(rq.op()));
  }
  a.reply.entries(static_cast<uint32_t>(log_.bank(ep).size()));
  return a;
}

}  // namespace uniwm::components
