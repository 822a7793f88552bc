#include "components/replay/verifier.h"

#include <cstring>
#include <fastdds/rtps/common/SerializedPayload.h>
#include <map>
#include <set>

#include "components/common/remote_components.h"
#include "recording/mcap.h"
#include "worldmodel/error.h"

namespace uniwm::components {

namespace {

template <class Type>
bool decode(const std::vector<std::uint8_t>& bytes, typename Type::type& out) {
  eprosima::fastrtps::rtps::SerializedPayload_t payload(static_cast<uint32_t>(bytes.size()));
  std::memcpy(payload.data, bytes.data(), bytes.size());
  payload.length = static_cast<uint32_t>(bytes.size());
  return Type().deserialize(&payload, &out);
}

struct Recorded {
  std::map<std::uint64_t, std::vector<uniwm::msg::KvBlock>> request_kv, reply_kv;
  std::map<std::uint64_t, std::vector<std::uint8_t>> replies;
};

std::vector<worldmodel::LayerKv> assemble(const std::vector<uniwm::msg::KvBlock>& blocks, std::uint64_t id, std::uint32_t count) {
  KvAssembler a;
  for (const auto& b : blocks) a.add(b);
  return a.take(id, count, std::chrono::milliseconds(1));
}

// Whether every earlier request whose K/V this one names by reference (its fused memory's
// extracts, or the memory of request memory_ref) was re-issued: a recording that started late
// lacks the first ones, and the fresh server would answer "missing reference".
bool references_issued(const uniwm::msg::BackboneRequest& rq, const std::set<std::uint64_t>& issued) {
  if (rq.kv_blocks() == 0 && rq.memory_ref() != 0 && rq.memory_parts().empty() && !issued.count(rq.memory_ref())) return false;
  for (const auto& part : rq.memory_parts())
    if (!issued.count(part.origin())) return false;
  return true;
}
bool references_issued(const uniwm::msg::MemoryRequest&, const std::set<std::uint64_t>&) { return true; }

template <class Client, class ReqType, class RepType>
bool verify_one(Client& client, const typename ReqType::type& rq, std::uint32_t kv_in, const Recorded& rec, const CallOptions& call,
                VerifyReport& r, std::set<std::uint64_t>& issued, const std::string& service,
                const std::function<std::string(const typename RepType::type&, const typename RepType::type&)>& compare) {
  const auto id = rq.request_id();
  const auto rep_bytes = rec.replies.find(id);
  auto req_kv = rec.request_kv.find(id);
  const std::vector<uniwm::msg::KvBlock> none;
  const auto& blocks = req_kv == rec.request_kv.end() ? none : req_kv->second;
  if (!references_issued(rq, issued)) {  // it names K/V of a request the recording lacks
    ++r.skipped;
    return false;
  }
  try {
    if (kv_in) assemble(blocks, id, kv_in);  // the request's own K/V must be complete to re-issue it
  } catch (const Error&) {
    ++r.skipped;
    return false;
  }
  // The recorder takes K/V best effort: a reply may be incomplete in the recording. The request
  // is still re-issued, so that the fresh server holds what later requests name by reference
  // (an extract), but its reply is not compared.
  typename RepType::type recorded;
  std::vector<worldmodel::LayerKv> recorded_kv;
  bool comparable = rep_bytes != rec.replies.end() && decode<RepType>(rep_bytes->second, recorded);
  try {
    if (comparable && recorded.kv_blocks()) {
      auto it = rec.reply_kv.find(id);
      if (it == rec.reply_kv.end()) throw Error("missing");
      recorded_kv = assemble(it->second, id, recorded.kv_blocks());
    }
  } catch (const Error&) {
    comparable = false;
  }
  const auto got = client.call(rq, blocks, call);
  issued.insert(id);
  if (!comparable) {
    ++r.skipped;
    return false;
  }
  ++r.requests;
  std::string diff = compare(got.reply, recorded);
  if (diff.empty() && !same_kv(got.kv, recorded_kv)) diff = "K/V differ";
  if (diff.empty()) ++r.identical;
  else r.differences.push_back(service + " request " + std::to_string(id) + ": " + diff);
  return true;
}

}  // namespace

VerifyReport verify_recording(Participant& p, const std::filesystem::path& file, double timeout_s) {
  const recording::McapFile f = recording::read_mcap(file, recording::McapEnd::MayBeCut);
  std::map<std::uint16_t, std::string> topic;
  for (const auto& [id, ch] : f.channels) topic[id] = ch.topic;
  Recorded rec;
  for (const auto& m : f.messages) {
    const std::string& t = topic.at(m.channel_id);
    if (t == "rq/uniwm/backboneKv" || t == "rq/uniwm/memoryKv" || t == "rr/uniwm/backboneKv" || t == "rr/uniwm/memoryKv") {
      uniwm::msg::KvBlock b;
      if (!decode<uniwm::msg::KvBlockPubSubType>(m.data, b)) continue;
      (t.rfind("rq/", 0) == 0 ? rec.request_kv : rec.reply_kv)[b.request_id()].push_back(std::move(b));
    } else if (t == "rr/uniwm/backboneReply") {
      uniwm::msg::BackboneReply r;
      if (decode<uniwm::msg::BackboneReplyPubSubType>(m.data, r)) rec.replies.try_emplace(r.request_id(), m.data);
    } else if (t == "rr/uniwm/memoryReply") {
      uniwm::msg::MemoryReply r;
      if (decode<uniwm::msg::MemoryReplyPubSubType>(m.data, r)) rec.replies.try_emplace(r.request_id(), m.data);
    }
  }
  CallOptions call;
  call.timeout = std::chrono::milliseconds(static_cast<long>(timeout_s * 1000));
  BackboneClient backbone(p, kBackboneService);
  MemoryClient memory(p, kMemoryService);
  const auto wait = std::chrono::milliseconds(static_cast<long>(timeout_s * 1000));
  if (!backbone.wait_for_server(wait)) throw Error("replay --verify: no uniwm-backbone answered");
  if (!memory.wait_for_server(wait)) throw Error("replay --verify: no uniwm-memory answered");
  VerifyReport r;
  r.cut = f.cut;
  std::map<std::uint64_t, bool> seen;
  std::set<std::uint64_t> broken, reset;  // a request re-issued during the recording appears twice
  std::set<std::uint64_t> issued;
  for (const auto& m : f.messages) {
    const std::string& t = topic.at(m.channel_id);
    if (t == "rq/uniwm/backboneRequest") {
      uniwm::msg::BackboneRequest rq;
      if (!decode<uniwm::msg::BackboneRequestPubSubType>(m.data, rq) || seen[rq.request_id()]) continue;
      seen[rq.request_id()] = true;
      verify_one<BackboneClient, uniwm::msg::BackboneRequestPubSubType, uniwm::msg::BackboneReplyPubSubType>(
          backbone, rq, rq.kv_blocks(), rec, call, r, issued, "backbone", [](const auto& got, const auto& want) -> std::string {
            if (got.status() != want.status()) return "status " + std::to_string(got.status()) + " vs " + std::to_string(want.status());
            if (got.tokens() != want.tokens()) return "tokens differ";
            return "";
          });
    } else if (t == "rq/uniwm/memoryRequest") {
      uniwm::msg::MemoryRequest rq;
      if (!decode<uniwm::msg::MemoryRequestPubSubType>(m.data, rq) || seen[rq.request_id()]) continue;
      seen[rq.request_id()] = true;
      // Once one of an episode's memory requests cannot be re-issued, its bank differs from the
      // recorded one: the rest of that episode is not comparable.
      // A recording that starts mid-episode (the recorder joined late) has no RESET for it.
      if (rq.op() == uniwm::msg::MEMORY_RESET) reset.insert(rq.episode());
      if (broken.count(rq.episode()) || !reset.count(rq.episode())) {
        ++r.skipped;
        continue;
      }
      const bool done = verify_one<MemoryClient, uniwm::msg::MemoryRequestPubSubType, uniwm::msg::MemoryReplyPubSubType>(
          memory, rq, rq.kv_blocks(), rec, call, r, issued, "memory", [](const auto& got, const auto& want) -> std::string {
            if (got.status() != want.status()) return "status " + std::to_string(got.status()) + " vs " + std::to_string(want.status());
            if (got.entries() != want.entries()) return "bank size " + std::to_string(got.entries()) + " vs " + std::to_string(want.entries());
            return "";
          });
      if (!done) broken.insert(rq.episode());
    }
  }
  return r;
}

}  // namespace uniwm::components
