#pragma once
// Typed writer and reader over a Participant. The reader queues every sample it takes with its
// SampleInfo (which carries the DDS sample identities request/reply needs), optionally at most so
// many per sending participant; the writer and the reader count matched endpoints and can notify, with the
// other side's participant, each time one matches or goes (a replacement server).
#include <chrono>
#include <condition_variable>
#include <deque>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/rtps/common/InstanceHandle.h>
#include <fastrtps/rtps/common/WriteParams.h>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <utility>

#include "components/common/participant.h"
#include "worldmodel/error.h"

namespace uniwm::components {

// The process id of a participant on this host: Fast DDS 2.9 puts the low 16 bits of the pid
// in GUID prefix bytes 4-5. For error messages.
inline unsigned pid_of(const eprosima::fastrtps::rtps::GuidPrefix_t& p) {
  return p.value[4] | (static_cast<unsigned>(p.value[5]) << 8);
}

// "pid 4242 x2, pid 4243" for a count of endpoints per participant; "none" when empty.
inline std::string describe_pids(const std::map<eprosima::fastrtps::rtps::GuidPrefix_t, int>& peers) {
  std::string out;
  for (const auto& [p, n] : peers)
    out += (out.empty() ? "pid " : ", pid ") + std::to_string(pid_of(p)) + (n > 1 ? " x" + std::to_string(n) : "");
  return out.empty() ? "none" : out;
}

// The participants of the endpoints matched on the other side, and who wants to hear of each
// change. A subscriber first hears of every participant already matched (an endpoint in the
// same participant matches while it is still being created, before anyone could subscribe).
//
// Fast DDS 2.9.1 updates an endpoint's matched status without a lock, and a participant's
// removal (lease expiry, on the event thread) unmatches outside the discovery mutex that
// serializes new matches: two changes at once can reach the listener as one change of 0 or +-2
// naming one peer. Such a change cannot be attributed, so it is counted (see describe()).
class MatchedPeers {
 public:
  using Prefix = eprosima::fastrtps::rtps::GuidPrefix_t;
  using Listener = std::function<void(const Prefix&, bool matched)>;
  // One matched-status callback: `change` is its current_count_change (+1 or -1 unless coalesced).
  void update(const Prefix& p, int change) {
    std::lock_guard lock(mutex_);
    if (change != 1 && change != -1) ++coalesced_;
    if (change == 0) return;
    const bool matched = change > 0;
    int& n = peers_[p];
    n += matched ? 1 : -1;
    if (n <= 0) peers_.erase(p);
    if (listener_) listener_(p, matched);  // under the lock: changes reach it in order
  }
  std::string describe() const {
    std::lock_guard lock(mutex_);
    return describe_pids(peers_) +
           (coalesced_ ? " (" + std::to_string(coalesced_) + " coalesced matched-status changes: counts may be off)" : "");
  }
  // Whether participant p has a matched endpoint here; true too once a coalesced change has made
  // the record uncertain, so that a caller that skips absent peers never skips a present one.
  bool may_contain(const Prefix& p) const {
    std::lock_guard lock(mutex_);
    return coalesced_ > 0 || peers_.count(p) > 0;
  }
  // The participants with a matched endpoint here now.
  std::set<Prefix> participants() const {
    std::lock_guard lock(mutex_);
    std::set<Prefix> out;
    for (const auto& [p, n] : peers_) out.insert(p);
    return out;
  }
  void subscribe(Listener f) {
    std::lock_guard lock(mutex_);
    listener_ = std::move(f);
    for (const auto& [p, n] : peers_)
      for (int i = 0; i < n; ++i) listener_(p, true);
  }

 private:
  mutable std::mutex mutex_;
  std::map<Prefix, int> peers_;
  int coalesced_ = 0;
  Listener listener_;
};

template <class PubSubType>
class Writer : private eprosima::fastdds::dds::DataWriterListener {
 public:
  using Sample = typename PubSubType::type;

  Writer(Participant& p, const std::string& topic, Channel channel) : participant_(p) {
    writer_ = p.create_writer(p.template topic<PubSubType>(topic), channel, this);
  }
  ~Writer() override { participant_.delete_writer(writer_); }

