#include "components/replay/replayer.h"

#include <chrono>
#include <map>
#include <thread>

#include "components/common/raw_type.h"
#include "components/common/topics.h"
#include "recording/mcap.h"
#include "worldmodel/error.h"

namespace uniwm::components {

ReplayStats replay_mcap(Participant& p, const std::filesystem::path& file, const ReplayOptions& o) {
  if (o.rate < 0) throw UsageError("replay: --rate must be >= 0");
  // Validated before anything is sent; a recording cut by a killed recorder is replayed up to the cut.
  const recording::McapFile f = recording::read_mcap(file, recording::McapEnd::MayBeCut);
  std::map<std::uint16_t, eprosima::fastdds::dds::DataWriter*> writers;
  for (const auto& [id, ch] : f.channels) {
    if (!o.topics.empty() && !o.topics.count(ch.topic)) continue;
    if (ch.message_encoding != "cdr") throw Error(file.string() + ": channel " + ch.topic + " is not cdr-encoded");
    auto it = ch.metadata.find("dds_type");
    if (it == ch.metadata.end()) throw Error(file.string() + ": channel " + ch.topic + " has no dds_type metadata");
    Channel kind = Channel::Control;
    for (const auto& t : all_topics())
      if (t.topic == ch.topic) kind = t.channel;
    writers[id] = p.create_writer(p.raw_topic(ch.topic, it->second), kind == Channel::Bulk ? Channel::Control : kind, nullptr);
  }
  for (const auto& t : o.topics) {
    bool found = false;
    for (const auto& [id, ch] : f.channels) found |= ch.topic == t;
    if (!found) throw UsageError("replay: topic '" + t + "' is not in " + file.string());
  }
  // Up to wait_for_readers_s for every topic to have a subscriber (none may ever come).
  const auto wait_end = std::chrono::steady_clock::now() + std::chrono::milliseconds(static_cast<long>(o.wait_for_readers_s * 1000));
  for (auto& [id, w] : writers) {
    eprosima::fastdds::dds::PublicationMatchedStatus st;
    while (std::chrono::steady_clock::now() < wait_end && (w->get_publication_matched_status(st), st.current_count == 0))
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ReplayStats s;
  s.cut = f.cut;
  s.channels = writers.size();
  const auto t0 = std::chrono::steady_clock::now();
  const std::uint64_t first = f.messages.empty() ? 0 : f.messages.front().log_time;
  for (const auto& m : f.messages) {
    auto w = writers.find(m.channel_id);
    if (w == writers.end()) continue;
    if (o.rate > 0) {
      const auto due = t0 + std::chrono::nanoseconds(static_cast<long long>(static_cast<double>(m.log_time - first) / o.rate));
      std::this_thread::sleep_until(due);
    }
    RawSample sample;
    sample.bytes.assign(m.data.begin(), m.data.end());
    if (!w->second->write(&sample)) throw Error("replay: write on " + f.channels.at(m.channel_id).topic + " failed");
    ++s.messages;
  }
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  for (auto& [id, w] : writers) {
    w->wait_for_acknowledgments(eprosima::fastrtps::Duration_t(5, 0));  // delivered before the writer goes
    p.delete_writer(w);
  }
  return s;
}

}  // namespace uniwm::components
