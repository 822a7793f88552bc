// How far BF16 and int8 weights (and BF16 matmuls) take a model from its F32 self: the model
// folder is written again by `uniwm model quantize` as BF16 and as int8, and every variant's
// logits are compared with the F32 model's over the same positions of real action prompts (the
// first POSITIONS positions of the data's probe tasks, every step's prompt): max and mean
// |logit difference| and top-1 agreement. The same for a random model of the folder's shape.
//
// usage: dtype_accuracy MODEL_DIR DATA_DIR [POSITIONS=1000] [THREADS=2]
#include <unistd.h>

#include <filesystem>
#include <iomanip>
#include <iostream>

#include "planner/action_prompt.h"
#include "planner/model_bundle.h"
#include "planner/probe_tasks.h"
#include "planner/training_sequences.h"
#include "worldmodel/logit_agreement.h"
#include "worldmodel/quantize_folder.h"
#include "worldmodel/transformer.h"

namespace fs = std::filesystem;
namespace uw = uniwm::worldmodel;
namespace up = uniwm::planner;

namespace {

// Logits of every prompt, stacked, cut to `positions` rows.
uw::RowMatrix logits_over(const uw::Model& model, const std::vector<std::vector<int>>& prompts, int positions) {
  uw::RowMatrix all(positions, model.config().vocab_size);
  int row = 0;
  for (const auto& p : prompts) {
    if (row >= positions) break;
    uw::KvCache cache(model.config(), static_cast<int>(p.size()));
    const uw::RowMatrix l = uw::Transformer(model).forward(p, cache);
    const int take = std::min<int>(static_cast<int>(l.rows()), positions - row);
    all.middleRows(row, take) = l.topRows(take);
    row += take;
  }
  return all.topRows(row);
}

void compare(const std::string& what, const uw::RowMatrix& reference, const uw::RowMatrix& got) {
  const uw::RowMatrix diff = (got - reference).cwiseAbs();
  const int same = uw::top1_matches(reference, got);
  std::cout << std::left << std::setw(44) << what << " max |diff| " << std::setw(10) << diff.maxCoeff() << " mean |diff| " << std::setw(10)
            << diff.mean() << " top-1 agreement " << same << "/" << reference.rows() << "\n";
}

void variants(const std::string& label, const fs::path& f32_dir, const fs::path& work, const std::vector<std::vector<int>>& prompts,
              int positions) {
  uw::quantize_folder(f32_dir, work / "bf16", uw::DType::BF16);
  uw::quantize_folder(f32_dir, work / "int8", uw::DType::I8);
  const uw::RowMatrix reference = logits_over(uw::Model::load(f32_dir), prompts, positions);
  std::cout << label << ": " << reference.rows() << " positions, logit spread (std) "
            << std::sqrt((reference.array() - reference.mean()).square().mean()) << "\n";
  for (const char* stored : {"bf16", "int8"})
    for (auto precision : {uw::MatmulPrecision::F32, uw::MatmulPrecision::BF16}) {
      uw::Model m = uw::Model::load(work / stored, uw::WeightStorage::Mapped);
      m.set_matmul_precision(precision);
      compare(std::string("  ") + stored + " weights, " + uw::to_string(precision) + " matmuls", reference, logits_over(m, prompts, positions));
    }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::cerr << "usage: dtype_accuracy MODEL_DIR DATA_DIR [POSITIONS=1000] [THREADS=2]\n";
    return 2;
  }
  const fs::path model_dir = argv[1];
  const int positions = argc > 3 ? std::stoi(argv[3]) : 1000;
  uw::set_num_threads(argc > 4 ? std::stoi(argv[4]) : 2);
  const up::ModelBundle bundle = up::ModelBundle::load(model_dir);
  up::ProbeConfig probe;
  probe.data = {argv[2]};
  up::CodeCache codes(*bundle.images);
  std::vector<std::vector<int>> prompts;
  int total = 0;
  for (const auto& e : up::probe_tasks(probe, "dtype_accuracy")) {
    for (int t = 0; t < e.steps() && total < positions; ++t) {
      const auto p = up::action_prompt(bundle.vocab, bundle.text, bundle.prompt_template, up::prompt_inputs(codes, e, 0, e.steps(), t));
      prompts.push_back(p.tokens);
      total += static_cast<int>(p.tokens.size());
    }
    if (total >= positions) break;
  }
  const fs::path work = fs::temp_directory_path() / ("uniwm_dtype_accuracy_" + std::to_string(::getpid()));
  variants("trained " + model_dir.string(), model_dir, work / "trained", prompts, positions);
  uw::Model::random(bundle.model->config(), 1, 0.02f).save(work / "random_f32");
  variants("random (same shape, std 0.02)", work / "random_f32", work / "random", prompts, positions);
  fs::remove_all(work);
  return 0;
}
