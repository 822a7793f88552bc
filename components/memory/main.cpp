// uniwm-memory: the memory-bank store, the system of record for cross-step memory.
#include "cli/eval_options.h"
#include "components/common/node_runtime.h"
#include "components/common/server_start.h"
#include "components/memory/memory_service.h"
#include "worldmodel/chameleon_vqgan.h"
#include "worldmodel/json_file.h"
#include "worldmodel/model_config.h"

using namespace uniwm;
using namespace uniwm::components;

int main(int argc, char** argv) {
  CLI::App app{"uniwm-memory: serves the durable cross-step memory bank (rq/uniwm/memoryRequest)"};
  ParticipantOptions po;
  po.name = "uniwm-memory";
  std::string model = "models/default", log = "uniwm-memory.log";
  app.add_option("--model", model, "model folder (memory settings and K/V heads)")->check(CLI::ExistingDirectory);
  app.add_option("--log", log, "append-only memory log (created if missing, recovered if present)");
  memory::MemoryOverrides overrides;
  cli::add_memory_options(app, overrides);
  add_participant_options(app, po);
  ServerStartOptions start;
  add_server_start_options(app, start);
  return run_node("uniwm-memory", app, argc, argv, [&] {
    const std::filesystem::path dir(model);
    const auto config = worldmodel::ModelConfig::load(dir / "config.json");
    // A Hugging Face Anole folder is an official UniWM model: the official code's memory settings.
    auto memory_config = worldmodel::is_chameleon_folder(dir)
                             ? memory::MemoryConfig::published_code_for(config.num_hidden_layers)
                             : memory::MemoryConfig::from_json(worldmodel::read_json_file(dir / "uniwm.json", "model settings").at("memory"),
                                                               (dir / "uniwm.json").string());
    overrides.apply(memory_config);
    memory_config.validate("uniwm-memory options");
    MemoryService service(log, memory_config, config.num_key_value_heads);
    log_line("uniwm-memory", "fusion settings: " + memory_config.describe());
    log_line("uniwm-memory", service.log().recovery().summary(log));
    auto joined = join_as_server<MemoryServer>("uniwm-memory", po, start, [&](Participant& p) {
      return std::make_unique<MemoryServer>(p, kMemoryService, [&](const auto& rq, auto&& kv) { return service.handle(rq, std::move(kv)); });
    });
    serve_until_stopped("uniwm-memory", *joined.server, "serving on domain " + std::to_string(po.domain));
  });
}
