#include "worldmodel/bpe_tokenizer.h"

#define PCRE2_CODE_UNIT_WIDTH 8
#include <pcre2.h>

#include <algorithm>
#include <array>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <queue>
#include <set>
#include <tuple>
#include <unordered_set>

#include "worldmodel/json_file.h"
#include "worldmodel/error.h"

namespace uniwm::worldmodel {

using json = nlohmann::json;

namespace {

// The GPT-2 split pattern, as used by the Hugging Face ByteLevel pre-tokenizer.
constexpr const char* kGpt2Pattern =
    R"('s|'t|'re|'ve|'m|'ll|'d| ?\p{L}+| ?\p{N}+| ?[^\s\p{L}\p{N}]+|\s+(?!\S)|\s+)";

std::string utf8_of(std::uint32_t cp) {
  std::string s;
  if (cp < 0x80) {
    s.push_back(static_cast<char>(cp));
  } else if (cp < 0x800) {
    s.push_back(static_cast<char>(0xC0 | (cp >> 6)));
    s.push_back(static_cast<char>(0x80 | (cp & 0x3F)));
  } else {
    s.push_back(static_cast<char>(0xE0 | (cp >> 12)));
    s.push_back(static_cast<char>(0x80 | ((cp >> 6) & 0x3F)));
    s.push_back(static_cast<char>(0x80 | (cp & 0x3F)));
  }
  return s;
}

struct ByteMap {
  std::array<std::uint32_t, 256> codepoint{};
  std::array<std::string, 256> text;
  std::unordered_map<std::uint32_t, std::uint8_t> to_byte;
  ByteMap() {
    std::array<bool, 256> printable{};
    for (int b = '!'; b <= '~'; ++b) printable[b] = true;
    for (int b = 0xA1; b <= 0xAC; ++b) printable[b] = true;
    for (int b = 0xAE; b <= 0xFF; ++b) printable[b] = true;
    std::uint32_t next = 256;
    for (int b = 0; b < 256; ++b) {
      codepoint[b] = printable[b] ? static_cast<std::uint32_t>(b) : next++;
      text[b] = utf8_of(codepoint[b]);
      to_byte[codepoint[b]] = static_cast<std::uint8_t>(b);
    }
  }
};

const ByteMap& byte_map() {
  static const ByteMap map;
  return map;
}

std::uint64_t pair_key(int a, int b) { return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(a)) << 32) | static_cast<std::uint32_t>(b); }

// Byte-level token text back to bytes; false if a character is not in the byte alphabet.
bool token_bytes(const std::string& token, std::string& out) {
  const auto& map = byte_map();
  for (std::size_t i = 0; i < token.size();) {
    const auto c = static_cast<unsigned char>(token[i]);
    std::uint32_t cp;
    int len;
    if (c < 0x80) { cp = c; len = 1; }
    else if ((c >> 5) == 0x6) { cp = c & 0x1F; len = 2; }
    else if ((c >> 4) == 0xE) { cp = c & 0x0F; len = 3; }
    else return false;
    if (i + len > token.size()) return false;
    for (int k = 1; k < len; ++k) cp = (cp << 6) | (static_cast<unsigned char>(token[i + k]) & 0x3F);
    auto it = map.to_byte.find(cp);
    if (it == map.to_byte.end()) return false;
    out.push_back(static_cast<char>(it->second));
    i += len;
  }
  return true;
}

}  // namespace

const std::string& byte_to_unicode(std::uint8_t byte) { return byte_map().text[byte]; }

struct BpeTokenizer::Pattern {
  pcre2_code* code = nullptr;
  explicit Pattern(const std::string& regex = kGpt2Pattern, const std::string& where = "BPE: the GPT-2 split pattern") {
    int err = 0;
    PCRE2_SIZE offset = 0;
    code = pcre2_compile(reinterpret_cast<PCRE2_SPTR>(regex.c_str()), regex.size(),
                         PCRE2_UTF | PCRE2_UCP | PCRE2_MATCH_INVALID_UTF, &err, &offset, nullptr);
    if (code == nullptr) {
      PCRE2_UCHAR message[256];
      pcre2_get_error_message(err, message, sizeof message);
      throw Error(where + ": cannot compile regex at offset " + std::to_string(offset) + ": " +
                  reinterpret_cast<const char*>(message));
    }
    pcre2_jit_compile(code, PCRE2_JIT_COMPLETE);
  }
  ~Pattern() { pcre2_code_free(code); }
  Pattern(const Pattern&) = delete;
  Pattern& operator=(const Pattern&) = delete;

