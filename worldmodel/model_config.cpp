#include "worldmodel/model_config.h"

#include <atomic>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "worldmodel/json_file.h"
#include "worldmodel/error.h"

namespace uniwm::worldmodel {

using json = nlohmann::json;

void ModelConfig::validate(const std::string& where) const {
  auto positive = [&](int v, const char* field) {
    if (v <= 0) throw Error(where + ": field '" + field + "' must be positive, got " + std::to_string(v));
  };
  positive(vocab_size, "vocab_size");
  positive(hidden_size, "hidden_size");
  positive(intermediate_size, "intermediate_size");
  positive(num_hidden_layers, "num_hidden_layers");
  positive(num_attention_heads, "num_attention_heads");
  positive(num_key_value_heads, "num_key_value_heads");
  positive(max_position_embeddings, "max_position_embeddings");
  if (hidden_size % num_attention_heads != 0)
    throw Error(where + ": hidden_size " + std::to_string(hidden_size) + " is not divisible by num_attention_heads " +
                std::to_string(num_attention_heads));
  if (head_dim() % 2 != 0) throw Error(where + ": head_dim must be even for RoPE");
  if (num_attention_heads % num_key_value_heads != 0)
    throw Error(where + ": num_attention_heads is not a multiple of num_key_value_heads");
  if (!(rope_theta > 0)) throw Error(where + ": field 'rope_theta' must be positive");
  if (!(rms_norm_eps > 0)) throw Error(where + ": field 'rms_norm_eps' must be positive");
}

void ModelConfig::check_positions(int positions, const std::string& what) const {
  if (positions <= max_position_embeddings) return;
  const std::string message = what + " of " + std::to_string(positions) + " positions exceeds max_position_embeddings " +
                              std::to_string(max_position_embeddings);
  if (!positions_past_maximum) throw Error(message);
  static std::atomic<bool> warned{false};
  if (!warned.exchange(true)) std::cerr << "warning: " << message << "; computing past it, as Hugging Face does\n";
}

json ModelConfig::to_json() const {
  return {{"architectures", {"ChameleonForConditionalGeneration"}},
          {"model_type", "chameleon"},
          {"vocab_size", vocab_size},
          {"hidden_size", hidden_size},
          {"intermediate_size", intermediate_size},
          {"num_hidden_layers", num_hidden_layers},
          {"num_attention_heads", num_attention_heads},
          {"num_key_value_heads", num_key_value_heads},
          {"max_position_embeddings", max_position_embeddings},
          {"rope_theta", rope_theta},
          {"rms_norm_eps", rms_norm_eps},
          {"swin_norm", swin_norm},
          {"qk_layernorm", true},
          {"hidden_act", "silu"},
          {"tie_word_embeddings", false}};
}

ModelConfig ModelConfig::from_json(const json& j, const std::string& where) {
  if (!j.is_object()) throw Error(where + ": config is not a JSON object");
  // A full Chameleon config.json nests the language model fields at top level and a
  // vq_config beside them; only the language model fields matter here.
  ModelConfig c;
  auto get_int = [&](const char* field, int& out, bool required) {
    if (!j.contains(field)) {
      if (required) throw Error(where + ": field '" + std::string(field) + "' is missing");
      return;
    }
    if (!j[field].is_number_integer()) throw Error(where + ": field '" + std::string(field) + "' is not an integer");
    out = j[field].get<int>();
  };
  get_int("vocab_size", c.vocab_size, true);
  get_int("hidden_size", c.hidden_size, true);
  get_int("intermediate_size", c.intermediate_size, true);
  get_int("num_hidden_layers", c.num_hidden_layers, true);
  get_int("num_attention_heads", c.num_attention_heads, true);
  c.num_key_value_heads = c.num_attention_heads;
  get_int("num_key_value_heads", c.num_key_value_heads, false);
  get_int("max_position_embeddings", c.max_position_embeddings, false);
  auto get_double = [&](const char* field, double& out) {
    if (!j.contains(field)) return;
    if (!j[field].is_number()) throw Error(where + ": field '" + std::string(field) + "' is not a number");
    out = j[field].get<double>();
  };
  get_double("rope_theta", c.rope_theta);
  get_double("rms_norm_eps", c.rms_norm_eps);
  if (j.contains("swin_norm")) {
    if (!j["swin_norm"].is_boolean()) throw Error(where + ": field 'swin_norm' is not a boolean");
    c.swin_norm = j["swin_norm"].get<bool>();
  }
  c.positions_past_maximum = j.contains("vq_config");
  if (j.contains("tie_word_embeddings") && j["tie_word_embeddings"].is_boolean() && j["tie_word_embeddings"].get<bool>())
    throw Error(where + ": field 'tie_word_embeddings' = true is not supported (Chameleon unties lm_head)");
  c.validate(where);
  return c;
}

ModelConfig ModelConfig::load(const std::filesystem::path& path) {
  return from_json(read_json_file(path, "config"), path.string());
}

void ModelConfig::save(const std::filesystem::path& path) const { write_json_file(path, to_json()); }

}  // namespace uniwm::worldmodel
