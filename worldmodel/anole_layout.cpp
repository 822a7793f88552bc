#include "worldmodel/anole_layout.h"

#include <nlohmann/json.hpp>

#include "worldmodel/bpe_tokenizer.h"
#include "worldmodel/official_prompt.h"
#include "worldmodel/chameleon_image_processor.h"
#include "worldmodel/chameleon_vocabulary_map.h"
#include "worldmodel/chameleon_vqgan.h"
#include "worldmodel/checkpoint.h"
#include "worldmodel/error.h"
#include "worldmodel/json_file.h"
#include "worldmodel/model.h"
#include "worldmodel/tensor_source.h"

namespace uniwm::worldmodel {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

// Text the BPE merges are learnt from: navigation prompts in the style UniWM uses.
constexpr const char* kCorpus =
    "You are a navigation agent. Given the start observation, the goal observation and the current observation, "
    "predict the next action. Move by dx, dy and dyaw, or Stop when the goal is reached. The robot moves forward "
    "through the corridor, turns left at the door, passes the office and stops in front of the goal. Imagine the "
    "next egocentric view after the action. The current view shows a hallway with a window on the right side. "
    "Predict the next observation of the robot given the action and the current observation. ";

// Records the names and shapes a network asks for and hands out zeros.
class ShapeRecorder final : public TensorSource {
 public:
  std::vector<float> read_f32(const std::string& name, const std::vector<std::int64_t>& shape) const override {
    std::int64_t n = 1;
    for (auto d : shape) n *= d;
    shapes.emplace_back(name, shape);
    return std::vector<float>(static_cast<std::size_t>(n), 0.0f);
  }
  mutable std::vector<std::pair<std::string, std::vector<std::int64_t>>> shapes;
};

// Random weights with ImageOpeningShift applied to the embedding and lm_head.
class ImageOpeningTensors final : public TensorSource {
 public:
  ImageOpeningTensors(const TensorSource& inner, int layers, int boi) : inner_(inner), layers_(layers), boi_(boi) {}
  std::vector<float> read_f32(const std::string& name, const std::vector<std::int64_t>& shape) const override {
    std::vector<float> v = inner_.read_f32(name, shape);
    if (shape.size() != 2) return v;
    const auto hidden = static_cast<std::size_t>(shape[1]);
    const double unit = 1.0 / std::sqrt(static_cast<double>(hidden));
    if (name == "model.embed_tokens.weight") {
      const auto shift = static_cast<float>(ImageOpeningShift::embedding_shift(layers_) * unit);
      for (float& x : v) x += shift;
    } else if (name == "lm_head.weight") {
      std::fill_n(v.begin() + static_cast<std::ptrdiff_t>(boi_ * hidden), hidden, static_cast<float>(ImageOpeningShift::kBoiWeight * unit));
    }
    return v;
  }

 private:
  const TensorSource& inner_;
  int layers_, boi_;
};

std::string image_token_name(int code) {
  std::string digits = std::to_string(code), name = "IMGIMG";
  for (char d : digits) name.push_back(static_cast<char>('A' + (d - '0')));
  return name + "Z";
}

std::string reserved_name(int id) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "<reserved%05d>", id - 4);
  return buf;
}

// vocabulary_map and tokenizer.json of the layout.
std::pair<json, json> vocabulary(int vocab_size, int codes) {
  const int eot_id = codes + 518, image_id = codes + 519, text_begin = codes + 520;
  const int needed = text_begin + 256;
  if (vocab_size < needed)
    throw Error("config: field 'vocab_size' " + std::to_string(vocab_size) + " cannot hold the Anole layout of " +
                std::to_string(codes) + " image codes and the byte tokens (needs at least " + std::to_string(needed) + ")");
  json map = json::object();
  std::vector<std::pair<int, std::string>> specials = {{0, ChameleonVocabularyMap::kBos},        {1, ChameleonVocabularyMap::kPad},
                                                       {2, ChameleonVocabularyMap::kEos},        {3, "<unk>"},
                                                       {codes + 4, ChameleonVocabularyMap::kEndImage},
                                                       {codes + 5, ChameleonVocabularyMap::kBeginImage},
                                                       {eot_id, ChameleonVocabularyMap::kEndOfTurn},
                                                       {image_id, ChameleonVocabularyMap::kImagePlaceholder}};
  for (int c = 0; c < codes; ++c) map[image_token_name(c)] = 4 + c;
  // Text: byte-level BPE learnt from the corpus, renumbered to start at text_begin.
  const auto bpe = BpeTokenizer::train(kCorpus, std::min(vocab_size - text_begin, 4096));
  json tok = bpe.to_json();
  json vocab = json::object();
  int text_end = text_begin;
  for (auto it = tok["model"]["vocab"].begin(); it != tok["model"]["vocab"].end(); ++it) {
    const int id = text_begin + it.value().get<int>();
    vocab[it.key()] = id;
    map[it.key()] = id;
    text_end = std::max(text_end, id + 1);
  }
  for (int id = codes + 6; id < vocab_size; ++id) {
    if (id == eot_id || id == image_id || (id >= text_begin && id < text_end)) continue;
    const std::string name = reserved_name(id);
    specials.emplace_back(id, name == ChameleonVocabularyMap::kEndOfTurn ? "<reserved_slot" + std::to_string(id) + ">" : name);
  }
  json added = json::array();
  for (const auto& [id, name] : specials) {
    map[name] = id;
    vocab[name] = id;
    added.push_back({{"id", id}, {"content", name}, {"single_word", false}, {"lstrip", false}, {"rstrip", false},
                     {"normalized", false}, {"special", true}});
  }
  for (int c = 0; c < codes; ++c) vocab[image_token_name(c)] = 4 + c;
  std::sort(added.begin(), added.end(), [](const json& a, const json& b) { return a["id"] < b["id"]; });
  tok["model"]["vocab"] = vocab;
  tok["added_tokens"] = added;
  json steps = json::array();
  for (const char* regex : {"<sentinel:[0-9]+>", "(IMGIMG)((A|B|C|D|E|F|G|H|I|J){1,4})Z", "([\\t\\n]|    |  )", "\\p{N}",
                            "[\\p{P}!-/:-@\\[-`{-~]"})
    steps.push_back({{"type", "Split"}, {"pattern", {{"Regex", regex}}}, {"behavior", "Isolated"}, {"invert", false}});
  steps.push_back({{"type", "ByteLevel"}, {"add_prefix_space", false}, {"trim_offsets", true}, {"use_regex", true}});
  tok["pre_tokenizer"] = {{"type", "Sequence"}, {"pretokenizers", steps}};
  return {map, tok};
}

}  // namespace