  // The matches of the pattern in text, as [begin, end) byte ranges (empty matches skipped).
  std::vector<std::pair<std::size_t, std::size_t>> matches(std::string_view text) const {
    std::vector<std::pair<std::size_t, std::size_t>> out;
    pcre2_match_data* md = pcre2_match_data_create_from_pattern(code, nullptr);
    PCRE2_SIZE start = 0;
    while (start < text.size()) {
      const int rc = pcre2_match(code, reinterpret_cast<PCRE2_SPTR>(text.data()), text.size(), start, 0, md, nullptr);
      if (rc < 0) break;
      const PCRE2_SIZE* ov = pcre2_get_ovector_pointer(md);
      if (ov[1] == ov[0]) {
        start = ov[0] + 1;
        continue;
      }
      out.emplace_back(ov[0], ov[1]);
      start = ov[1];
    }
    pcre2_match_data_free(md);
    return out;
  }

  // Splits text into pre-tokens. Bytes no match covers (invalid UTF-8) become pieces of their own.
  std::vector<std::string_view> split(std::string_view text) const {
    std::vector<std::string_view> pieces;
    pcre2_match_data* md = pcre2_match_data_create_from_pattern(code, nullptr);
    PCRE2_SIZE start = 0;
    while (start < text.size()) {
      const int rc = pcre2_match(code, reinterpret_cast<PCRE2_SPTR>(text.data()), text.size(), start, 0, md, nullptr);
      if (rc < 0) {
        pieces.push_back(text.substr(start));
        break;
      }
      const PCRE2_SIZE* ov = pcre2_get_ovector_pointer(md);
      if (ov[0] > start) pieces.push_back(text.substr(start, ov[0] - start));
      if (ov[1] == ov[0]) {  // empty match: cannot happen with this pattern, but never loop
        pieces.push_back(text.substr(ov[0], 1));
        start = ov[0] + 1;
        continue;
      }
      pieces.push_back(text.substr(ov[0], ov[1] - ov[0]));
      start = ov[1];
    }
    pcre2_match_data_free(md);
    return pieces;
  }
};

BpeTokenizer::BpeTokenizer() = default;

void BpeTokenizer::finish_setup(const std::string& where) {
  tokens_.clear();
  for (const auto& [tok, id] : vocab_) {
    if (id < 0) throw Error(where + ": model.vocab: negative id for '" + tok + "'");
    if (!tokens_.emplace(id, tok).second) throw Error(where + ": model.vocab: id " + std::to_string(id) + " used twice");
  }
  merges_.clear();
  for (std::size_t rank = 0; rank < merge_list_.size(); ++rank) {
    const auto& [a, b] = merge_list_[rank];
    const int ia = token_to_id(a), ib = token_to_id(b), im = token_to_id(a + b);
    if (ia < 0 || ib < 0 || im < 0)
      throw Error(where + ": model.merges[" + std::to_string(rank) + "] '" + a + " " + b + "' uses a token not in the vocabulary");
    merges_.emplace(pair_key(ia, ib), std::make_pair(static_cast<int>(rank), im));
  }
  byte_ids_.assign(256, -1);
  for (int b = 0; b < 256; ++b) byte_ids_[b] = token_to_id(byte_to_unicode(static_cast<std::uint8_t>(b)));
  for (const auto& t : added_) {
    if (t.content.empty()) throw Error(where + ": added_tokens: empty content for id " + std::to_string(t.id));
    auto it = tokens_.find(t.id);
    if (it != tokens_.end() && it->second != t.content)
      throw Error(where + ": added_tokens: id " + std::to_string(t.id) + " ('" + t.content + "') collides with vocab token '" + it->second + "'");
  }
  // Longest first, so that matching picks the longest added token at a position.
  std::stable_sort(added_.begin(), added_.end(), [](const AddedToken& a, const AddedToken& b) { return a.content.size() > b.content.size(); });
  pattern_ = std::make_shared<const Pattern>();
}

