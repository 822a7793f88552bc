// uniwm-backbone: hosts the UniWM backbone; prefill/extract and generation for both roles.
#include "components/backbone/backbone_service.h"
#include "components/common/node_runtime.h"
#include "components/common/server_start.h"
#include "worldmodel/transformer.h"

using namespace uniwm;
using namespace uniwm::components;

int main(int argc, char** argv) {
  CLI::App app{"uniwm-backbone: serves the UniWM backbone (rq/uniwm/backboneRequest)"};
  ParticipantOptions po;
  po.name = "uniwm-backbone";
  std::string model = "models/default";
  int threads = 2;
  std::size_t cache_mb = 1024;
  planner::ModelLoadOptions load;
  std::string adapter;
  app.add_option("--model", model, "model folder: this project's, or a Hugging Face Anole folder")->check(CLI::ExistingDirectory);
  app.add_option("--adapter", adapter, "PEFT LoRA adapter folder for --model, run unmerged")->check(CLI::ExistingDirectory);
  app.add_flag("--merge", load.merge, "merge --adapter into the weights");
  app.add_option("--matmul", load.matmul, "what mapped BF16 matrices compute prompts in: f32 (the reference) or bf16 (oneDNN)")
      ->transform(CLI::CheckedTransformer(std::map<std::string, worldmodel::MatmulPrecision>{
                     {"f32", worldmodel::MatmulPrecision::F32}, {"bf16", worldmodel::MatmulPrecision::BF16}}));
  app.add_flag("--resident-weights", load.resident_weights,
               "copy an Anole folder's weights into huge pages instead of mapping them: about twice the decode speed of a 7B model, "
               "in memory that is neither shared nor evictable");
  app.add_option("--kv-cache-mb", cache_mb, "MiB of extracted K/V kept so that requests can refer to it")->capture_default_str();
  app.add_option("--threads", threads, "compute threads")->check(CLI::Range(1, 256));
  add_participant_options(app, po);
  ServerStartOptions start;
  add_server_start_options(app, start);
  return run_node("uniwm-backbone", app, argc, argv, [&] {
    worldmodel::set_num_threads(threads);
    load.adapter = adapter;
    const auto bundle = planner::ModelBundle::load(model, load);
    BackboneService service(bundle, cache_mb << 20);
    auto joined = join_as_server<BackboneServer>("uniwm-backbone", po, start, [&](Participant& p) {
      return std::make_unique<BackboneServer>(p, kBackboneService, [&](const auto& rq, auto&& kv) { return service.handle(rq, std::move(kv)); });
    });
    serve_until_stopped("uniwm-backbone", *joined.server, "serving " + model + " on domain " + std::to_string(po.domain) + " with " + std::to_string(threads) + " threads");
  });
}
