#pragma once
// Byte-level BPE text tokenizer in the GPT-2 / Hugging Face style: bytes are mapped to
// printable characters, split by the GPT-2 pattern (PCRE2), and merged by rank. Reads and
// writes the Hugging Face tokenizer.json (model type BPE; pre-tokenizer ByteLevel, or a
// Sequence of regex Splits then ByteLevel as Chameleon's has). No Debian package provides a
// C++ tokenizer of this format, so it is written here.
#include <cstdint>
#include <filesystem>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

namespace uniwm::worldmodel {

struct AddedToken {
  int id = 0;
  std::string content;
  bool special = true;
};

class BpeTokenizer {
 public:
  // Learns merges from a corpus until the vocabulary (special tokens + 256 bytes + merges)
  // holds vocab_size entries or no pair occurs twice.
  static BpeTokenizer train(std::string_view corpus, int vocab_size, const std::vector<std::string>& special_tokens = {});
  static BpeTokenizer load(const std::filesystem::path& path);
  static BpeTokenizer from_json(const nlohmann::json& j, const std::string& where);
  nlohmann::json to_json() const;
  void save(const std::filesystem::path& path) const;

  // Any byte string, valid UTF-8 or not. Added tokens in the text are matched first.
  std::vector<int> encode(std::string_view text) const;
  // Throws naming the first unknown id.
  std::string decode(std::span<const int> ids) const;

  int vocab_size() const;  // one past the largest id
  // Hugging Face's add_tokens(tokens, special_tokens=True): each token not yet known gets the
  // next id (vocab_size() at that moment) and is matched whole before splitting.
  void add_special_tokens(const std::vector<std::string>& tokens);
  const std::vector<AddedToken>& added_tokens() const { return added_; }
  int merges() const { return static_cast<int>(merge_list_.size()); }
  int token_to_id(const std::string& token) const;  // -1 when absent
  std::string id_to_token(int id) const;           // byte-level form; throws when absent

 private:
  BpeTokenizer();
  void finish_setup(const std::string& where);
  void encode_piece(std::string_view piece, std::vector<int>& out) const;
  void encode_ordinary(std::string_view text, std::vector<int>& out) const;

  std::unordered_map<std::string, int> vocab_;
  std::unordered_map<int, std::string> tokens_;
  std::vector<std::pair<std::string, std::string>> merge_list_;
  std::unordered_map<std::uint64_t, std::pair<int, int>> merges_;  // (left, right) -> (rank, merged id)
  std::vector<AddedToken> added_;
  std::vector<int> byte_ids_;  // id of each single byte's token, -1 when missing
  bool add_prefix_space_ = false;
  bool ignore_merges_ = false;
  struct Pattern;
  // HF Split pre-tokenizer behaviours (SplitDelimiterBehavior).
  enum class SplitBehavior { Removed, Isolated, MergedWithPrevious, MergedWithNext, Contiguous };
  struct SplitStep {
    std::string regex;
    SplitBehavior behavior = SplitBehavior::Isolated;
    std::shared_ptr<const Pattern> pattern;
  };
  // The pre-tokenizer: these splits in order, then ByteLevel (GPT-2 pattern when byte_level_regex_).
  std::vector<SplitStep> splits_;
  bool byte_level_regex_ = true;
  std::shared_ptr<const Pattern> pattern_;  // the GPT-2 pattern
  void pre_tokenize(std::string_view text, std::vector<std::string>& pieces) const;
  static SplitStep parse_split(const nlohmann::json& step, const std::string& where);
};

// GPT-2's reversible byte -> printable character map (UTF-8 of the character).
const std::string& byte_to_unicode(std::uint8_t byte);

}  // namespace uniwm::worldmodel