  // Writes; params (when given) carry related_sample_identity in and the sample identity out.
  void write(const Sample& s, eprosima::fastrtps::rtps::WriteParams* params = nullptr,
             std::chrono::milliseconds patience = std::chrono::seconds(10)) {
    auto* data = const_cast<Sample*>(&s);
    // A sample past a bounded type's bound would fail to serialize on every retry (the generated
    // code does not check bounds): refuse it at once, naming the sizes.
    const auto& type = writer_->get_type();
    if (type->is_bounded()) {
      const std::uint32_t bytes = type->getSerializedSizeProvider(data)();
      if (bytes > type->m_typeSize)
        throw Error("DDS: a sample of " + std::to_string(bytes) + " serialized bytes exceeds the bound of " +
                    std::to_string(type->m_typeSize) + " on '" + writer_->get_topic()->get_name() + "'");
    }
    // A full history (readers have not acknowledged yet, or a dead reader awaits its lease
    // expiry) makes write fail at once with data-sharing: retry for a while before giving up.
    const auto end = std::chrono::steady_clock::now() + patience;
    bool ok = false;
    while (!(ok = params ? writer_->write(data, *params) : writer_->write(data)) && std::chrono::steady_clock::now() < end)
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    if (!ok)
      throw Error("DDS: write on '" + writer_->get_topic()->get_name() + "' failed (sample too large, or history full; readers matched in " +
                  peers_.describe() + ")");
  }
  int matched() const {
    std::lock_guard lock(mutex_);
    return matched_;
  }
  // Blocks until at least `n` readers are matched or the timeout passes.
  bool wait_for_readers(int n, std::chrono::milliseconds timeout) {
    std::unique_lock lock(mutex_);
    return cv_.wait_for(lock, timeout, [&] { return matched_ >= n; });
  }
  // Called (from a DDS thread) each time a reader matches (true) or is unmatched (false), with
  // the reader's participant.
  void on_reader_matched(MatchedPeers::Listener f) { peers_.subscribe(std::move(f)); }
  // Whether a reader of participant p is (or may be) matched: a sample written now can reach it.
  bool may_reach(const eprosima::fastrtps::rtps::GuidPrefix_t& p) const { return peers_.may_contain(p); }
  // The participants of the readers matched now, and the same for an error message.
  std::set<MatchedPeers::Prefix> matched_participants() const { return peers_.participants(); }
  std::string describe_matched() const { return peers_.describe(); }
  eprosima::fastdds::dds::DataWriter* get() const { return writer_; }

 private:
  void on_publication_matched(eprosima::fastdds::dds::DataWriter*,
                              const eprosima::fastdds::dds::PublicationMatchedStatus& s) override {
    {
      std::lock_guard lock(mutex_);
      matched_ = s.current_count;
    }
    cv_.notify_all();
    peers_.update(eprosima::fastrtps::rtps::iHandle2GUID(s.last_subscription_handle).guidPrefix, s.current_count_change);
  }

  Participant& participant_;
  eprosima::fastdds::dds::DataWriter* writer_ = nullptr;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  int matched_ = 0;
  MatchedPeers peers_;
};

template <class PubSubType>
class Reader : private eprosima::fastdds::dds::DataReaderListener {
 public:
  using Sample = typename PubSubType::type;
  struct Received {
    Sample sample;
    eprosima::fastdds::dds::SampleInfo info;
  };

  // With a handler, samples go to it (on a DDS thread) instead of the queue.
  Reader(Participant& p, const std::string& topic, Channel channel, std::function<void(Received&&)> handler = {})
      : participant_(p), handler_(std::move(handler)) {
    reader_ = p.create_reader(p.template topic<PubSubType>(topic), channel, this);
  }
  ~Reader() override {
    participant_.delete_reader(reader_);
  }

