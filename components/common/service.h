#pragma once
// Request/reply over DDS the way ROS 2 services do it (Fast DDS 2.9 has no RPC API): topics
// rq/<service>Request and rr/<service>Reply, the client's reply-reader GUID in the request's
// related_sample_identity, the request's sample identity in the reply's. K/V tensors that go
// with a message travel as KvBlocks on rq/<service>Kv and rr/<service>Kv, tagged with the
// application correlation id (request_id).
//
// Failover: writers assert liveliness (1 s lease), so a client learns within about a second that
// its server died. It re-issues an outstanding request (same request_id, same blocks) when a
// new server matches (a participant with a request reader and a reply writer: a recorder that
// only reads the requests is none) or becomes alive again, or no reply came within
// `resend_after`; servers answer a request id they have already answered from a cache, so
// re-issuing is idempotent. A send that fails (a full history) and a reply saying
// STATUS_INCOMPLETE (blocks missed) are re-issues too.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <functional>
#include <list>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <unistd.h>
#include <utility>
#include <vector>

#include "components/common/endpoints.h"
#include "components/common/kv_blocks.h"
#include "components/common/server_presence.h"

namespace uniwm::components {

struct CallOptions {
  std::chrono::milliseconds timeout{60000};      // give up after this long without a reply
  std::chrono::milliseconds resend_after{5000};  // re-issue when no reply came this long
  // How long one write may wait for a full history to drain (readers not yet acknowledging, or a
  // dead one awaiting its lease expiry) before that send counts as failed and is tried again.
  std::chrono::milliseconds write_patience{10000};
  // A reply saying STATUS_INCOMPLETE (the server missed some blocks) re-issues the request; off,
  // that reply is returned.
  bool reissue_incomplete = true;
};

// Thrown by a handler when a request names K/V (by reference) that the server does not hold,
// e.g. after a restart: the reply says STATUS_MISSING_REFERENCE and the client sends it in full.
class MissingReference : public Error {
 public:
  using Error::Error;
};

// Thrown by a handler for a request about an episode the server does not know: the reply says
// STATUS_UNKNOWN_EPISODE.
class UnknownEpisode : public Error {
 public:
  using Error::Error;
};

// Unique per client process: the high 32 bits identify the client, the low ones count.
std::uint64_t make_client_tag(const std::string& name);

template <class ReqType, class RepType>
class ServiceClient {
 public:
  using Request = typename ReqType::type;
  using Reply = typename RepType::type;
  struct Response {
    Reply reply;
    std::vector<worldmodel::LayerKv> kv;
  };

  ServiceClient(Participant& p, const std::string& service)
      : participant_(p),
        service_(service),
        tag_(make_client_tag(p.name() + "/" + service)),
        kv_out_(p, "rq/" + service + "Kv", Channel::Bulk),
        kv_in_(p, "rr/" + service + "Kv", Channel::Bulk, [this](auto&& r) {
          // Ours: this client's ids, or the one being awaited (replayed requests keep theirs).
          if ((r.sample.request_id() >> 32) == (tag_ >> 32) || r.sample.request_id() == awaiting_) assembler_.add(r.sample);
        }) {
    open_requests();
    open_replies();
  }
  std::uint64_t next_request_id() { return tag_ | (++counter_ & 0xffffffffull); }
  const std::string& service() const { return service_; }
  // Where events (re-issued requests, lost servers, fallbacks) are logged; set it before calls.
  void set_event_log(std::function<void(const std::string&)> f) {
    std::lock_guard lock(event_mutex_);
    event_log_ = std::move(f);
  }
  void event(const std::string& message) {
    std::lock_guard lock(event_mutex_);
    if (event_log_) event_log_(message);
  }
  // Waits for a server. When none has been whole for `rematch_after` although endpoints of
  // either half matched, the client replaces its request writer and reply reader: the new ones
  // are announced (and, with DDS Security, keyed) afresh and learn every match anew. That
  // undoes two stalls seen here (docs/RELIABILITY.md): Fast DDS Security leaving one endpoint
  // pair of two authenticated participants unmatched for good, and a match reported together
  // with a dead server's unmatch as one change of 0, which no record can attribute.
  bool wait_for_server(std::chrono::milliseconds t, std::chrono::milliseconds rematch_after = std::chrono::seconds(5)) {
    return wait_until_served(std::chrono::steady_clock::now() + t, rematch_after);
  }
  // Who matched so far, for a "no server" error: the participants with each half of a server,
  // then Fast DDS's own matched counts (which recorders' readers join), so that a match DDS
  // made but this client's record missed reads differently from one DDS never made.
  std::string describe_servers() const {
    return presence_.describe() + "; DDS counts " + std::to_string(requests_->matched()) + " matched request reader(s), " +
           std::to_string(replies_->matched()) + " matched reply writer(s)";
  }