int BpeTokenizer::token_to_id(const std::string& token) const {
  auto it = vocab_.find(token);
  if (it != vocab_.end()) return it->second;
  for (const auto& t : added_)  // added tokens need not be in the model's vocab (Hugging Face's add_tokens)
    if (t.content == token) return t.id;
  return -1;
}

std::string BpeTokenizer::id_to_token(int id) const {
  for (const auto& t : added_)
    if (t.id == id) return t.content;
  auto it = tokens_.find(id);
  if (it == tokens_.end()) throw Error("BPE: unknown token id " + std::to_string(id));
  return it->second;
}

void BpeTokenizer::add_special_tokens(const std::vector<std::string>& tokens) {
  for (const auto& t : tokens) {
    if (t.empty()) throw Error("BPE: cannot add an empty token");
    const bool known = vocab_.count(t) || std::any_of(added_.begin(), added_.end(), [&](const AddedToken& a) { return a.content == t; });
    if (!known) added_.push_back({vocab_size(), t, true});
  }
  finish_setup("BPE add_special_tokens");
}

int BpeTokenizer::vocab_size() const {
  int n = 0;
  for (const auto& [id, tok] : tokens_) n = std::max(n, id + 1);
  for (const auto& t : added_) n = std::max(n, t.id + 1);
  return n;
}

void BpeTokenizer::encode_piece(std::string_view piece, std::vector<int>& out) const {
  std::string mapped;
  if (ignore_merges_) {
    for (char c : piece) mapped += byte_to_unicode(static_cast<std::uint8_t>(c));
    if (int id = token_to_id(mapped); id >= 0) {
      out.push_back(id);
      return;
    }
  }
  std::vector<int> symbols;
  symbols.reserve(piece.size());
  for (char c : piece) {
    const int id = byte_ids_[static_cast<std::uint8_t>(c)];
    if (id < 0) {
      char hex[8];
      std::snprintf(hex, sizeof hex, "0x%02x", static_cast<unsigned>(static_cast<std::uint8_t>(c)));
      throw Error(std::string("BPE: byte ") + hex + " has no token in the vocabulary");
    }
    symbols.push_back(id);
  }
  // Merge the lowest-ranked adjacent pair (leftmost on ties) until none applies.
  while (symbols.size() > 1) {
    int best_rank = -1, best_pos = -1, best_id = -1;
    for (std::size_t i = 0; i + 1 < symbols.size(); ++i) {
      auto it = merges_.find(pair_key(symbols[i], symbols[i + 1]));
      if (it != merges_.end() && (best_rank < 0 || it->second.first < best_rank)) {
        best_rank = it->second.first;
        best_pos = static_cast<int>(i);
        best_id = it->second.second;
      }
    }
    if (best_rank < 0) break;
    symbols[best_pos] = best_id;
    symbols.erase(symbols.begin() + best_pos + 1);
  }
  out.insert(out.end(), symbols.begin(), symbols.end());
}

// Hugging Face's Split: cuts `text` at the pattern's matches, treating each match as the
// behaviour says.
static void split_by(std::string_view text, const std::vector<std::pair<std::size_t, std::size_t>>& matches,
                     int behavior, std::vector<std::string>& out) {
  enum { kRemoved, kIsolated, kMergedWithPrevious, kMergedWithNext, kContiguous };
  std::vector<std::pair<std::string_view, bool>> parts;  // (text, is a match)
  std::size_t at = 0;
  for (const auto& [b, e] : matches) {
    if (b > at) parts.push_back({text.substr(at, b - at), false});
    parts.push_back({text.substr(b, e - b), true});
    at = e;
  }
  if (at < text.size()) parts.push_back({text.substr(at), false});
  std::vector<std::string> local;
  bool pending_merge = false;
  for (std::size_t i = 0; i < parts.size(); ++i) {
    const auto& [piece, is_match] = parts[i];
    switch (behavior) {
      case kRemoved:
        if (!is_match) local.emplace_back(piece);
        break;
      case kIsolated:
        local.emplace_back(piece);
        break;
      case kMergedWithPrevious:
        if (is_match && !local.empty() && i > 0) local.back() += piece;
        else local.emplace_back(piece);
        break;
      case kMergedWithNext:
        if (pending_merge) local.back() += piece;
        else local.emplace_back(piece);
        pending_merge = is_match;
        break;
      case kContiguous:
        if (is_match && i > 0 && parts[i - 1].second) local.back() += piece;
        else local.emplace_back(piece);
        break;
    }
  }
  for (auto& piece : local) out.push_back(std::move(piece));
}

