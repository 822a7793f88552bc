#pragma once
// Which participants serve a request/reply service, as a client sees them: a server is a
// participant with both a reader on the request topic and a writer on the reply topic. A
// logger or gateway also reads the request topic but writes no replies, so its (re)start is not
// a new server (a client would otherwise re-issue its outstanding request, K/V blocks and all,
// each time a recorder joins).
#include <chrono>
#include <condition_variable>
#include <fastdds/rtps/common/GuidPrefix_t.hpp>
#include <map>
#include <mutex>
#include <string>

#include "components/common/endpoints.h"

namespace uniwm::components {

class ServerPresence {
 public:
  using Prefix = eprosima::fastrtps::rtps::GuidPrefix_t;
  struct Change {
    bool appeared = false;  // a participant became a server
    bool all_gone = false;  // the last server stopped being one
  };

  Change request_reader(const Prefix& p, bool matched) { return update(readers_, p, matched); }
  Change reply_writer(const Prefix& p, bool matched) { return update(writers_, p, matched); }

  int servers() const {
    std::lock_guard lock(mutex_);
    return count();
  }
  // What this client has seen of each half, for an error: "request readers in pid 41 x2; reply
  // writers in none" says the server's reply writer never matched.
  std::string describe() const {
    std::lock_guard lock(mutex_);
    return "request readers in " + describe_pids(readers_) + "; reply writers in " + describe_pids(writers_);
  }
  // Whether any participant matched each half, server or not (a recorder reads requests too).
  bool any_request_reader() const {
    std::lock_guard lock(mutex_);
    return !readers_.empty();
  }
  bool any_reply_writer() const {
    std::lock_guard lock(mutex_);
    return !writers_.empty();
  }
  // Forgets one half's matches, for when the local endpoint behind them is replaced (a new
  // endpoint hears of every match afresh).
  void forget_request_readers() { forget(readers_); }
  void forget_reply_writers() { forget(writers_); }
  bool wait_for_servers(int n, std::chrono::milliseconds timeout) {
    std::unique_lock lock(mutex_);
    return cv_.wait_for(lock, timeout, [&] { return count() >= n; });
  }

 private:
  Change update(std::map<Prefix, int>& endpoints, const Prefix& p, bool matched) {
    Change c;
    {
      std::lock_guard lock(mutex_);
      const int before = count();
      const bool was = serves(p);
      int& n = endpoints[p];
      n += matched ? 1 : -1;
      if (n <= 0) endpoints.erase(p);
      c.appeared = !was && serves(p);
      c.all_gone = before > 0 && count() == 0;
    }
    cv_.notify_all();
    return c;
  }
  void forget(std::map<Prefix, int>& endpoints) {
    std::lock_guard lock(mutex_);
    endpoints.clear();
  }
  bool serves(const Prefix& p) const { return readers_.count(p) && writers_.count(p); }
  int count() const {
    int n = 0;
    for (const auto& [p, k] : readers_) n += writers_.count(p) ? 1 : 0;
    return n;
  }

  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::map<Prefix, int> readers_, writers_;  // matched endpoints per participant
};

}  // namespace uniwm::components
