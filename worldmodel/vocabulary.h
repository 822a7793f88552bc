#pragma once
// The unified id space of the backbone: special tokens, text BPE tokens, image codes and
// action bin tokens, each a contiguous segment. Written as JSON next to every checkpoint.
#include <filesystem>
#include <map>
#include <nlohmann/json_fwd.hpp>
#include <string>
#include <vector>

#include "worldmodel/action_tokenizer.h"

namespace uniwm::worldmodel {

class BpeTokenizer;
class ChameleonVocabularyMap;

enum class TokenKind { Special, Text, Image, Action, Unused };

// Names of the special tokens every vocabulary has.
struct SpecialToken {
  static constexpr const char* kBos = "<s>";
  static constexpr const char* kEos = "</s>";
  static constexpr const char* kPad = "<pad>";
  static constexpr const char* kEndOfTurn = "<eot>";
  static constexpr const char* kBeginImage = "<boi>";
  static constexpr const char* kEndImage = "<eoi>";
  static constexpr const char* kStop = "<stop>";
};

struct Segment {
  int offset = 0;
  int size = 0;
  bool contains(int id) const { return id >= offset && id < offset + size; }
};

class Vocabulary {
 public:
  static constexpr const char* kFileName = "uniwm_vocabulary.json";

  // Sequential layout: the 7 special tokens, then text, image codes, action bins.
  static Vocabulary compose(int text_tokens, int image_codes, const ActionBinConfig& actions = {});
  // A Hugging Face Chameleon/Anole folder's ids with the official UniWM bin tokens: the image
  // ids from vocabulary_map (in any order of codes, on a contiguous block), the bins as the
  // text tokenizer numbers them (contiguous, in the official order), text ids as the
  // tokenizer gives them, <eot> = <reserved08706>, <boi> = <racm3:break>, <eoi> = <eoss>, and
  // no <stop> (the official model says "Stop" in text). Throws naming the token at fault.
  static Vocabulary anole(const ChameleonVocabularyMap& map, const BpeTokenizer& text, int model_vocab_size,
                          const std::string& where);

  static Vocabulary from_json(const nlohmann::json& j, const std::string& where);
  nlohmann::json to_json() const;
  static Vocabulary load(const std::filesystem::path& path);
  void save(const std::filesystem::path& path) const;

  int size() const { return size_; }
  int special(const std::string& name) const;  // throws for an unknown name
  int bos() const { return special(SpecialToken::kBos); }
  int eos() const { return special(SpecialToken::kEos); }
  int pad() const { return special(SpecialToken::kPad); }
  int end_of_turn() const { return special(SpecialToken::kEndOfTurn); }
  int begin_image() const { return special(SpecialToken::kBeginImage); }
  int end_image() const { return special(SpecialToken::kEndImage); }
  int stop() const { return special(SpecialToken::kStop); }
  bool has_stop() const { return specials_.count(SpecialToken::kStop) != 0; }
  const std::map<std::string, int>& specials() const { return specials_; }

  const Segment& text() const { return text_; }
  const Segment& image() const { return image_; }
  const Segment& action() const { return action_; }
  const ActionBinTokenizer& actions() const { return actions_; }

  TokenKind kind(int id) const;
  int text_token(int bpe_id) const;
  int text_id(int token) const;
  int image_token(int code) const;
  int image_code(int token) const;
  int action_token(const ActionBin& bin) const;
  ActionBin action_bin(int token) const;
  // Ids of one action dimension's bins, [begin, end).
  Segment action_dim(int dim) const;

  std::string describe(int id) const;  // "<s>", "text:17", "img:5", "<dx_pos_bin_03>"
  void check(int id, const std::string& where) const;  // throws for ids outside [0, size)

 private:
  Vocabulary(int size, std::map<std::string, int> specials, Segment text, Segment image, ActionBinConfig actions,
             int action_offset, const std::string& where, std::vector<int> image_ids = {}, int text_base = 0);
  int size_ = 0;
  // Image code -> id when the codes are not in id order (Anole), with the inverse; empty: offset.
  std::vector<int> image_ids_, image_codes_;
  int text_base_ = 0;  // the text tokenizer's id of the text segment's first token
  std::map<std::string, int> specials_;
  Segment text_, image_, action_;
  ActionBinTokenizer actions_;
};

}  // namespace uniwm::worldmodel