void BpeTokenizer::pre_tokenize(std::string_view text, std::vector<std::string>& pieces) const {
  pieces.assign(1, std::string(text));
  for (const auto& step : splits_) {
    std::vector<std::string> next;
    for (const auto& p : pieces) split_by(p, step.pattern->matches(p), static_cast<int>(step.behavior), next);
    pieces = std::move(next);
  }
  // ByteLevel: a prefix space per piece when asked, then the GPT-2 pattern when use_regex.
  std::vector<std::string> out;
  for (auto& p : pieces) {
    if (p.empty()) continue;
    if (add_prefix_space_ && p.front() != ' ') p.insert(p.begin(), ' ');
    if (!byte_level_regex_) {
      out.push_back(std::move(p));
      continue;
    }
    for (std::string_view piece : pattern_->split(p)) out.emplace_back(piece);
  }
  pieces = std::move(out);
}

void BpeTokenizer::encode_ordinary(std::string_view text, std::vector<int>& out) const {
  if (text.empty()) return;
  std::vector<std::string> pieces;
  pre_tokenize(text, pieces);
  for (const auto& piece : pieces) encode_piece(piece, out);
}

BpeTokenizer::SplitStep BpeTokenizer::parse_split(const json& step, const std::string& where) {
  SplitStep s;
  const json& pattern = step.at("pattern");
  if (pattern.contains("Regex")) {
    s.regex = pattern.at("Regex").get<std::string>();
  } else if (pattern.contains("String")) {
    // A literal: quoted for PCRE2.
    s.regex = "\\Q" + pattern.at("String").get<std::string>() + "\\E";
  } else {
    throw Error(where + ": a Split pre-tokenizer's pattern must be {\"Regex\": ...} or {\"String\": ...}");
  }
  if (step.value("invert", false)) throw Error(where + ": a Split pre-tokenizer with invert = true is not supported");
  const std::string behavior = step.value("behavior", "Isolated");
  static const std::map<std::string, SplitBehavior> kBehaviors = {
      {"Removed", SplitBehavior::Removed},
      {"Isolated", SplitBehavior::Isolated},
      {"MergedWithPrevious", SplitBehavior::MergedWithPrevious},
      {"MergedWithNext", SplitBehavior::MergedWithNext},
      {"Contiguous", SplitBehavior::Contiguous}};
  auto it = kBehaviors.find(behavior);
  if (it == kBehaviors.end()) throw Error(where + ": Split behavior '" + behavior + "' is unknown");
  s.behavior = it->second;
  s.pattern = std::make_shared<const Pattern>(s.regex, where + ": Split pattern");
  return s;
}

std::vector<int> BpeTokenizer::encode(std::string_view text) const {
  std::vector<int> out;
  std::size_t plain_begin = 0, i = 0;
  while (i < text.size()) {
    const AddedToken* hit = nullptr;
    for (const auto& t : added_) {
      if (text.compare(i, t.content.size(), t.content) == 0) {
        hit = &t;
        break;
      }
    }
    if (hit == nullptr) {
      ++i;
      continue;
    }
    encode_ordinary(text.substr(plain_begin, i - plain_begin), out);
    out.push_back(hit->id);
    i += hit->content.size();
    plain_begin = i;
  }
  encode_ordinary(text.substr(plain_begin), out);
  return out;
}

