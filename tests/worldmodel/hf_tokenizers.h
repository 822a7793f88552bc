#pragma once
// Hugging Face's own tokenizers library (Rust, through its Node.js binding; deploy/test.sh
// installs the npm package into the build tree) as the reference encoder of the tests.
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "../test_util.h"

namespace uniwm::test {

inline bool have_hf_tokenizers() { return std::filesystem::exists(std::string(UNIWM_NODE_MODULES) + "/tokenizers"); }

// The ids HF tokenizers gives each text (no special tokens added), or nullopt with the
// command's output in `error` when the run fails.
inline std::optional<std::vector<std::vector<int>>> hf_encode(const std::filesystem::path& tokenizer_json,
                                                              const std::vector<std::string>& texts, const TempDir& scratch,
                                                              std::string& error) {
  const auto texts_file = scratch / "hf_texts.json";
  std::ofstream(texts_file) << nlohmann::json(texts).dump();
  const auto r = run_command("NODE_PATH=" + std::string(UNIWM_NODE_MODULES) + " node " + std::string(UNIWM_SOURCE_DIR) +
                             "/tests/worldmodel/hf_tokenizers_encode.js " + tokenizer_json.string() + " " +
                             texts_file.string() + " 2>&1");
  if (r.exit_code != 0) {
    error = r.out;
    return std::nullopt;
  }
  return nlohmann::json::parse(r.out).get<std::vector<std::vector<int>>>();
}

}  // namespace uniwm::test
