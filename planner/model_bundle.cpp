#include "planner/model_bundle.h"

#include <array>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>

#include "worldmodel/chameleon_vocabulary_map.h"
#include "worldmodel/chameleon_vqgan.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"
#include "worldmodel/official_frames.h"
#include "worldmodel/official_prompt.h"
#include "worldmodel/patch_vq_tokenizer.h"
#include "worldmodel/peft_adapter.h"

namespace uniwm::planner {

namespace fs = std::filesystem;

namespace {

// The official code's sampling: actions with the library defaults (temperature 1, top-k 50),
// images at temperature 0.7, top-p 0.9.
void set_official_decoding(ModelBundle& b) {
  b.decoding.sampling = {1.0f, 50, 1.0f, 0};
  worldmodel::DecodingSettings image = b.decoding;
  image.sampling = {0.7f, 0, 0.9f, 0};
  b.image_decoding = image;
}

// Runs the adapter on the model: saved modules replace the model's (the vocabulary may grow),
// the LoRA factors merge into owned weights or stay beside mapped ones (returned).
std::optional<worldmodel::LoraAdapters> apply_adapter(worldmodel::Model& model, const ModelLoadOptions& o) {
  if (o.adapter.empty()) return std::nullopt;
  const auto adapter = worldmodel::PeftAdapter::load(o.adapter, model.config());
  adapter.apply_to(model, o.merge);
  if (o.merge) return std::nullopt;
  return adapter.lora();
}

// Resizes the embedding and lm_head to `rows`, as resize_token_embeddings does before the
// official fine-tune: the old rows kept, each new row the old rows' mean plus Gaussian noise of
// their per-column spread (seeded), so that every new token starts distinct (Hugging Face's
// mean resizing draws with a 1e-9-scaled covariance instead).
void grow_vocabulary(worldmodel::Model& model, int rows, std::uint64_t seed) {
  using worldmodel::RowMatrix;
  auto grown = std::make_shared<std::array<RowMatrix, 2>>();
  std::map<std::string, worldmodel::WeightMatrix> views;
  const char* names[2] = {"model.embed_tokens.weight", "lm_head.weight"};
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  for (int i = 0; i < 2; ++i) {
    const worldmodel::WeightMatrix old = model.matrix(names[i]);
    RowMatrix& m = (*grown)[i];
    m.resize(rows, old.cols());
    for (Eigen::Index r = 0; r < old.rows(); ++r) old.row_to(r, m.row(r).data());
    const auto kept = m.topRows(old.rows());
    const Eigen::RowVectorXf mean = kept.colwise().mean();
    const Eigen::RowVectorXf spread = ((kept.rowwise() - mean).array().square().colwise().mean()).sqrt();
    for (Eigen::Index r = old.rows(); r < rows; ++r)
      for (Eigen::Index c = 0; c < m.cols(); ++c) m(r, c) = mean(c) + spread(c) * normal(rng);
    views.emplace(names[i], worldmodel::ConstMatrixMap(m.data(), m.rows(), m.cols()));
  }
  model.replace_matrices(views, grown, "the bin tokens' new rows");
}

ModelBundle load_anole(const fs::path& dir, const ModelLoadOptions& options) {
  auto model = std::make_unique<worldmodel::Model>(
      worldmodel::Model::load(dir, options.merge              ? worldmodel::WeightStorage::Owned
                                   : options.resident_weights ? worldmodel::WeightStorage::Resident
                                                              : worldmodel::WeightStorage::Mapped));
  auto lora = apply_adapter(*model, options);  // before the vocabulary: it may resize the embedding
  auto images = worldmodel::official::load_framed_image_tokenizer(dir);
  auto text = worldmodel::BpeTokenizer::load(dir / "tokenizer.json");
  text.add_special_tokens(worldmodel::official::bin_tokens());  // a no-op for tokens it has
  if (options.grow_vocabulary && model->config().vocab_size < text.vocab_size()) grow_vocabulary(*model, text.vocab_size(), options.seed);
  const auto map = worldmodel::ChameleonVocabularyMap::load(dir, images->codebook_size());
  auto vocab = worldmodel::Vocabulary::anole(map, text, model->config().vocab_size, dir.string());
  ModelBundle b{std::move(vocab), std::move(text), std::move(images), std::move(model)};
  b.lora = std::move(lora);
  b.prompt_template = worldmodel::PromptTemplate::Official;
  b.memory = memory::MemoryConfig::published_code_for(b.model->config().num_hidden_layers);
  set_official_decoding(b);
  return b;
}

}  // namespace

ModelBundle ModelBundle::load(const fs::path& dir, const ModelLoadOptions& options) {
  ModelBundle b = load_folder(dir, options);
  b.model->set_matmul_precision(options.matmul);  // after the adapter, whose saved matrices count too
  return b;
}

ModelBundle ModelBundle::load_folder(const fs::path& dir, const ModelLoadOptions& options) {
  if (!fs::is_directory(dir)) throw Error(dir.string() + ": no such model folder");
  if (worldmodel::is_chameleon_folder(dir)) return load_anole(dir, options);
  for (const char* f : {"config.json", "uniwm_vocabulary.json", "tokenizer.json", "image_tokenizer.safetensors", "uniwm.json"})
    if (!fs::exists(dir / f)) throw Error(dir.string() + ": model file '" + f + "' is missing");
  ModelBundle b{worldmodel::Vocabulary::load(dir / worldmodel::Vocabulary::kFileName),
                worldmodel::BpeTokenizer::load(dir / "tokenizer.json"),
                worldmodel::load_image_tokenizer(dir / "image_tokenizer.safetensors"),
                std::make_unique<worldmodel::Model>(worldmodel::Model::load(dir))};
  const nlohmann::json j = worldmodel::read_json_file(dir / "uniwm.json", "model settings");
  try {
    b.prompt_template = worldmodel::parse_prompt_template(j.at("prompt_template").get<std::string>());
    b.memory = memory::MemoryConfig::from_json(j.at("memory"), (dir / "uniwm.json").string());
    b.step_length = j.value("step_length", 1.0);
    if (j.contains("step_strategy"))
      b.step_strategy = step_strategy_from(j.at("step_strategy").get<std::string>(), (dir / "uniwm.json").string() + ": field 'step_strategy'");
    if (j.contains("world_anchor"))
      b.world_anchor = world_anchor_from(j.at("world_anchor").get<std::string>(), (dir / "uniwm.json").string() + ": field 'world_anchor'");
    check_world_anchor(b.world_anchor, b.prompt_template, b.step_strategy, (dir / "uniwm.json").string());
    if (j.contains("decoding")) {
      const auto& d = j.at("decoding");
      worldmodel::reject_unknown_keys(d, {"stop_threshold", "bin_choice", "image_code_choice"}, (dir / "uniwm.json").string(), "decoding");
      b.decoding.stop_threshold = d.value("stop_threshold", 0.5);
      if (!(b.decoding.stop_threshold > 0.0 && b.decoding.stop_threshold < 1.0))
        throw Error((dir / "uniwm.json").string() + ": field 'decoding.stop_threshold' must be inside (0, 1)");
      if (d.contains("bin_choice"))
        b.decoding.bins = worldmodel::bin_choice_from(d.at("bin_choice").get<std::string>(), (dir / "uniwm.json").string() + ": field 'decoding.bin_choice'");
      if (d.contains("image_code_choice"))
        b.decoding.codes = worldmodel::code_choice_from(d.at("image_code_choice").get<std::string>(),
                                                        (dir / "uniwm.json").string() + ": field 'decoding.image_code_choice'");
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error((dir / "uniwm.json").string() + ": " + e.what());
  }
  const std::string where = dir.string() + ": ";
  if (b.model->config().vocab_size != b.vocab.size())
    throw Error(where + "config.json vocab_size " + std::to_string(b.model->config().vocab_size) + " does not match the vocabulary's " +
                std::to_string(b.vocab.size()));
  if (b.vocab.text().size < b.text.vocab_size())
    throw Error(where + "tokenizer.json has " + std::to_string(b.text.vocab_size()) + " tokens, the vocabulary's text segment " +
                std::to_string(b.vocab.text().size));
  if (b.vocab.image().size != b.images->codebook_size())
    throw Error(where + "image tokenizer has " + std::to_string(b.images->codebook_size()) + " codes, the vocabulary's image segment " +
                std::to_string(b.vocab.image().size));
  for (int l : b.memory.layers)
    if (l < 0 || l >= b.model->config().num_hidden_layers) throw Error(where + "memory layer " + std::to_string(l) + " outside the model");
  b.lora = apply_adapter(*b.model, options);
  return b;
}

void ModelBundle::save(const fs::path& dir) const {
  fs::create_directories(dir);
  model->save(dir);
  vocab.save(dir / worldmodel::Vocabulary::kFileName);
  text.save(dir / "tokenizer.json");
  const auto* patch = dynamic_cast<const worldmodel::PatchVqTokenizer*>(images.get());
  if (!patch) throw Error("model bundle: only patch_vq image tokenizers can be saved");
  patch->save(dir / "image_tokenizer.safetensors");
  const nlohmann::json j = {{"prompt_template", worldmodel::to_string(prompt_template)},
                            {"memory", memory.to_json()},
                            {"step_length", step_length},
                            {"step_strategy", to_string(step_strategy)},
                            {"world_anchor", to_string(world_anchor)},
                            {"decoding",
                             {{"stop_threshold", decoding.stop_threshold},
                              {"bin_choice", worldmodel::to_string(decoding.bins)},
                              {"image_code_choice", worldmodel::to_string(decoding.codes)}}}};
  worldmodel::write_json_file(dir / "uniwm.json", j);
}

}  // namespace uniwm::planner