std::string BpeTokenizer::decode(std::span<const int> ids) const {
  std::string out;
  for (std::size_t k = 0; k < ids.size(); ++k) {
    const int id = ids[k];
    const AddedToken* added = nullptr;
    for (const auto& t : added_)
      if (t.id == id) added = &t;
    if (added) {
      out += added->content;
      continue;
    }
    auto it = tokens_.find(id);
    if (it == tokens_.end())
      throw Error("BPE decode: unknown token id " + std::to_string(id) + " at position " + std::to_string(k));
    if (!token_bytes(it->second, out))
      throw Error("BPE decode: token " + std::to_string(id) + " ('" + it->second + "') is not byte-level text");
  }
  return out;
}

BpeTokenizer BpeTokenizer::train(std::string_view corpus, int vocab_size, const std::vector<std::string>& special_tokens) {
  const int base = static_cast<int>(special_tokens.size()) + 256;
  if (vocab_size < base)
    throw Error("BPE train: vocab size " + std::to_string(vocab_size) + " is below the " + std::to_string(base) +
                " entries the special tokens and the 256 bytes need");
  BpeTokenizer tok;
  int next = 0;
  for (const auto& s : special_tokens) {
    if (s.empty()) throw Error("BPE train: empty special token");
    tok.added_.push_back({next, s, true});
    tok.vocab_[s] = next++;
  }
  // The byte alphabet, ordered by code point as the Hugging Face trainer orders it.
  std::vector<std::pair<std::uint32_t, int>> alphabet;
  for (int b = 0; b < 256; ++b) alphabet.push_back({byte_map().codepoint[b], b});
  std::sort(alphabet.begin(), alphabet.end());
  std::vector<std::string> id_text(next);
  for (const auto& s : special_tokens) id_text[tok.vocab_[s]] = s;
  for (const auto& [cp, b] : alphabet) {
    tok.vocab_[byte_to_unicode(static_cast<std::uint8_t>(b))] = next++;
    id_text.push_back(byte_to_unicode(static_cast<std::uint8_t>(b)));
  }
  tok.finish_setup("BPE train");

  // Word frequencies of the pre-tokenized corpus (special tokens are not part of words).
  std::map<std::string, long long> counts;
  {
    std::vector<std::string_view> chunks{corpus};
    for (const auto& s : special_tokens) {
      std::vector<std::string_view> split;
      for (auto c : chunks) {
        std::size_t p = 0, q;
        while ((q = c.find(s, p)) != std::string_view::npos) {
          split.push_back(c.substr(p, q - p));
          p = q + s.size();
        }
        split.push_back(c.substr(p));
      }
      chunks = std::move(split);
    }
    for (auto c : chunks)
      for (auto piece : tok.pattern_->split(c)) ++counts[std::string(piece)];
  }
  std::vector<std::vector<int>> words;
  std::vector<long long> freq;
  for (const auto& [w, n] : counts) {
    std::vector<int> sym;
    for (char c : w) sym.push_back(tok.byte_ids_[static_cast<std::uint8_t>(c)]);
    words.push_back(std::move(sym));
    freq.push_back(n);
  }
  std::unordered_map<std::uint64_t, long long> pair_count;
  std::unordered_map<std::uint64_t, std::unordered_set<int>> where;
  auto add_pairs = [&](int w, long long sign) {
    const auto& s = words[w];
    for (std::size_t i = 0; i + 1 < s.size(); ++i) {
      const auto k = pair_key(s[i], s[i + 1]);
      pair_count[k] += sign * freq[w];
      if (sign > 0) where[k].insert(w);
    }
  };
  for (int w = 0; w < static_cast<int>(words.size()); ++w) add_pairs(w, +1);
  // Max-heap of (count, pair) with lazy invalidation; ties broken by the smaller pair key.
  using Item = std::pair<long long, std::uint64_t>;
  auto cmp = [](const Item& a, const Item& b) { return a.first != b.first ? a.first < b.first : a.second > b.second; };
  std::priority_queue<Item, std::vector<Item>, decltype(cmp)> heap(cmp);
  for (const auto& [k, n] : pair_count) heap.push({n, k});

  while (static_cast<int>(tok.vocab_.size()) < vocab_size && !heap.empty()) {
    auto [n, key] = heap.top();
    heap.pop();
    auto pc = pair_count.find(key);
    if (pc == pair_count.end() || pc->second != n) continue;  // stale entry
    if (n < 2) break;  // a pair seen once teaches nothing
    const int a = static_cast<int>(key >> 32), b = static_cast<int>(key & 0xffffffffu);
    const std::string merged = id_text[a] + id_text[b];
    int id = tok.token_to_id(merged);
    if (id < 0) {
      id = next++;
      tok.vocab_[merged] = id;
      id_text.push_back(merged);
    }
    tok.merge_list_.push_back({id_text[a], id_text[b]});
    std::set<std::uint64_t> touched;
    for (int w : where[key]) {
      auto& s = words[w];
      bool has = false;
      for (std::size_t i = 0; i + 1 < s.size(); ++i) has |= (s[i] == a && s[i + 1] == b);
      if (!has) continue;
      for (std::size_t i = 0; i + 1 < s.size(); ++i) touched.insert(pair_key(s[i], s[i + 1]));
      add_pairs(w, -1);
      std::vector<int> out;
      for (std::size_t i = 0; i < s.size(); ++i) {
        if (i + 1 < s.size() && s[i] == a && s[i + 1] == b) {
          out.push_back(id);
          ++i;
        } else {
          out.push_back(s[i]);
        }
      }
      s = std::move(out);
      add_pairs(w, +1);
      for (std::size_t i = 0; i + 1 < s.size(); ++i) touched.insert(pair_key(s[i], s[i + 1]));
    }
    pair_count.erase(key);
    touched.erase(key);
    for (auto k : touched) {
      auto it = pair_count.find(k);
      if (it != pair_count.end() && it->second > 0) heap.push({it->second, k});
    }
  }
  tok.finish_setup("BPE train");
  return tok;
}

