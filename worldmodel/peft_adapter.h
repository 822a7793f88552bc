#pragma once
// PEFT LoRA adapters as Hugging Face PEFT's save_pretrained writes them: adapter_config.json
// (peft_type LORA, r, lora_alpha, target_modules, modules_to_save, use_rslora) and
// adapter_model.safetensors with names "base_model.model.<module>.lora_A.weight" [r, in] and
// ".lora_B.weight" [out, r], modules saved whole as "base_model.model.<module>.weight" (lm_head,
// a resized embedding). Applied to a model folder merged (owned weights, W += s B A) or
// unmerged (a Transformer with the adapters, for mapped weights); and written back in the
// same layout, so PEFT can load what `uniwm train` produces.
#include <filesystem>
#include <map>
#include <memory>
#include <string>

#include "worldmodel/lora.h"
#include "worldmodel/model.h"
#include "worldmodel/safetensors.h"

namespace uniwm::worldmodel {

class PeftAdapter {
 public:
  static constexpr const char* kConfigFile = "adapter_config.json";
  static constexpr const char* kWeightsFile = "adapter_model.safetensors";
  static constexpr const char* kPrefix = "base_model.model.";

  // Reads and checks an adapter folder against the base model's config: unsupported PEFT
  // settings, tensors of another architecture or rank, missing factors all fail here, naming
  // the file and the tensor.
  static PeftAdapter load(const std::filesystem::path& dir, const ModelConfig& base);

  const LoraAdapters& lora() const { return lora_; }
  // Whole modules the adapter replaces (our tensor names), e.g. lm_head.weight.
  const std::map<std::string, WeightMatrix>& saved_modules() const { return saved_; }

  // Replaces the saved modules in the model (the vocabulary may grow); with merge, adds
  // s B A into the attention weights too (owned models only; a mapped model runs the factors
  // unmerged: Transformer(model, adapter.lora())).
  void apply_to(Model& model, bool merge) const;

  // Writes adapter_config.json and adapter_model.safetensors for LoRA adapters (and, when
  // given, modules saved whole from `model`, e.g. {"lm_head.weight"}).
  static void save(const std::filesystem::path& dir, const LoraAdapters& lora, const std::string& base_model,
                   const Model* model = nullptr, const std::vector<std::string>& modules_to_save = {});

 private:
  PeftAdapter(LoraAdapters lora, std::shared_ptr<const SafetensorsFile> file) : lora_(std::move(lora)), file_(std::move(file)) {}
  LoraAdapters lora_;
  std::shared_ptr<const SafetensorsFile> file_;
  std::map<std::string, WeightMatrix> saved_;
};

// True when `dir` holds a PEFT adapter (adapter_config.json).
bool is_peft_adapter(const std::filesystem::path& dir);

}  // namespace uniwm::worldmodel
