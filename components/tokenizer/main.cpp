// uniwm-tokenizer: image to code ids and back, text to ids and back, for the model folder's
// tokenizers.
#include "components/common/node_runtime.h"
#include "components/common/server_start.h"
#include "components/tokenizer/tokenizer_service.h"
#include "worldmodel/transformer.h"

using namespace uniwm;
using namespace uniwm::components;

int main(int argc, char** argv) {
  CLI::App app{"uniwm-tokenizer: serves the image and text tokenizers (rq/uniwm/tokenizerRequest)"};
  ParticipantOptions po;
  po.name = "uniwm-tokenizer";
  std::string model = "models/default";
  int image_size = 0;
  bool official_frames = false;
  int threads = 0;
  app.add_option("--model", model, "model folder (image_tokenizer.safetensors, tokenizer.json), or a Hugging Face Chameleon/Anole folder")
      ->check(CLI::ExistingDirectory);
  app.add_option("--image-size", image_size, "Anole folder: the VQGAN processor's size (default: its preprocessor_config.json)");
  app.add_flag("--official-frames", official_frames,
               "Anole folder: tokenize as an official UniWM model does (frames to 256 x 256, VQGAN at 448 px), as `uniwm navigate` does");
  // oneDNN picks its convolutions' decomposition by thread count, so a decoded view can differ
  // by one intensity level in a few pixels between thread counts (and a re-read view by a code).
  app.add_option("--threads", threads, "compute threads (default: OpenMP's); give the planner's --threads for bit-identical views")
      ->check(CLI::Range(0, 256));
  add_participant_options(app, po);
  ServerStartOptions start;
  add_server_start_options(app, start);
  return run_node("uniwm-tokenizer", app, argc, argv, [&] {
    if (threads > 0) worldmodel::set_num_threads(threads);
    TokenizerService service(model, image_size, official_frames);
    auto joined = join_as_server<TokenizerServer>("uniwm-tokenizer", po, start, [&](Participant& p) {
      return std::make_unique<TokenizerServer>(p, kTokenizerService, [&](const auto& rq, auto&&) { return service.handle(rq); });
    });
    serve_until_stopped("uniwm-tokenizer", *joined.server, "serving " + model + " on domain " + std::to_string(po.domain));
  });
}