json BpeTokenizer::to_json() const {
  json added = json::array();
  std::vector<AddedToken> by_id = added_;
  std::sort(by_id.begin(), by_id.end(), [](const AddedToken& a, const AddedToken& b) { return a.id < b.id; });
  for (const auto& t : by_id)
    added.push_back({{"id", t.id}, {"content", t.content}, {"single_word", false}, {"lstrip", false},
                     {"rstrip", false}, {"normalized", false}, {"special", t.special}});
  json merges = json::array();
  for (const auto& [a, b] : merge_list_) merges.push_back(a + " " + b);
  const json byte_level = {{"type", "ByteLevel"}, {"add_prefix_space", add_prefix_space_}, {"trim_offsets", true}, {"use_regex", byte_level_regex_}};
  static const char* kBehaviorNames[] = {"Removed", "Isolated", "MergedWithPrevious", "MergedWithNext", "Contiguous"};
  json pre_tokenizer = byte_level;
  if (!splits_.empty()) {
    json steps = json::array();
    for (const auto& step : splits_)
      steps.push_back({{"type", "Split"}, {"pattern", {{"Regex", step.regex}}},
                       {"behavior", kBehaviorNames[static_cast<int>(step.behavior)]}, {"invert", false}});
    steps.push_back(byte_level);
    pre_tokenizer = {{"type", "Sequence"}, {"pretokenizers", steps}};
  }
  return {{"version", "1.0"},
          {"truncation", nullptr},
          {"padding", nullptr},
          {"added_tokens", added},
          {"normalizer", nullptr},
          {"pre_tokenizer", pre_tokenizer},
          {"post_processor", nullptr},
          {"decoder", byte_level},
          {"model",
           {{"type", "BPE"}, {"dropout", nullptr}, {"unk_token", nullptr}, {"continuing_subword_prefix", nullptr},
            {"end_of_word_suffix", nullptr}, {"fuse_unk", false}, {"byte_fallback", false}, {"ignore_merges", ignore_merges_},
            {"vocab", vocab_}, {"merges", merges}}}};
}

