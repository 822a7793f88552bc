#include "worldmodel/bpe_tokenizer.h"

#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "../test_util.h"
#include "hf_tokenizers.h"
#include "worldmodel/error.h"

namespace uniwm::worldmodel {
namespace {

using json = nlohmann::json;

// A fixed pseudo-random text in several scripts, large enough for a few hundred merges.
std::string corpus() {
  const char* words[] = {"the", "robot", "moves", "forward", "turns", "left", "right", "goal", "image", "memory",
                         "navigation", "world", "model", "action", "observation", "step", "it's", "we'll", "2026",
                         "3.14", "naïve", "café", "日本語", "テキスト", "🤖", "—", "(x,", "y)", "..."};
  std::mt19937 rng(2026);
  std::string s;
  for (int i = 0; i < 6000; ++i) {
    s += words[rng() % (sizeof words / sizeof *words)];
    s += (rng() % 11 == 0) ? "\n" : (rng() % 7 == 0 ? "  " : " ");
  }
  return s +
         "The robot moves forward. The robot turns left; it's 12.5 metres to the goal!\n"
         "naïve café — 日本語のテキスト, emoji 🤖🚀, tabs\tand  double  spaces.\n";
}

// A hand-built tokenizer.json whose merges have a known effect.
json tiny_tokenizer_json() {
  json vocab = json::object();
  int next = 0;
  for (int b = 0; b < 256; ++b) vocab[byte_to_unicode(static_cast<std::uint8_t>(b))] = next++;
  for (const char* t : {"ll", "he", "hell", "hello", "Ġw", "el"}) vocab[t] = next++;
  return {{"version", "1.0"},
          {"added_tokens", json::array({{{"id", 300}, {"content", "<s>"}, {"special", true}}})},
          {"normalizer", nullptr},
          {"pre_tokenizer", {{"type", "ByteLevel"}, {"add_prefix_space", false}, {"use_regex", true}}},
          {"decoder", {{"type", "ByteLevel"}}},
          {"model", {{"type", "BPE"}, {"vocab", vocab}, {"merges", json::array({"l l", "h e", "he ll", json::array({"hell", "o"}), "Ġ w", "e l"})}}}};
}

TEST(Bpe, MergesApplyByRankNotPosition) {
  const auto tok = BpeTokenizer::from_json(tiny_tokenizer_json(), "tiny");
  const int ll = tok.token_to_id("ll"), el = tok.token_to_id("el"), e = tok.token_to_id("e");
  EXPECT_EQ(tok.encode("hello"), (std::vector<int>{tok.token_to_id("hello")}));
  // "ell": "l l" (rank 0) beats the leftmost "e l" (rank 5).
  EXPECT_EQ(tok.encode("ell"), (std::vector<int>{e, ll}));
  EXPECT_EQ(tok.encode("el"), (std::vector<int>{el}));
  const auto ids = tok.encode("hello world");
  ASSERT_EQ(ids.size(), 6u);
  EXPECT_EQ(ids[1], tok.token_to_id("Ġw"));
  EXPECT_EQ(tok.decode(ids), "hello world");
}

TEST(Bpe, AddedTokensAreMatchedBeforeSplitting) {
  const auto tok = BpeTokenizer::from_json(tiny_tokenizer_json(), "tiny");
  const auto ids = tok.encode("<s>hello<s><s");
  ASSERT_GE(ids.size(), 3u);
  EXPECT_EQ(ids[0], 300);
  EXPECT_EQ(ids[1], tok.token_to_id("hello"));
  EXPECT_EQ(ids[2], 300);
  EXPECT_EQ(tok.decode(ids), "<s>hello<s><s");
  EXPECT_EQ(tok.vocab_size(), 301);
}

TEST(Bpe, PreTokenizerFollowsTheGpt2Pattern) {
  // With no merges every byte is a token, so the split is invisible; a trained tokenizer
  // never merges across pieces: no token mixes letters with digits or a space inside a word.
  std::string text;
  for (int i = 0; i < 50; ++i) text += "aaaa1111 it's 11 aa ";
  const auto tok = BpeTokenizer::train(text, 400);
  for (int id = 0; id < tok.vocab_size(); ++id) {
    const std::string t = tok.decode(std::vector<int>{id});
    const bool letters = t.find('a') != std::string::npos, digits = t.find('1') != std::string::npos;
    EXPECT_FALSE(letters && digits) << "token '" << t << "' crosses a piece boundary";
    EXPECT_EQ(t.find(' ', 1), std::string::npos) << "token '" << t << "'";
  }
  // "it's" splits as "it" + "'s" (a contraction piece), never "it'" + "s".
  const auto ids = tok.encode("it's");
  ASSERT_EQ(ids.size(), 2u);
  EXPECT_EQ(tok.decode(std::vector<int>{ids[0]}), "it");
  EXPECT_EQ(tok.decode(std::vector<int>{ids[1]}), "'s");
}

TEST(Bpe, TrainingIsDeterministicAndReachesTheVocabSize) {
  const auto a = BpeTokenizer::train(corpus(), 380, {"<s>", "</s>"});
  const auto b = BpeTokenizer::train(corpus(), 380, {"<s>", "</s>"});
  EXPECT_EQ(a.to_json(), b.to_json());
  EXPECT_EQ(a.vocab_size(), 380);
  EXPECT_EQ(a.merges(), 380 - 258);
  // Asking for more than the corpus supports stops when no pair occurs twice.
  EXPECT_LT(BpeTokenizer::train(corpus(), 5000).vocab_size(), 5000);
  EXPECT_EQ(a.token_to_id("<s>"), 0);
  EXPECT_EQ(a.token_to_id("</s>"), 1);
  // Merges make the corpus shorter than its bytes.
  EXPECT_LT(a.encode(corpus()).size(), corpus().size() / 2);
  EXPECT_THROW_WITH(BpeTokenizer::train(corpus(), 100), Error, "below");
}

TEST(Bpe, RoundTripsAnyByteStringIncludingInvalidUtf8) {
  const auto tok = BpeTokenizer::train(corpus(), 700);
  EXPECT_EQ(tok.decode(tok.encode(corpus())), corpus());
  const std::vector<std::string> odd = {"", std::string("\xff\xfe\x00\x01", 4), "\xc3\x28", "\xe2\x82", "caf\xc3\xa9\x80x",
                                        "\xed\xa0\x80 surrogate", "trailing \xf0\x9f\xa4", std::string(1, '\0')};
  for (const auto& s : odd) EXPECT_EQ(tok.decode(tok.encode(s)), s) << testing::PrintToString(s);
  std::mt19937 rng(1);
  for (int k = 0; k < 300; ++k) {
    std::string s(rng() % 40, '\0');
    for (auto& c : s) c = static_cast<char>(rng() % 256);
    ASSERT_EQ(tok.decode(tok.encode(s)), s);
  }
}

TEST(Bpe, SaveLoadKeepsTheEncoding) {
  test::TempDir dir;
  const auto tok = BpeTokenizer::train(corpus(), 650, {"<s>"});
  tok.save(dir / "tokenizer.json");
  const auto back = BpeTokenizer::load(dir / "tokenizer.json");
  EXPECT_EQ(back.encode(corpus()), tok.encode(corpus()));
  EXPECT_EQ(back.to_json(), tok.to_json());
}

TEST(Bpe, MalformedTokenizerJsonGivesClearErrors) {
  test::TempDir dir;
  test::write_bytes(dir / "broken.json", "{\"model\": ");
  EXPECT_THROW_WITH(BpeTokenizer::load(dir / "broken.json"), Error, "broken.json: not valid JSON");
  EXPECT_THROW_WITH(BpeTokenizer::load(dir / "absent.json"), Error, "absent.json: cannot open");
  auto j = tiny_tokenizer_json();
  j["model"]["type"] = "WordPiece";
  EXPECT_THROW_WITH(BpeTokenizer::from_json(j, "t.json"), Error, "'model.type' is 'WordPiece'");
  j = tiny_tokenizer_json();
  j["model"]["merges"].push_back("x zz");
  EXPECT_THROW_WITH(BpeTokenizer::from_json(j, "t.json"), Error, "model.merges[6] 'x zz'");
  j = tiny_tokenizer_json();
  j["model"]["merges"].push_back("nospace");
  EXPECT_THROW_WITH(BpeTokenizer::from_json(j, "t.json"), Error, "model.merges[6]");
  j = tiny_tokenizer_json();
  j["model"].erase("vocab");
  EXPECT_THROW_WITH(BpeTokenizer::from_json(j, "t.json"), Error, "'model.vocab' is missing");
  j = tiny_tokenizer_json();
  j["model"]["vocab"]["ll"] = "x";
  EXPECT_THROW_WITH(BpeTokenizer::from_json(j, "t.json"), Error, "model.vocab['ll']");
  j = tiny_tokenizer_json();
  j["model"]["vocab"]["ll"] = 0;
  EXPECT_THROW_WITH(BpeTokenizer::from_json(j, "t.json"), Error, "used twice");
  j = tiny_tokenizer_json();
  j["pre_tokenizer"] = {{"type", "Whitespace"}};
  EXPECT_THROW_WITH(BpeTokenizer::from_json(j, "t.json"), Error, "'pre_tokenizer'");
  j = tiny_tokenizer_json();
  j["added_tokens"][0].erase("content");
  EXPECT_THROW_WITH(BpeTokenizer::from_json(j, "t.json"), Error, "t.json");
}

TEST(Bpe, UnknownIdsAndMissingBytesAreErrors) {
  const auto tok = BpeTokenizer::from_json(tiny_tokenizer_json(), "tiny");
  EXPECT_THROW_WITH(tok.decode(std::vector<int>{104, 5000}), Error, "unknown token id 5000 at position 1");
  auto j = tiny_tokenizer_json();
  j["model"]["vocab"].erase(byte_to_unicode('z'));
  const auto partial = BpeTokenizer::from_json(j, "partial");
  EXPECT_THROW_WITH(partial.encode("zebra"), Error, "byte 0x7a");
}

// Hugging Face's own tokenizers library (Rust, through its Node.js binding) loads the file we
// write and encodes exactly as we do. deploy/test.sh installs the npm package into the build tree.
TEST(Bpe, HuggingFaceTokenizersEncodeIdentically) {
  if (!test::have_hf_tokenizers()) GTEST_SKIP() << "npm package 'tokenizers' not installed under " << UNIWM_NODE_MODULES;
  test::TempDir dir;
  const auto tok = BpeTokenizer::train(corpus(), 800, {"<s>", "<eot>"});
  tok.save(dir / "tokenizer.json");
  const std::vector<std::string> texts = {corpus(), "Hello world, the UniWM model!  It's 2026 ... <s>yes<eot>",
                                          "naïve café 日本語 \t\n end", "   leading and trailing   ", "a\n\n\nb",
                                          "Move by dx: <dx_pos_bin_29>, dy: <dy_neg_bin_03>", "don't won't I'll we've",
                                          "１２３ ٣٤٥ ½ Ⅻ", "\xc2\xa0nbsp\xe2\x80\x83" "emspace"};
  std::string error;
  const auto theirs = test::hf_encode(dir / "tokenizer.json", texts, dir, error);
  ASSERT_TRUE(theirs) << error;
  ASSERT_EQ(theirs->size(), texts.size());
  for (std::size_t i = 0; i < texts.size(); ++i) EXPECT_EQ((*theirs)[i], tok.encode(texts[i])) << "text " << i << ": " << texts[i];
}

}  // namespace
}  // namespace uniwm::worldmodel