  // Sends `request` (its request_id set by the caller) with `blocks` and waits for the reply.
  Response call(const Request& request, const std::vector<uniwm::msg::KvBlock>& blocks, const CallOptions& o = {}) {
    using clock = std::chrono::steady_clock;
    const auto deadline = clock::now() + o.timeout;
    const std::uint64_t id = request.request_id();
    awaiting_ = id;
    int sends = 0;
    bool unsent = false;  // the last send failed: try again at once
    auto send = [&](const char* why) {
      if (sends++) event("re-issuing request " + std::to_string(id) + " (" + why + ")");
      if (new_server_.exchange(false) && !blocks.empty()) await_kv_reader();
      try {
        for (const auto& b : blocks) kv_out_.write(b, nullptr, o.write_patience);
        eprosima::fastrtps::rtps::WriteParams wp;
        wp.related_sample_identity().writer_guid(replies_->get()->guid());
        requests_->write(request, &wp, o.write_patience);
        unsent = false;
      } catch (const Error& e) {
        // A transient state (a dead reader holds the history until its lease expires): the
        // request is idempotent, so send it again rather than give up before the deadline.
        event("request " + std::to_string(id) + " not sent (" + e.what() + "): trying again");
        unsent = true;
      }
    };
    // Wait for a server before the first send (a request written with none matched is lost).
    if (!wait_until_served(deadline, std::chrono::seconds(5)))
      throw Error("service " + service_ + ": no server found (" + describe_servers() + ")");
    send("first");
    auto last_send = clock::now(), last_served = clock::now();
    for (;;) {
      auto got = replies_->take(std::chrono::milliseconds(50));
      if (got && got->sample.request_id() == id && got->sample.status() == uniwm::msg::STATUS_INCOMPLETE && o.reissue_incomplete &&
          clock::now() < deadline) {
        send("the server missed some of its K/V blocks");
        last_send = clock::now();
        continue;
      }
      if (got && got->sample.request_id() == id) {
        Response r{std::move(got->sample), {}};
        if (r.reply.kv_blocks() > 0) {
          try {
            r.kv = assembler_.take(id, r.reply.kv_blocks(), std::chrono::milliseconds(10000));
          } catch (const Error&) {
            if (clock::now() > deadline) throw;
            send("its K/V blocks did not arrive");  // the server may have died between its blocks and its reply
            last_send = clock::now();
            continue;
          }
        }
        return r;
      }
      if (clock::now() > deadline)
        throw Error("service " + service_ + ": no reply to request " + std::to_string(id) + " within " +
                    std::to_string(o.timeout.count() / 1000) + " s");
      // No whole server for a while after the first send: the same repair as before it.
      if (presence_.servers() > 0) {
        last_served = clock::now();
      } else if (clock::now() - last_served > std::chrono::seconds(5)) {
        replace_unmatched_half();
        last_served = clock::now();
      }
      const bool stale = clock::now() - last_send > o.resend_after;
      if ((new_server_ || stale || unsent) && presence_.servers() > 0) {
        send(new_server_ ? "a new server appeared" : unsent ? "the last send failed" : "no reply yet");
        last_send = clock::now();
      }
    }
  }

