#include "components/memory/memory_service.h"

#include "components/common/conversions.h"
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
      fused_current_.erase(ep);
      break;
    case uniwm::msg::MEMORY_FUSE: {
      if (!log_.knows(ep)) throw UnknownEpisode("memory request: unknown episode " + std::to_string(ep) + " (send RESET first)");
      memory::MemoryLog::validate(entry, &log_.bank(ep));
      const memory::FusionPlan plan = memory::plan_fusion(entry, log_.bank(ep), config_);
      if (rq.want_kv()) {
        a.blocks = to_blocks(memory::apply_fusion(entry, log_.bank(ep), plan).layers, {rq.request_id(), ep, rq.step(), 0, kv_heads_});
      } else {
        a.reply.fused_layers(static_cast<std::uint32_t>(plan.per_layer.size()));
        a.reply.current_factor(plan.current_factor);
        for (std::size_t li = 0; li < plan.per_layer.size(); ++li)
          for (const auto& pick : plan.per_layer[li]) {
            uniwm::msg::FusionPick p;
            p.layer_index(static_cast<std::uint32_t>(li));
            p.step(pick.step);
            p.factor(pick.factor);
            a.reply.picks().push_back(p);
          }
      }
      fused_current_[ep] = std::move(entry);
      break;
    }
    case uniwm::msg::MEMORY_APPEND:
      if (!log_.knows(ep)) throw UnknownEpisode("memory request: unknown episode " + std::to_string(ep) + " (send RESET first)");
      if (!rq.by_reference()) {
        log_.append(ep, entry, rq.request_id());
      } else if (!log_.applied(rq.request_id())) {  // a re-issued append after a restart is done already
        auto it = fused_current_.find(ep);
        if (it == fused_current_.end() || it->second.step != rq.step())
          throw MissingReference("memory request: no current entry of step " + std::to_string(rq.step()) + " of episode " +
                                 std::to_string(ep) + " from a FUSE to append by reference");
        log_.append(ep, it->second, rq.request_id());
        fused_current_.erase(it);
      }
      break;
    case uniwm::msg::MEMORY_STATS:
      break;
    default:
      throw Error("memory request: unknown op " + std::to_string(rq.op()));
  }
  a.reply.entries(static_cast<uint32_t>(log_.bank(ep).size()));
  a.reply.fusion(to_msg(config_));
  return a;
}

}  // namespace uniwm::components
