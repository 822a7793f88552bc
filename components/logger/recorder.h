#pragma once
// The logger's core: subscribes to every topic of the system with raw readers and writes each
// sample, as received, to an MCAP file (schema encoding omgidl, message encoding cdr, log and
// publish times); trajectory records and episode control also go to a human-readable log.
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <vector>

#include "components/common/participant.h"
#include "recording/mcap.h"

namespace uniwm::components {

class Recorder {
 public:
  // Records to the first free out_dir/uniwm[-N].mcap: a restarted logger keeps what its
  // predecessors recorded.
  Recorder(Participant& p, const std::filesystem::path& out_dir);
  const std::filesystem::path& path() const { return path_; }
  ~Recorder();
  std::uint64_t messages() const;
  void close();  // finishes the MCAP file

 private:
  struct Subscription;
  void on_sample(std::uint16_t channel, const std::string& topic, std::vector<unsigned char>&& bytes, std::uint64_t publish_ns);

  Participant& participant_;
  std::filesystem::path path_;
  mutable std::mutex mutex_;
  recording::McapWriter mcap_;
  std::ofstream text_;
  std::uint32_t sequence_ = 0;
  std::vector<std::unique_ptr<Subscription>> subs_;
};

}  // namespace uniwm::components