 private:
  bool wait_until_served(std::chrono::steady_clock::time_point deadline, std::chrono::milliseconds rematch_after) {
    using clock = std::chrono::steady_clock;
    for (;;) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - clock::now());
      if (presence_.wait_for_servers(1, std::clamp(left, std::chrono::milliseconds(0), rematch_after))) return true;
      if (clock::now() >= deadline) return false;
      replace_unmatched_half();
    }
  }
  void replace_unmatched_half() {
    if (!presence_.any_request_reader() && !presence_.any_reply_writer()) return;  // nobody to match
    event("no whole server although endpoints matched (" + presence_.describe() +
          "): replacing the request writer and the reply reader");
    presence_.forget_request_readers();
    presence_.forget_reply_writers();
    open_requests();
    open_replies();
  }
  // The request writer and the reply reader, (re)created with their wiring. Servers answer on
  // one topic for every client: the reply reader keeps only the answers to this client's own
  // requests (their related identity names its request writer), so that the answers to
  // another client's flood never pile up here. A new server (request reader and reply writer in
  // one participant: not a recorder, which only reads) gets the outstanding request re-issued;
  // the last one's endpoints gone, say so.
  void open_requests() {
    requests_.reset();
    requests_ = std::make_unique<Writer<ReqType>>(participant_, "rq/" + service_ + "Request", Channel::Control);
    requests_->on_reader_matched([this](const auto& p, bool matched) { on_presence(presence_.request_reader(p, matched)); });
    if (replies_) filter_replies();
  }
  void open_replies() {
    replies_.reset();
    replies_ = std::make_unique<Reader<RepType>>(participant_, "rr/" + service_ + "Reply", Channel::Control);
    filter_replies();
    replies_->on_writer_matched([this](const auto& p, bool matched) { on_presence(presence_.reply_writer(p, matched)); });
    // A server whose replies stop being alive has died (or stalled): say so; one that becomes
    // alive again gets the outstanding request re-issued.
    replies_->on_liveliness([this](int alive) {
      const int before = alive_.exchange(alive);
      if (alive < before && alive == 0) {
        server_lost("liveliness lost");
      } else if (alive > before && lost_.exchange(false)) {
        new_server_ = true;
      }
    });
  }
  void filter_replies() {
    replies_->accept_only([guid = requests_->get()->guid()](const eprosima::fastdds::dds::SampleInfo& info) {
      return info.related_sample_identity.writer_guid() == guid;
    });
  }
  void on_presence(ServerPresence::Change c) {
    if (c.appeared) new_server_ = true;
    // Under load the participant's lease can expire before the writer's liveliness is seen
    // lost: its endpoints are then unmatched without a liveliness change.
    if (c.all_gone) server_lost("its endpoints are gone");
  }
  void server_lost(const char* why) {
    if (!lost_.exchange(true)) event(std::string("no live server any more (") + why + ")");
  }
  // A new server's request reader may match before its K/V reader does: blocks written in
  // between would never reach it (volatile), so give its K/V reader a moment to match too.
  void await_kv_reader() {
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(2);
    while (kv_out_.matched() < requests_->matched() && std::chrono::steady_clock::now() < until)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }

  Participant& participant_;
  std::string service_;
  std::uint64_t tag_;
  std::uint64_t counter_ = 0;
  std::atomic<bool> new_server_{false};
  std::atomic<bool> lost_{false};
  std::mutex event_mutex_;
  std::function<void(const std::string&)> event_log_;
  std::atomic<int> alive_{0};
  std::atomic<std::uint64_t> awaiting_{0};
  KvAssembler assembler_;
  ServerPresence presence_;  // before the endpoints, whose first matches it hears of
  Writer<uniwm::msg::KvBlockPubSubType> kv_out_;
  Reader<uniwm::msg::KvBlockPubSubType> kv_in_;
  std::unique_ptr<Writer<ReqType>> requests_;
  std::unique_ptr<Reader<RepType>> replies_;
};

// What a server lets clients hold: requests waiting (per client, a participant, and in all),
// requests queued unread per client, requests read per serving pass, answers cached (per client
// and in all), failure lines logged a second.
struct ServerLimits {
  std::size_t waiting_per_client = 16, waiting = 256, queued_per_client = 64, admitted_per_pass = 64;
  std::size_t cached_per_client = 4, cached = 16;
  int error_lines_per_second = 5;
};

