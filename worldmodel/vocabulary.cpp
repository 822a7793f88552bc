#include "worldmodel/vocabulary.h"

#include <algorithm>
#include <limits>
#include <fstream>
#include <nlohmann/json.hpp>
#include <vector>

#include "worldmodel/bpe_tokenizer.h"
#include "worldmodel/chameleon_vocabulary_map.h"
#include "worldmodel/json_file.h"
#include "worldmodel/error.h"

namespace uniwm::worldmodel {

using json = nlohmann::json;

namespace {

const char* const kRequiredSpecials[] = {SpecialToken::kBos,       SpecialToken::kEos,        SpecialToken::kPad,
                                         SpecialToken::kEndOfTurn, SpecialToken::kBeginImage, SpecialToken::kEndImage};
const char* const kComposedSpecials[] = {SpecialToken::kBos,        SpecialToken::kEos,      SpecialToken::kPad,
                                         SpecialToken::kEndOfTurn,  SpecialToken::kBeginImage,
                                         SpecialToken::kEndImage,   SpecialToken::kStop};

}  // namespace

Vocabulary::Vocabulary(int size, std::map<std::string, int> specials, Segment text, Segment image,
                       ActionBinConfig actions, int action_offset, const std::string& where, std::vector<int> image_ids,
                       int text_base)
    : size_(size), specials_(std::move(specials)), text_(text), image_(image), actions_(std::move(actions)),
      image_ids_(std::move(image_ids)), text_base_(text_base) {
  action_ = {action_offset, actions_.total_tokens()};
  if (!image_ids_.empty()) {
    if (static_cast<int>(image_ids_.size()) != image_.size) throw Error(where + ": the image id map does not cover the image segment");
    image_codes_.assign(image_.size, -1);
    for (int code = 0; code < image_.size; ++code) {
      const int id = image_ids_[code];
      if (!image_.contains(id) || image_codes_[id - image_.offset] != -1)
        throw Error(where + ": image code " + std::to_string(code) + " has id " + std::to_string(id) +
                    ", outside the image block or given to another code");
      image_codes_[id - image_.offset] = code;
    }
  }
  for (const char* name : kRequiredSpecials)
    if (!specials_.count(name)) throw Error(where + ": special token '" + std::string(name) + "' is missing");
  // Every id belongs to at most one segment, and all lie inside [0, size).
  std::vector<std::pair<Segment, std::string>> used{{text_, "text"}, {image_, "image"}, {action_, "action"}};
  for (const auto& [name, id] : specials_) used.push_back({{id, 1}, "special '" + name + "'"});
  for (const auto& [seg, name] : used) {
    if (seg.offset < 0 || seg.size < 0 || seg.offset + seg.size > size_)
      throw Error(where + ": " + name + " segment [" + std::to_string(seg.offset) + ", " +
                  std::to_string(seg.offset + seg.size) + ") lies outside the vocabulary of " + std::to_string(size_));
  }
  std::sort(used.begin(), used.end(), [](const auto& a, const auto& b) { return a.first.offset < b.first.offset; });
  for (std::size_t i = 1; i < used.size(); ++i) {
    const auto& [a, an] = used[i - 1];
    const auto& [b, bn] = used[i];
    if (a.size > 0 && b.size > 0 && a.offset + a.size > b.offset)
      throw Error(where + ": " + an + " and " + bn + " overlap");
  }
}

Vocabulary Vocabulary::compose(int text_tokens, int image_codes, const ActionBinConfig& actions) {
  if (text_tokens < 0 || image_codes < 0) throw Error("vocabulary: negative segment size");
  std::map<std::string, int> specials;
  int next = 0;
  for (const char* name : kComposedSpecials) specials[name] = next++;
  Segment text{next, text_tokens};
  next += text_tokens;
  Segment image{next, image_codes};
  next += image_codes;
  const int action_offset = next;
  next += ActionBinTokenizer(actions).total_tokens();
  return Vocabulary(next, std::move(specials), text, image, actions, action_offset, "vocabulary");
}

json Vocabulary::to_json() const {
  json j = {{"format", "uniwm-vocabulary"},
          {"version", 1},
          {"size", size_},
          {"special", specials_},
          {"text", {{"offset", text_.offset}, {"size", text_.size}}},
          {"image", {{"offset", image_.offset}, {"size", image_.size}}},
          {"action", {{"offset", action_.offset}, {"size", action_.size}, {"bins", actions_.config().to_json()}}}};
  if (!image_ids_.empty()) j["image"]["ids"] = image_ids_;
  if (text_base_ != 0) j["text"]["base"] = text_base_;
  return j;
}

Vocabulary Vocabulary::from_json(const json& j, const std::string& where) {
  try {
    if (j.at("format").get<std::string>() != "uniwm-vocabulary") throw Error(where + ": field 'format' is not uniwm-vocabulary");
    if (j.at("version").get<int>() != 1) throw Error(where + ": unsupported vocabulary version");
    auto seg = [&](const char* key) { return Segment{j.at(key).at("offset").get<int>(), j.at(key).at("size").get<int>()}; };
    const auto actions = ActionBinConfig::from_json(j.at("action").at("bins"), where);
    Vocabulary v(j.at("size").get<int>(), j.at("special").get<std::map<std::string, int>>(), seg("text"), seg("image"),
                 actions, j.at("action").at("offset").get<int>(), where, j.at("image").value("ids", std::vector<int>{}),
                 j.at("text").value("base", 0));
    if (j.at("action").at("size").get<int>() != v.action_.size)
      throw Error(where + ": field 'action.size' " + std::to_string(j.at("action").at("size").get<int>()) +
                  " does not match the bin config (" + std::to_string(v.action_.size) + ")");
    return v;
  } catch (const json::exception& e) {
    throw Error(where + ": invalid vocabulary: " + e.what());
  }
}

Vocabulary Vocabulary::load(const std::filesystem::path& path) {
  return from_json(read_json_file(path, "vocabulary"), path.string());
}

void Vocabulary::save(const std::filesystem::path& path) const { write_json_file(path, to_json()); }

int Vocabulary::special(const std::string& name) const {
  auto it = specials_.find(name);
  if (it == specials_.end()) throw Error("vocabulary: no special token '" + name + "'");
  return it->second;
}

TokenKind Vocabulary::kind(int id) const {
  if (text_.contains(id)) return TokenKind::Text;
  if (image_.contains(id)) return TokenKind::Image;
  if (action_.contains(id)) return TokenKind::Action;
  for (const auto& [name, sid] : specials_)
    if (sid == id) return TokenKind::Special;
  return TokenKind::Unused;
}

void Vocabulary::check(int id, const std::string& where) const {
  if (id < 0 || id >= size_)
    throw Error(where + ": token id " + std::to_string(id) + " outside the vocabulary of " + std::to_string(size_));
}

int Vocabulary::text_token(int bpe_id) const {
  if (bpe_id < text_base_ || bpe_id >= text_base_ + text_.size)
    throw Error("vocabulary: text id " + std::to_string(bpe_id) + " out of range");
  return text_.offset + bpe_id - text_base_;
}

int Vocabulary::text_id(int token) const {
  if (!text_.contains(token)) throw Error("vocabulary: token " + std::to_string(token) + " is not a text token");
  return token - text_.offset + text_base_;
}

int Vocabulary::image_token(int code) const {
  if (code < 0 || code >= image_.size) throw Error("vocabulary: image code " + std::to_string(code) + " out of range");
  return image_ids_.empty() ? image_.offset + code : image_ids_[code];
}

int Vocabulary::image_code(int token) const {
  if (!image_.contains(token)) throw Error("vocabulary: token " + std::to_string(token) + " is not an image token");
  return image_codes_.empty() ? token - image_.offset : image_codes_[token - image_.offset];
}

int Vocabulary::action_token(const ActionBin& bin) const { return action_.offset + actions_.local_id(bin); }

ActionBin Vocabulary::action_bin(int token) const {
  if (!action_.contains(token)) throw Error("vocabulary: token " + std::to_string(token) + " is not an action token");
  return actions_.bin_at(token - action_.offset);
}

Segment Vocabulary::action_dim(int dim) const {
  return {action_.offset + actions_.dim_begin(dim), actions_.dim_end(dim) - actions_.dim_begin(dim)};
}

std::string Vocabulary::describe(int id) const {
  switch (kind(id)) {
    case TokenKind::Text: return "text:" + std::to_string(id - text_.offset);
    case TokenKind::Image: return "img:" + std::to_string(image_code(id));
    case TokenKind::Action: return actions_.token_text(action_bin(id));
    case TokenKind::Special:
      for (const auto& [name, sid] : specials_)
        if (sid == id) return name;
      break;
    case TokenKind::Unused: break;
  }
  return "unused:" + std::to_string(id);
}

Vocabulary Vocabulary::anole(const ChameleonVocabularyMap& map, const BpeTokenizer& text, int model_vocab_size, const std::string& where) {
  std::map<std::string, int> specials{{SpecialToken::kBos, map.id_of(ChameleonVocabularyMap::kBos)},
                                      {SpecialToken::kEos, map.id_of(ChameleonVocabularyMap::kEos)},
                                      {SpecialToken::kPad, map.id_of(ChameleonVocabularyMap::kPad)},
                                      {SpecialToken::kEndOfTurn, map.id_of(ChameleonVocabularyMap::kEndOfTurn)},
                                      {SpecialToken::kBeginImage, map.id_of(ChameleonVocabularyMap::kBeginImage)},
                                      {SpecialToken::kEndImage, map.id_of(ChameleonVocabularyMap::kEndImage)}};
  const int codes = map.image_codes();  // at least one: the map refuses a vocabulary_map without
  std::vector<int> image_ids(codes);
  int first = std::numeric_limits<int>::max();
  for (int c = 0; c < codes; ++c) first = std::min(first, image_ids[c] = map.image_id(c));
  // The official bins, as the tokenizer numbers them (added after the base vocabulary).
  const ActionBinTokenizer bins{ActionBinConfig{}};
  const int action_offset = text.token_to_id(bins.token_text(bins.bin_at(0)));
  if (action_offset < 0)
    throw Error(where + ": tokenizer.json lacks the official bin token " + bins.token_text(bins.bin_at(0)));
  for (int i = 0; i < bins.total_tokens(); ++i) {
    const std::string name = bins.token_text(bins.bin_at(i));
    if (text.token_to_id(name) != action_offset + i)
      throw Error(where + ": tokenizer.json gives the bin token " + name + " id " + std::to_string(text.token_to_id(name)) +
                  ", the official order needs " + std::to_string(action_offset + i));
  }
  if (model_vocab_size < action_offset + bins.total_tokens())
    throw Error(where + ": the model's vocabulary of " + std::to_string(model_vocab_size) + " rows has no room for the bin tokens at " +
                std::to_string(action_offset) + ".." + std::to_string(action_offset + bins.total_tokens() - 1) +
                " (an official UniWM adapter resizes the embedding: pass it with --adapter)");
  // Text: every id after the image block and the specials, up to the bins.
  int text_begin = first + codes;
  for (const auto& [name, id] : specials) text_begin = std::max(text_begin, id + 1);
  const Segment text_segment{text_begin, std::max(0, action_offset - text_begin)};
  return Vocabulary(model_vocab_size, std::move(specials), text_segment, Segment{first, codes}, ActionBinConfig{}, action_offset, where,
                    std::move(image_ids), text_begin);
}

}  // namespace uniwm::worldmodel
