#include "components/logger/recorder.h"

#include <chrono>
#include <cmath>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/rtps/common/SerializedPayload.h>
#include <iomanip>

#include "UniwmPubSubTypes.h"
#include "components/common/conversions.h"
#include "components/common/raw_type.h"
#include "components/common/topics.h"
#include "idl_text.h"

namespace uniwm::components {

using namespace eprosima::fastdds::dds;

struct Recorder::Subscription : public DataReaderListener {
  Recorder* owner = nullptr;
  std::uint16_t channel = 0;
  std::string topic;
  DataReader* reader = nullptr;
  void on_data_available(DataReader* r) override {
    for (;;) {
      RawSample s;
      SampleInfo info;
      if (r->take_next_sample(&s, &info) != ReturnCode_t::RETCODE_OK) break;
      if (!info.valid_data) continue;
      const std::uint64_t pub = static_cast<std::uint64_t>(info.source_timestamp.seconds()) * 1000000000ull + info.source_timestamp.nanosec();
      owner->on_sample(channel, topic, std::move(s.bytes), pub);
    }
  }
};

Recorder::Recorder(Participant& p, const std::filesystem::path& dir)
    : participant_(p), path_(recording::next_free_recording(dir, "uniwm")), mcap_(path_, "uniwm-logger") {
  text_.open(dir / "trajectory.log", std::ios::app);
  std::map<std::string, std::uint16_t> schemas;
  for (const auto& t : all_topics()) {
    auto [it, fresh] = schemas.try_emplace(t.idl_type, 0);
    if (fresh) it->second = mcap_.add_schema(t.idl_type, "omgidl", uniwm::msg::kIdlText);
    auto sub = std::make_unique<Subscription>();
    sub->owner = this;
    sub->topic = t.topic;
    sub->channel = mcap_.add_channel(it->second, t.topic, "cdr", {{"dds_type", t.dds_type}});
    subs_.push_back(std::move(sub));
  }
  // Readers only once every channel exists: samples may arrive at once.
  for (std::size_t i = 0; i < subs_.size(); ++i) {
    const auto& t = all_topics()[i];
    // Bulk (K/V) topics best effort, so a slow recorder never holds the system back, and bounded
    // like KvBlock. They come through the shared-memory transport, not by data-sharing: a killed
    // data-sharing reader can stall its writers in Fast DDS 2.9 (deploy/fastdds/qos.xml).
    const bool bulk = t.channel == Channel::Bulk;
    const std::uint32_t bound = bulk ? uniwm::msg::KvBlockPubSubType().m_typeSize : 0;
    subs_[i]->reader = p.create_reader(p.raw_topic(t.topic, t.dds_type, bound), t.channel, subs_[i].get(), bulk);
  }
}

Recorder::~Recorder() {
  for (auto& s : subs_) participant_.delete_reader(s->reader);
  close();
}

std::uint64_t Recorder::messages() const {
  std::lock_guard lock(mutex_);
  return mcap_.messages();
}

void Recorder::close() {
  std::lock_guard lock(mutex_);
  mcap_.close();
  text_.flush();
}

void Recorder::on_sample(std::uint16_t channel, const std::string& topic, std::vector<unsigned char>&& bytes, std::uint64_t pub) {
  const auto now = static_cast<std::uint64_t>(
      std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch()).count());
  std::string line;
  if (topic == "uniwm/trajectory" || topic == "uniwm/episode") {
    eprosima::fastrtps::rtps::SerializedPayload_t payload(static_cast<uint32_t>(bytes.size()));
    std::memcpy(payload.data, bytes.data(), bytes.size());
    payload.length = static_cast<uint32_t>(bytes.size());
    std::ostringstream o;
    o << std::fixed << std::setprecision(3);
    if (topic == "uniwm/trajectory") {
      uniwm::msg::TrajectoryRecord r;
      if (uniwm::msg::TrajectoryRecordPubSubType().deserialize(&payload, &r)) {
        const auto pose = from_pose_msg(r.pose());
        o << "episode " << r.episode() << " step " << r.step() << (r.stop() ? " Stop" : "") << " action " << r.action()[0] << " "
          << r.action()[1] << " " << r.action()[2] << " pose " << pose.x << " " << pose.y << " " << pose.yaw << " (" << r.seconds() << " s)";
      }
    } else {
      uniwm::msg::EpisodeControl e;
      if (uniwm::msg::EpisodeControlPubSubType().deserialize(&payload, &e))
        o << "episode " << e.episode() << (e.command() == uniwm::msg::EPISODE_START ? " start " : " end ") << e.dataset() << "/"
          << e.trajectory() << " " << e.variant();
    }
    line = o.str();
  }
  std::lock_guard lock(mutex_);
  recording::McapMessage m;
  m.channel_id = channel;
  m.sequence = ++sequence_;
  m.log_time = now;
  m.publish_time = pub;
  m.data.assign(bytes.begin(), bytes.end());
  mcap_.write(m);
  // Each message reaches the kernel before the next is taken: a killed logger loses at most the
  // record it was writing (read_mcap with McapEnd::MayBeCut reads the rest).
  mcap_.flush();
  if (!line.empty()) text_ << line << "\n" << std::flush;
}

}  // namespace uniwm::components