template <class ReqType, class RepType>
class ServiceServer {
 public:
  using Request = typename ReqType::type;
  using Reply = typename RepType::type;
  struct Answer {
    Reply reply;
    std::vector<uniwm::msg::KvBlock> blocks;
  };
  // Turns a request and its K/V into an answer; throwing uniwm::Error becomes an error reply.
  using Handler = std::function<Answer(const Request&, std::vector<worldmodel::LayerKv>&&)>;

  // blocks_timeout: how long a request waits for its K/V blocks before the reply says
  // STATUS_INCOMPLETE (and the client re-issues it).
  ServiceServer(Participant& p, const std::string& service, Handler handler,
                std::chrono::milliseconds blocks_timeout = std::chrono::seconds(10), ServerLimits limits = {})
      : limits_(limits),
        service_(service),
        server_(p.name()),
        handler_(std::move(handler)),
        blocks_timeout_(blocks_timeout),
        kv_in_(p, "rq/" + service + "Kv", Channel::Bulk, [this](auto&& r) { assembler_.add(r.sample, client_of(r.info)); }),
        requests_(p, "rq/" + service + "Request", Channel::Control),
        replies_(p, "rr/" + service + "Reply", Channel::Control),
        kv_out_(p, "rr/" + service + "Kv", Channel::Bulk) {
    requests_.limit_queued_per_sender(limits_.queued_per_client);
  }

  // Serves one request if one is ready within `wait`; returns whether one was served. Requests
  // wait for their K/V blocks here without holding up the others (until blocks_timeout, then
  // STATUS_INCOMPLETE), and clients take turns, so that a client flooding the server with
  // requests, or with requests whose blocks never come, cannot starve another.
  bool serve_one(std::chrono::milliseconds wait) {
    const auto until = std::chrono::steady_clock::now() + wait;
    for (;;) {
      // Bounded, so that requests arriving as fast as they are admitted cannot keep the
      // waiting ones from being served.
      for (std::size_t n = 0; n < limits_.admitted_per_pass; ++n) {
        auto got = requests_.take(std::chrono::milliseconds(0));
        if (!got) break;
        admit(std::move(*got));
      }
      deliver_held();
      if (auto next = pick()) {
        serve(std::move(next->got), next->refusal);
        return true;
      }
      const auto now = std::chrono::steady_clock::now();
      if (now >= until) return false;
      // A request, or the blocks of one already waiting (checked again within a few ms).
      // Held answers are looked at again every 10 ms.
      const auto step = !waiting_.empty() ? std::min<std::chrono::steady_clock::duration>(until - now, std::chrono::milliseconds(2))
                        : !held_.empty()  ? std::min<std::chrono::steady_clock::duration>(until - now, std::chrono::milliseconds(10))
                                          : until - now;
      if (auto got = requests_.take(std::chrono::duration_cast<std::chrono::milliseconds>(step))) admit(std::move(*got));
    }
  }

  const ServerLimits& limits() const { return limits_; }

  // Recorders of this server's answers (a logger): participants whose readers of both the reply
  // and the reply K/V topic have matched and that write no requests. A client counts for the
  // moment before its request writer matches.
  int recorders() const {
    const auto kv = kv_out_.matched_participants(), clients = requests_.matched_participants();
    int n = 0;
    for (const auto& p : replies_.matched_participants()) n += kv.count(p) && !clients.count(p);
    return n;
  }
  // Who matched the server's endpoints, for an error: "reply readers in pid 41; ...".
  std::string describe_peers() const {
    return "reply readers in " + replies_.describe_matched() + "; reply K/V readers in " + kv_out_.describe_matched() +
           "; request writers in " + requests_.describe_matched();
  }

  void run(const std::atomic<bool>& stop) {
    while (!stop) serve_one(std::chrono::milliseconds(100));
  }