BpeTokenizer BpeTokenizer::from_json(const json& j, const std::string& where) {
  BpeTokenizer tok;
  try {
    if (!j.is_object()) throw Error(where + ": not a JSON object");
    if (!j.contains("model") || !j["model"].is_object()) throw Error(where + ": field 'model' is missing");
    const json& model = j["model"];
    const std::string type = model.value("type", "");
    if (type != "BPE") throw Error(where + ": field 'model.type' is '" + type + "', only BPE is supported");
    if (model.contains("byte_fallback") && model["byte_fallback"].is_boolean() && model["byte_fallback"].get<bool>())
      throw Error(where + ": field 'model.byte_fallback' = true is not supported (byte-level BPE only)");
    // ByteLevel, or a Sequence of Splits ending in ByteLevel (Chameleon's).
    const json& pre = j.value("pre_tokenizer", json());
    std::vector<json> steps;
    if (pre.is_object() && pre.value("type", "") == "Sequence" && pre.contains("pretokenizers") && pre["pretokenizers"].is_array())
      steps.assign(pre["pretokenizers"].begin(), pre["pretokenizers"].end());
    else
      steps.push_back(pre);
    if (steps.empty() || !steps.back().is_object() || steps.back().value("type", "") != "ByteLevel")
      throw Error(where + ": field 'pre_tokenizer' must be ByteLevel, or a Sequence of Split steps ending in ByteLevel");
    for (std::size_t i = 0; i + 1 < steps.size(); ++i) {
      if (!steps[i].is_object() || steps[i].value("type", "") != "Split")
        throw Error(where + ": pre_tokenizer step " + std::to_string(i) + " is '" +
                    (steps[i].is_object() ? steps[i].value("type", "") : std::string("?")) + "', only Split and ByteLevel are supported");
      tok.splits_.push_back(parse_split(steps[i], where + ": pre_tokenizer step " + std::to_string(i)));
    }
    tok.byte_level_regex_ = steps.back().value("use_regex", true);
    tok.add_prefix_space_ = steps.back().value("add_prefix_space", false);
    if (!j.value("normalizer", json()).is_null()) throw Error(where + ": field 'normalizer' must be null");
    tok.ignore_merges_ = model.contains("ignore_merges") && model["ignore_merges"].is_boolean() && model["ignore_merges"].get<bool>();
    if (!model.contains("vocab") || !model["vocab"].is_object()) throw Error(where + ": field 'model.vocab' is missing");
    for (auto it = model["vocab"].begin(); it != model["vocab"].end(); ++it) {
      if (!it.value().is_number_integer()) throw Error(where + ": model.vocab['" + it.key() + "'] is not an integer");
      tok.vocab_[it.key()] = it.value().get<int>();
    }
    if (!model.contains("merges") || !model["merges"].is_array()) throw Error(where + ": field 'model.merges' is missing");
    std::size_t rank = 0;
    for (const json& m : model["merges"]) {
      if (m.is_string()) {
        const std::string s = m.get<std::string>();
        const auto sp = s.find(' ');
        if (sp == std::string::npos || sp == 0 || sp + 1 >= s.size())
          throw Error(where + ": model.merges[" + std::to_string(rank) + "] '" + s + "' is not 'left right'");
        tok.merge_list_.push_back({s.substr(0, sp), s.substr(sp + 1)});
      } else if (m.is_array() && m.size() == 2 && m[0].is_string() && m[1].is_string()) {
        tok.merge_list_.push_back({m[0].get<std::string>(), m[1].get<std::string>()});
      } else {
        throw Error(where + ": model.merges[" + std::to_string(rank) + "] is neither a string nor a pair");
      }
      ++rank;
    }
    if (j.contains("added_tokens") && !j["added_tokens"].is_null()) {
      if (!j["added_tokens"].is_array()) throw Error(where + ": field 'added_tokens' is not an array");
      for (const json& t : j["added_tokens"])
        tok.added_.push_back({t.at("id").get<int>(), t.at("content").get<std::string>(), t.value("special", false)});
    }
  } catch (const json::exception& e) {
    throw Error(where + ": malformed tokenizer.json: " + e.what());
  }
  tok.finish_setup(where);
  return tok;
}

BpeTokenizer BpeTokenizer::load(const std::filesystem::path& path) {
  return from_json(read_json_file(path, "tokenizer"), path.string());
}

void BpeTokenizer::save(const std::filesystem::path& path) const { write_json_file(path, to_json()); }

}  // namespace uniwm::worldmodel
