#pragma once
// The memory node's request handler: the durable cross-step bank (memory/memory_log.h) and
// fusion (top-k cosine, temporal decay). An append is on disk before it is acknowledged.
#include "components/common/remote_components.h"
#include <map>

#include "memory/memory_log.h"

namespace uniwm::components {

using MemoryServer = ServiceServer<uniwm::msg::MemoryRequestPubSubType, uniwm::msg::MemoryReplyPubSubType>;

class MemoryService {
 public:
  MemoryService(const std::filesystem::path& log, memory::MemoryConfig config, int kv_heads);
  MemoryServer::Answer handle(const uniwm::msg::MemoryRequest& rq, std::vector<worldmodel::LayerKv>&& kv);
  const memory::MemoryLog& log() const { return log_; }
  const memory::MemoryConfig& fusion() const { return config_; }

 private:
  memory::MemoryLog log_;
  // Per episode, the current entry of the last FUSE: what an APPEND by reference stores.
  std::map<std::uint64_t, memory::IntraStepMemory> fused_current_;
  memory::MemoryConfig config_;
  int kv_heads_;
};

}  // namespace uniwm::components