  struct Counts {
    std::uint64_t served = 0;   // answers sent, errors included
    std::uint64_t failed = 0;   // of which error answers
    std::uint64_t dropped = 0;  // requests left unanswered: their client had too many waiting or queued
    std::uint64_t unreachable = 0;  // answers not written when served: their client had no matched reply reader
    std::uint64_t delivered_late = 0;  // of which written afterwards, once its reader matched
  };
  // May be read from any thread.
  Counts counts() const {
    return {served_.load(), failed_.load(), dropped_.load() + requests_.dropped(), unreachable_.load(), delivered_late_.load()};
  }
  // How long an answer waits for its client's reply reader to match (see hold).
  static constexpr std::chrono::milliseconds kHeldFor{5000};

  std::function<void(const std::string&)> on_error;  // failed requests, at most limits().error_lines_per_second lines a second

 private:
  using Received = typename Reader<ReqType>::Received;
  struct Waiting {
    Received got;
    std::chrono::steady_clock::time_point blocks_due;
    std::uint64_t client;
    std::string refusal;  // not served: answered with this error in its turn
  };

  // Who sent a sample: its participant (the writer's GUID prefix), which a request id cannot fake.
  static std::uint64_t client_of(const eprosima::fastdds::dds::SampleInfo& info) { return participant_key(info.sample_identity.writer_guid()); }

  // A new request joins the waiting ones. One whose client (or everyone) already has too many
  // waiting is dropped unanswered: a client that waits for its answers never has that many (and
  // re-issues after resend_after), and answering a flood would cost a reply write per request,
  // the valid clients' replies queued behind them. One that names more blocks than a request may
  // carry waits its turn to be refused.
  void admit(Received got) {
    const std::uint64_t client = client_of(got.info);
    const std::size_t mine = waiting_count(client);
    // All the room taken by many clients: the busiest one's newest request makes room for a
    // client with fewer waiting, so that many flooding participants cannot lock another out.
    if (mine < limits_.waiting_per_client && waiting_.size() >= limits_.waiting) {
      auto busiest = busiest_client_newest();
      if (busiest != waiting_.end() && waiting_count(busiest->client) > mine + 1) drop(busiest, "making room for a less busy client");
    }
    if (mine >= limits_.waiting_per_client || waiting_.size() >= limits_.waiting) {
      ++dropped_;
      assembler_.forget(got.sample.request_id(), client);
      report("dropped unanswered: too many requests waiting (" + std::to_string(mine) + " from this client, " +
             std::to_string(waiting_.size()) + " in all)");
      return;
    }
    std::string refusal;
    if (got.sample.kv_blocks() > kMaxBlocks)
      refusal = "kv_blocks " + std::to_string(got.sample.kv_blocks()) + " is more than a request may carry (" + std::to_string(kMaxBlocks) + ")";
    waiting_.push_back({std::move(got), std::chrono::steady_clock::now() + blocks_timeout_, client, std::move(refusal)});
  }

  std::size_t waiting_count(std::uint64_t client) const {
    std::size_t n = 0;
    for (const auto& w : waiting_) n += w.client == client;
    return n;
  }
  // The newest waiting request of the client with the most waiting.
  typename std::list<Waiting>::iterator busiest_client_newest() {
    std::map<std::uint64_t, std::size_t> per_client;
    for (const auto& w : waiting_) ++per_client[w.client];
    if (per_client.empty()) return waiting_.end();
    const auto busiest = std::max_element(per_client.begin(), per_client.end(), [](const auto& a, const auto& b) { return a.second < b.second; });
    for (auto it = waiting_.end(); it != waiting_.begin();)
      if ((--it)->client == busiest->first) return it;
    return waiting_.end();
  }
  void drop(typename std::list<Waiting>::iterator it, const std::string& why) {
    ++dropped_;
    assembler_.forget(it->got.sample.request_id(), it->client);
    report("dropped unanswered: " + why);
    waiting_.erase(it);
  }

