// uniwm replay FILE.mcap [--rate X] [--topics T...]: republishes a recording with its original
// DDS types and timing.
#include <iostream>

#include "cli/commands.h"
#include "components/common/node_runtime.h"
#include "components/replay/replayer.h"
#include "components/replay/verifier.h"
#include "worldmodel/error.h"

namespace uniwm::cli {

void add_replay_command(CLI::App& app, Action& run) {
  auto* cmd = app.add_subcommand("replay", "Republish an MCAP recording of UniWM topics with the original types and timing");
  auto file = std::make_shared<std::string>();
  auto o = std::make_shared<components::ReplayOptions>();
  auto po = std::make_shared<components::ParticipantOptions>();
  auto topics = std::make_shared<std::vector<std::string>>();
  auto verify = std::make_shared<bool>(false);
  auto timeout = std::make_shared<double>(60);
  po->name = "uniwm-replay";
  cmd->add_option("file", *file, "recording (uniwm-logger's uniwm.mcap)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--rate", o->rate, "speed factor (0: as fast as possible)")->capture_default_str();
  cmd->add_option("--topics", *topics, "only these topics");
  cmd->add_option("--wait", o->wait_for_readers_s, "up to this many seconds for each topic to find a subscriber first")->capture_default_str();
  cmd->add_flag("--verify", *verify, "re-issue the recorded backbone and memory requests to fresh nodes and report replies that differ");
  cmd->add_option("--timeout", *timeout, "seconds to wait for servers and replies (--verify)")->capture_default_str();
  components::add_participant_options(*cmd, *po);
  cmd->callback([&run, file, o, po, topics, verify, timeout] {
    run = [file, o, po, topics, verify, timeout] {
      o->topics.insert(topics->begin(), topics->end());
      components::Participant p(*po);
      if (*verify) {
        const auto r = components::verify_recording(p, *file, *timeout);
        for (const auto& d : r.differences) std::cout << "differs: " << d << "\n";
        std::cout << "verified " << r.requests << " requests: " << r.identical << " identical, " << r.differences.size()
                  << " different, " << r.skipped << " skipped (incomplete in the recording)\n";
        if (!r.differences.empty()) throw Error(std::to_string(r.differences.size()) + " replies differ from the recording");
        return;
      }
      const auto s = components::replay_mcap(p, *file, *o);
      std::cout << "replayed " << s.messages << " messages on " << s.channels << " topics in " << s.seconds << " s\n";
    };
  });
}

}  // namespace uniwm::cli