  std::optional<Received> take(std::chrono::milliseconds timeout) {
    std::unique_lock lock(mutex_);
    if (!cv_.wait_for(lock, timeout, [&] { return !queue_.empty() || closed_; }) || queue_.empty()) return std::nullopt;
    Received r = std::move(queue_.front());
    queue_.pop_front();
    if (max_per_sender_) {
      auto it = queued_by_sender_.find(r.info.sample_identity.writer_guid().guidPrefix);
      if (it != queued_by_sender_.end() && --it->second == 0) queued_by_sender_.erase(it);
    }
    return r;
  }
  void close() {
    {
      std::lock_guard lock(mutex_);
      closed_ = true;
    }
    cv_.notify_all();
  }
  int matched() const {
    std::lock_guard lock(mutex_);
    return matched_;
  }
  bool wait_for_writers(int n, std::chrono::milliseconds timeout) {
    std::unique_lock lock(mutex_);
    return cv_.wait_for(lock, timeout, [&] { return matched_ >= n; });
  }
  eprosima::fastdds::dds::DataReader* get() const { return reader_; }
  // From now on, a sample whose participant already has `n` samples queued is dropped (and
  // counted), so that one sender flooding the topic neither grows the queue without bound nor
  // pushes out another's samples. 0: no limit.
  void limit_queued_per_sender(std::size_t n) {
    std::lock_guard lock(mutex_);
    max_per_sender_ = n;
  }
  std::uint64_t dropped() const {
    std::lock_guard lock(mutex_);
    return dropped_;
  }
  // From now on, only samples for which `keep(info)` holds are queued (the others are taken and
  // dropped on the DDS thread, uncounted): e.g. a client's replies among those to every client.
  void accept_only(std::function<bool(const eprosima::fastdds::dds::SampleInfo&)> keep) {
    std::lock_guard lock(mutex_);
    keep_ = std::move(keep);
  }
  // Called (from a DDS thread) each time a writer matches (true) or is unmatched (false), with
  // the writer's participant.
  void on_writer_matched(MatchedPeers::Listener f) { peers_.subscribe(std::move(f)); }
  // The participants of the writers matched now, and the same for an error message.
  std::set<MatchedPeers::Prefix> matched_participants() const { return peers_.participants(); }
  std::string describe_matched() const { return peers_.describe(); }
  // Called (from a DDS thread) with the number of live writers each time it changes.
  void on_liveliness(std::function<void(int alive)> f) {
    std::lock_guard lock(mutex_);
    on_liveliness_ = std::move(f);
  }

 private:
  void on_liveliness_changed(eprosima::fastdds::dds::DataReader*,
                             const eprosima::fastdds::dds::LivelinessChangedStatus& s) override {
    std::function<void(int)> notify;
    {
      std::lock_guard lock(mutex_);
      notify = on_liveliness_;
    }
    if (notify) notify(s.alive_count);
  }
  void on_data_available(eprosima::fastdds::dds::DataReader* r) override {
    for (;;) {
      Received got;
      if (r->take_next_sample(&got.sample, &got.info) != ReturnCode_t::RETCODE_OK) break;
      if (!got.info.valid_data) continue;
      if (handler_) {
        handler_(std::move(got));
        continue;
      }
      {
        std::lock_guard lock(mutex_);
        if (keep_ && !keep_(got.info)) continue;
        if (max_per_sender_) {
          std::size_t& queued = queued_by_sender_[got.info.sample_identity.writer_guid().guidPrefix];
          if (queued >= max_per_sender_) {
            ++dropped_;
            continue;
          }
          ++queued;
        }
        queue_.push_back(std::move(got));
      }
      cv_.notify_all();
    }
  }
  void on_subscription_matched(eprosima::fastdds::dds::DataReader*,
                               const eprosima::fastdds::dds::SubscriptionMatchedStatus& s) override {
    {
      std::lock_guard lock(mutex_);
      matched_ = s.current_count;
    }
    cv_.notify_all();
    peers_.update(eprosima::fastrtps::rtps::iHandle2GUID(s.last_publication_handle).guidPrefix, s.current_count_change);
  }

  Participant& participant_;
  std::function<void(Received&&)> handler_;
  eprosima::fastdds::dds::DataReader* reader_ = nullptr;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<Received> queue_;
  std::size_t max_per_sender_ = 0;
  std::function<bool(const eprosima::fastdds::dds::SampleInfo&)> keep_;
  std::map<eprosima::fastrtps::rtps::GuidPrefix_t, std::size_t> queued_by_sender_;
  std::uint64_t dropped_ = 0;
  bool closed_ = false;
  int matched_ = 0;
  std::function<void(int)> on_liveliness_;
  MatchedPeers peers_;
};

}  // namespace uniwm::components