  // The next request to serve: one whose answer is cached, whose blocks are all here or whose
  // wait for them is over, from the client after the last one served (clients in turn).
  std::optional<Waiting> pick() {
    const auto now = std::chrono::steady_clock::now();
    auto best = waiting_.end();
    auto rank = [&](std::uint64_t client) { return client > last_client_ ? client - last_client_ : client + (~std::uint64_t{0} - last_client_); };
    for (auto it = waiting_.begin(); it != waiting_.end(); ++it) {
      const Request& rq = it->got.sample;
      const bool ready = !it->refusal.empty() || find(key(it->got)) || now >= it->blocks_due ||
                         assembler_.ready(rq.request_id(), rq.kv_blocks(), it->client);
      if (ready && (best == waiting_.end() || rank(it->client) < rank(best->client))) best = it;
    }
    if (best == waiting_.end()) return std::nullopt;
    Waiting w = std::move(*best);
    waiting_.erase(best);
    last_client_ = w.client;
    return w;
  }

  void serve(Received got, const std::string& refusal) {
    const Request& rq = got.sample;
    const std::uint64_t client = client_of(got.info);
    Answer a;
    if (const Answer* cached = find(key(got))) {
      a = *cached;  // a re-issued request: the same answer again
    } else {
      try {
        if (!refusal.empty()) throw Error(service_ + ": " + refusal);
        auto kv = assembler_.take(rq.request_id(), rq.kv_blocks(), std::chrono::milliseconds(0), client);
        a = handler_(rq, std::move(kv));
        a.reply.status(uniwm::msg::STATUS_OK);
      } catch (const std::exception& e) {
        assembler_.forget(rq.request_id(), client);
        a = Answer{};
        a.reply.status(status_of(e));
        a.reply.error(e.what());
        ++failed_;
        report(e.what());
      }
      a.reply.request_id(rq.request_id());
      a.reply.server(server_);
      a.reply.kv_blocks(static_cast<std::uint32_t>(count_blocks(a.blocks)));
      for (auto& b : a.blocks) b.request_id(rq.request_id());
      // Missing blocks are not the request's answer: its re-issue, with them, is served afresh.
      if (a.reply.status() != uniwm::msg::STATUS_INCOMPLETE) remember(key(got), client, a);
    }
    ++served_;
    send(got, a);
  }

  void send(const Received& got, Answer& a) {
    a.reply.request_id(got.sample.request_id());
    a.reply.server(server_);
    // A client with no reply reader here cannot receive its answer (replies are volatile), and
    // writing it anyway makes every other client's reply reader take and discard it: a flood
    // from a participant that reads no replies would then load the valid clients. Its answer
    // stays cached for a re-issue, and is held for its reader to match (hold).
    if (!replies_.may_reach(got.info.sample_identity.writer_guid().guidPrefix)) {
      ++unreachable_;
      hold(got);
      return;
    }
    write_answer(got, a);
  }

  void write_answer(const Received& got, const Answer& a) {
    try {
      for (const auto& b : a.blocks) kv_out_.write(b);
      eprosima::fastrtps::rtps::WriteParams wp;
      wp.related_sample_identity(got.info.sample_identity);
      replies_.write(a.reply, &wp);
    } catch (const std::exception& e) {
      // The client re-issues the request and gets the cached answer; keep serving.
      report(std::string("reply not sent: ") + e.what());
    }
  }

  // Discovery runs each way on its own: a client may see the server's endpoints, and send, before
  // the server has matched the client's reply reader. Its answer (cached) is then held and written
  // as soon as that reader matches, rather than when the client re-issues (resend_after, 5 s by
  // default). Held for kHeldFor at most, as many per client and in all as may wait to be served:
  // a participant that never reads replies only ever costs those entries.
  void hold(const Received& got) {
    const std::uint64_t client = client_of(got.info);
    std::size_t mine = 0;
    for (const auto& h : held_) mine += h.client == client;
    if (mine >= limits_.waiting_per_client) held_.erase(std::find_if(held_.begin(), held_.end(), [&](const Held& h) { return h.client == client; }));
    else if (held_.size() >= limits_.waiting) held_.pop_front();
    held_.push_back({got, client, std::chrono::steady_clock::now() + kHeldFor});
  }
  void deliver_held() {
    if (held_.empty()) return;
    const auto now = std::chrono::steady_clock::now();
    for (auto it = held_.begin(); it != held_.end();) {
      if (replies_.may_reach(it->got.info.sample_identity.writer_guid().guidPrefix)) {
        if (const Answer* cached = find(key(it->got))) {
          write_answer(it->got, *cached);
          ++delivered_late_;
        }
        it = held_.erase(it);
      } else {
        it = now >= it->until ? held_.erase(it) : std::next(it);
      }
    }
  }