void write_anole_folder(const fs::path& dir, const json& input, const AnoleLayoutOptions& options) {
  ModelConfig lm = ModelConfig::from_json(input, "config");
  const VqganConfig vq = VqganConfig::from_json(input.value("vq_config", json::object()), "config");
  auto [map, tokenizer] = vocabulary(lm.vocab_size, vq.num_embeddings);
  if (options.bin_tokens) {
    // As the official train.py: add_tokens(bins, special_tokens=True), then resize the embedding.
    BpeTokenizer with_bins = BpeTokenizer::from_json(tokenizer, "generated tokenizer.json");
    with_bins.add_special_tokens(official::bin_tokens());
    tokenizer = with_bins.to_json();
    lm.vocab_size = with_bins.vocab_size();
  }
  // Check the tokenizer parses as we will read it, before writing anything large.
  BpeTokenizer::from_json(tokenizer, "generated tokenizer.json");
  ChameleonVocabularyMap::from_json(map, "generated vocabulary_map", vq.num_embeddings);

  fs::create_directories(dir);
  json config = input;
  config.update(lm.to_json());
  config["model_type"] = "chameleon";
  config["architectures"] = {"ChameleonForConditionalGeneration"};
  config["vq_config"] = vq.to_json();
  config["vocabulary_map"] = map;
  config["bos_token_id"] = 0;
  config["pad_token_id"] = 1;
  config["eos_token_id"] = 2;
  config["image_token_id"] = map[ChameleonVocabularyMap::kImagePlaceholder];
  write_json_file(dir / "config.json", config);
  write_json_file(dir / "tokenizer.json", tokenizer);
  write_json_file(dir / "preprocessor_config.json",
                  {{"crop_size", {{"height", options.image_size}, {"width", options.image_size}}},
                   {"do_center_crop", true}, {"do_convert_rgb", true}, {"do_normalize", true}, {"do_rescale", true},
                   {"do_resize", true}, {"image_mean", {1.0, 1.0, 1.0}}, {"image_std", {1.0, 1.0, 1.0}},
                   {"image_processor_type", "ChameleonImageProcessor"}, {"processor_class", "ChameleonProcessor"},
                   {"resample", 1}, {"rescale_factor", 0.0078}, {"size", {{"shortest_edge", options.image_size}}}});

  // Every tensor's name and shape: the language model's and the VQGAN's.
  std::vector<TensorToWrite> tensors;
  {
    ParameterSet declared;
    declare_model_tensors(lm, declared);
    for (const auto& t : declared.tensors()) tensors.push_back({t.name, t.shape});
    ShapeRecorder recorder;
    ChameleonImageProcessor processor;
    processor.set_size(vq.resolution);
    ChameleonVqgan(vq, recorder, processor);
    for (const auto& [name, shape] : recorder.shapes) tensors.push_back({name, shape});
  }
  std::sort(tensors.begin(), tensors.end(), [](const TensorToWrite& a, const TensorToWrite& b) { return a.name < b.name; });
  // Generated and written a shard at a time; Anole always has the index.
  const RandomTensors random(options.seed);
  const ImageOpeningTensors opening(random, lm.num_hidden_layers, map[ChameleonVocabularyMap::kBeginImage].get<int>());
  const TensorSource& weights = options.opens_images ? static_cast<const TensorSource&>(opening) : random;
  write_checkpoint(dir, tensors, weights, options.dtype, options.shard_bytes, /*always_index=*/true);
}

}  // namespace uniwm::worldmodel
