// uniwm-logger: records every topic of the system to an MCAP file and a trajectory log.
#include <thread>

#include "components/common/node_runtime.h"
#include "components/logger/recorder.h"

using namespace uniwm;
using namespace uniwm::components;

int main(int argc, char** argv) {
  CLI::App app{"uniwm-logger: records every UniWM topic to OUT/uniwm.mcap (uniwm-N.mcap after a restart) and OUT/trajectory.log"};
  ParticipantOptions po;
  po.name = "uniwm-logger";
  std::string out = "uniwm-recording";
  app.add_option("--out", out, "output folder");
  add_participant_options(app, po);
  return run_node("uniwm-logger", app, argc, argv, [&] {
    std::filesystem::create_directories(out);
    Participant p(po);
    Recorder recorder(p, out);
    const bool earlier = recorder.path().filename() != "uniwm.mcap";
    log_line("uniwm-logger", "serving: recording to " + recorder.path().string() +
                                 (earlier ? " (the recordings already in " + out + " are kept as they are)" : ""));
    while (!stop_requested()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    recorder.close();
    log_line("uniwm-logger", "stopped after " + std::to_string(recorder.messages()) + " messages");
  });
}