  // A line for on_error, unless error_lines_per_second were logged in the last second: a client
  // sending bad requests as fast as it can must not turn into a log growing as fast.
  void report(const std::string& message) {
    if (!on_error) return;
    const auto now = std::chrono::steady_clock::now();
    if (now - log_window_ >= std::chrono::seconds(1)) log_window_ = now, lines_in_window_ = 0;
    if (lines_in_window_ >= limits_.error_lines_per_second) {
      ++unlogged_;
      return;
    }
    ++lines_in_window_;
    std::string line = message;
    if (unlogged_) line += " (and " + std::to_string(unlogged_) + " failures not logged before this one)";
    unlogged_ = 0;
    on_error(line);
  }

  // Answers are remembered per request id and the writer that sent it: another participant
  // reusing an id (by mistake or on purpose) never gets, or sets, someone else's answer.
  using AnswerKey = std::pair<eprosima::fastrtps::rtps::GUID_t, std::uint64_t>;
  static AnswerKey key(const Received& got) { return {got.info.sample_identity.writer_guid(), got.sample.request_id()}; }

  static int status_of(const std::exception& e) {
    if (dynamic_cast<const UnknownEpisode*>(&e)) return uniwm::msg::STATUS_UNKNOWN_EPISODE;
    if (dynamic_cast<const MissingReference*>(&e)) return uniwm::msg::STATUS_MISSING_REFERENCE;
    if (dynamic_cast<const IncompleteBlocks*>(&e)) return uniwm::msg::STATUS_INCOMPLETE;
    return dynamic_cast<const Error*>(&e) ? uniwm::msg::STATUS_BAD_REQUEST : uniwm::msg::STATUS_INTERNAL;
  }
  static std::size_t count_blocks(const std::vector<uniwm::msg::KvBlock>& blocks) {
    return blocks.empty() ? 0 : blocks.front().block_count();
  }
  struct Cached {
    AnswerKey key;
    std::uint64_t client;
    Answer answer;
  };
  const Answer* find(const AnswerKey& id) const {
    for (const auto& c : cache_)
      if (c.key == id) return &c.answer;
    return nullptr;
  }
  // Oldest first out, of the same client when it has cached_per_client: a client flooding the
  // server cannot push another's answers out of the cache.
  void remember(const AnswerKey& id, std::uint64_t client, const Answer& a) {
    std::size_t mine = 0;
    for (const auto& c : cache_) mine += c.client == client;
    if (mine >= limits_.cached_per_client) {
      cache_.erase(std::find_if(cache_.begin(), cache_.end(), [&](const Cached& c) { return c.client == client; }));
    } else if (cache_.size() >= limits_.cached) {
      cache_.pop_front();
    }
    cache_.push_back({id, client, a});
  }

  ServerLimits limits_;
  std::string service_, server_;
  Handler handler_;
  std::chrono::milliseconds blocks_timeout_;
  KvAssembler assembler_;
  std::list<Cached> cache_;      // oldest first
  std::list<Waiting> waiting_;  // in arrival order
  struct Held {
    Received got;
    std::uint64_t client;
    std::chrono::steady_clock::time_point until;
  };
  std::list<Held> held_;  // oldest first
  std::uint64_t last_client_ = 0;
  std::atomic<std::uint64_t> served_{0}, failed_{0}, dropped_{0}, unreachable_{0}, delivered_late_{0};
  std::chrono::steady_clock::time_point log_window_{};
  int lines_in_window_ = 0;
  std::uint64_t unlogged_ = 0;
  // The K/V reader first, so that clients mostly match it before the request reader.
  Reader<uniwm::msg::KvBlockPubSubType> kv_in_;
  Reader<ReqType> requests_;
  Writer<RepType> replies_;
  Writer<uniwm::msg::KvBlockPubSubType> kv_out_;
};

}  // namespace uniwm::components