namespace uniwm::worldmodel {
namespace {

// Chameleon's pre-tokenizer: a Sequence of regex Splits (sentinels, image names, tabs and
// runs of spaces, single digits, punctuation, the GPT-2 pattern) then ByteLevel, with its
// markers and UniWM's bin tokens as added special tokens. Hugging Face's tokenizers encodes
// our round-tripped file as we do, for ByteLevel with and without its own regex.
TEST(Bpe, ChameleonStylePreTokenizerMatchesHuggingFace) {
  if (!test::have_hf_tokenizers()) GTEST_SKIP() << "npm package 'tokenizers' not installed under " << UNIWM_NODE_MODULES;
  test::TempDir dir;
  const auto trained = BpeTokenizer::train(corpus(), 700, {"<s>"});
  json j = trained.to_json();
  int next_id = trained.vocab_size();  // added tokens follow the vocabulary, as HF numbers them
  for (const char* t : {"<racm3:break>", "<eoss>", "<reserved08706>", "<image>", "<dx_pos_bin_05>", "<dyaw_neg_bin_120>"})
    j["added_tokens"].push_back({{"id", next_id++}, {"content", t}, {"single_word", false}, {"lstrip", false},
                                 {"rstrip", false}, {"normalized", false}, {"special", true}});
  const std::vector<std::string> regexes = {
      "<sentinel:[0-9]+>", "(IMGIMG)((A|B|C|D|E|F|G|H|I){1,4})Z", "([\\t\\n]|    |  )", "\\p{N}", "[\\p{P}!-/:-@\\[-`{-~]",
      "'s|'t|'re|'ve|'m|'ll|'d| ?\\p{L}+| ?\\p{N}+| ?[^\\s\\p{L}\\p{N}]+|\\s+(?!\\S)"};
  const std::vector<std::string> texts = {
      "You are a navigation agent. Move by dx: <dx_pos_bin_05>, dy: 0.25, dyaw: <dyaw_neg_bin_120>",
      "Images: start <racm3:break>IMGIMGBCZ IMGIMGAZ<eoss> goal<image>current.<reserved08706>",
      "digits 2026-12-15 12345 and\ttabs\t\tand    four spaces  two", "<sentinel:12> sentinel, x:y;z!?", corpus().substr(0, 400),
      "naïve café 日本語 ½ end\n\nnext", "don't won't I'll we've they're"};
  for (const bool byte_level_regex : {false, true}) {
    SCOPED_TRACE(byte_level_regex ? "ByteLevel use_regex" : "ByteLevel without regex");
    json steps = json::array();
    for (std::size_t i = 0; i + (byte_level_regex ? 1 : 0) < regexes.size(); ++i)
      steps.push_back({{"type", "Split"}, {"pattern", {{"Regex", regexes[i]}}}, {"behavior", "Isolated"}, {"invert", false}});
    steps.push_back({{"type", "ByteLevel"}, {"add_prefix_space", false}, {"trim_offsets", true}, {"use_regex", byte_level_regex}});
    j["pre_tokenizer"] = {{"type", "Sequence"}, {"pretokenizers", steps}};
    const auto tok = BpeTokenizer::from_json(j, "chameleon-style");
    tok.save(dir / "tokenizer.json");  // what HF reads is what we wrote
    const auto reloaded = BpeTokenizer::load(dir / "tokenizer.json");
    std::string error;
    const auto theirs = test::hf_encode(dir / "tokenizer.json", texts, dir, error);
    ASSERT_TRUE(theirs) << error;
    ASSERT_EQ(theirs->size(), texts.size());
    for (std::size_t i = 0; i < texts.size(); ++i) {
      EXPECT_EQ((*theirs)[i], reloaded.encode(texts[i]))
          << "text " << i << ": " << texts[i] << "\nours   " << json(reloaded.encode(texts[i])).dump();
      EXPECT_EQ(tok.encode(texts[i]), reloaded.encode(texts[i]));
      EXPECT_EQ(reloaded.decode(reloaded.encode(texts[i])), texts[i]);
    }
  }
  // Splits the pipeline cannot honour are refused by field.
  j["pre_tokenizer"]["pretokenizers"][0]["invert"] = true;
  EXPECT_THROW_WITH(BpeTokenizer::from_json(j, "t.json"), Error, "invert = true");
  j["pre_tokenizer"]["pretokenizers"][0] = {{"type", "Split"}, {"pattern", {{"Regex", "(unclosed"}}}, {"behavior", "Isolated"}};
  EXPECT_THROW_WITH(BpeTokenizer::from_json(j, "t.json"), Error, "pre_tokenizer step 0: Split pattern: cannot compile");
  j["pre_tokenizer"]["pretokenizers"][0] = {{"type", "Digits"}};
  EXPECT_THROW_WITH(BpeTokenizer::from_json(j, "t.json"), Error, "step 0 is 'Digits'");
}

}  // namespace
}  // namespace uniwm::worldmodel
