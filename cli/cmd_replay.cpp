// uniwm replay FILE.mcap [--rate X] [--topics T...]: republishes a recording with its original
// DDS types and timing; --summary only reads it (messages per topic, and where a cut file ends).
#include <iostream>
#include <map>

#include "cli/commands.h"
#include "components/common/node_runtime.h"
#include "components/replay/replayer.h"
#include "components/replay/verifier.h"
#include "recording/mcap.h"
#include "worldmodel/error.h"

namespace uniwm::cli {
namespace {

// One line per topic ("TOPIC N"), then "messages N" and "cut OFFSET: WHY" for a cut recording.
void print_summary(const std::string& file) {
  const auto f = recording::read_mcap(file, recording::McapEnd::MayBeCut);
  std::map<std::string, std::size_t> per_topic;
  for (const auto& m : f.messages) ++per_topic[f.channels.at(m.channel_id).topic];
  for (const auto& [topic, n] : per_topic) std::cout << topic << " " << n << "\n";
  std::cout << "messages " << f.messages.size() << "\n";
  if (!f.cut.empty()) std::cout << "cut " << f.cut_at << ": " << f.cut << "\n";
}

}  // namespace

void add_replay_command(CLI::App& app, Action& run) {
  auto* cmd = app.add_subcommand("replay", "Republish an MCAP recording of UniWM topics with the original types and timing");
  auto file = std::make_shared<std::string>();
  auto o = std::make_shared<components::ReplayOptions>();
  auto po = std::make_shared<components::ParticipantOptions>();
  auto topics = std::make_shared<std::vector<std::string>>();
  auto verify = std::make_shared<bool>(false);
  auto summary = std::make_shared<bool>(false);
  auto timeout = std::make_shared<double>(60);
  po->name = "uniwm-replay";
  cmd->add_option("file", *file, "recording (uniwm-logger's uniwm.mcap)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--rate", o->rate, "speed factor (0: as fast as possible)")->capture_default_str();
  cmd->add_option("--topics", *topics, "only these topics");
  cmd->add_option("--wait", o->wait_for_readers_s, "up to this many seconds for each topic to find a subscriber first")->capture_default_str();
  cmd->add_flag("--verify", *verify, "re-issue the recorded backbone and memory requests to fresh nodes and report replies that differ");
  cmd->add_flag("--summary", *summary, "read and validate the recording, print its messages per topic and where a cut file ends; publish nothing");
  cmd->add_option("--timeout", *timeout, "seconds to wait for servers and replies (--verify)")->capture_default_str();
  components::add_participant_options(*cmd, *po);
  cmd->callback([&run, file, o, po, topics, verify, timeout, summary] {
    run = [file, o, po, topics, verify, timeout, summary] {
      if (*summary) return print_summary(*file);
      o->topics.insert(topics->begin(), topics->end());
      components::Participant p(*po);
      auto say_cut = [](const std::string& cut) {
        if (!cut.empty()) std::cout << "note: the recording was cut (its recorder killed?); used what came before: " << cut << "\n";
      };
      if (*verify) {
        const auto r = components::verify_recording(p, *file, *timeout);
        say_cut(r.cut);
        for (const auto& d : r.differences) std::cout << "differs: " << d << "\n";
        std::cout << "verified " << r.requests << " requests: " << r.identical << " identical, " << r.differences.size()
                  << " different, " << r.skipped << " skipped (incomplete in the recording)\n";
        if (!r.differences.empty()) throw Error(std::to_string(r.differences.size()) + " replies differ from the recording");
        return;
      }
      const auto s = components::replay_mcap(p, *file, *o);
      say_cut(s.cut);
      std::cout << "replayed " << s.messages << " messages on " << s.channels << " topics in " << s.seconds << " s\n";
    };
  });
}

}  // namespace uniwm::cli
