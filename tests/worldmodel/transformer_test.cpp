#include "worldmodel/transformer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "../test_util.h"
#include "worldmodel/error.h"
#include "worldmodel/safetensors.h"

namespace uniwm::worldmodel {
namespace {

ModelConfig tiny(bool swin = false, int kv_heads = 2) {
  ModelConfig c;
  c.vocab_size = 97;
  c.hidden_size = 32;
  c.intermediate_size = 48;
  c.num_hidden_layers = 3;
  c.num_attention_heads = 4;
  c.num_key_value_heads = kv_heads;
  c.max_position_embeddings = 64;
  c.swin_norm = swin;
  return c;
}

const std::vector<int> kTokens = {0, 17, 5, 3, 96, 44, 2, 2, 1, 60, 61, 7};

RowMatrix full_logits(const Model& m, std::span<const int> tokens) {
  KvCache cache(m.config(), 64);
  return Transformer(m).forward(tokens, cache);
}

// One block forward serves inference and training: the training pass's logits (activations
// kept for backward) are bit for bit those of the inference pass over the KV cache, for
// pre-norm and swin-norm blocks, MHA and GQA.
TEST(Transformer, TheTrainingForwardGivesTheInferenceLogitsBitForBit) {
  for (bool swin : {false, true})
    for (int kv_heads : {4, 2}) {
      const Model m = Model::random(tiny(swin, kv_heads), 21, 0.3f, 0.3f);
      const Transformer tf(m);
      Transformer::TrainingActivations acts;
      const RowMatrix trained = tf.forward_sequence(kTokens, nullptr, &acts);
      const RowMatrix inferred = full_logits(m, kTokens);
      ASSERT_EQ(trained.rows(), inferred.rows());
      EXPECT_TRUE(trained.cwiseEqual(inferred).all()) << "swin " << swin << " kv_heads " << kv_heads << ": max |diff| "
                                                       << (trained - inferred).cwiseAbs().maxCoeff();
      EXPECT_TRUE(tf.forward_sequence(kTokens).cwiseEqual(inferred).all()) << "without kept activations";
      ASSERT_EQ(acts.layers.size(), 3u);
      EXPECT_EQ(acts.layers[0].probs.size(), 4u);
      // The cache holds what the training pass's attention saw.
      KvCache cache(m.config(), 64);
      tf.forward(kTokens, cache);
      EXPECT_TRUE(cache.keys(2).topRows(kTokens.size()).cwiseEqual(acts.layers[2].kn).all());
      EXPECT_TRUE(cache.values(2).topRows(kTokens.size()).cwiseEqual(acts.layers[2].qkv[kVProj]).all());
    }
}

// The PyTorch reference (tests/worldmodel/chameleon_reference.py) agrees with `uniwm forward`,
// full and incremental, for pre-norm and swin-norm blocks, MHA and GQA, F32 and BF16 storage,
// one file and shards (uniwm forward maps the weights in their stored dtype).
TEST(Transformer, MatchesTheIndependentPyTorchReference) {
  test::TempDir dir;
  std::string tokens;
  for (std::size_t i = 0; i < kTokens.size(); ++i) tokens += (i ? "," : "") + std::to_string(kTokens[i]);
  const std::string ref = std::string(UNIWM_PYTHON) + " " + UNIWM_SOURCE_DIR + "/tests/worldmodel/chameleon_reference.py ";
  struct Case { bool swin; int kv; DType dtype; std::size_t shard_bytes; };
  for (const Case& c : {Case{false, 4, DType::F32, 0}, Case{false, 2, DType::F32, 0}, Case{true, 2, DType::F32, 0},
                        Case{false, 1, DType::BF16, 0}, Case{false, 2, DType::BF16, 30000}}) {
    SCOPED_TRACE("swin " + std::to_string(c.swin) + " kv " + std::to_string(c.kv) + " " + std::string(dtype_name(c.dtype)));
    const auto model_dir = dir / "model";
    std::filesystem::remove_all(model_dir);
    Model::random(tiny(c.swin, c.kv), 5, 0.3f, 0.5f).save(model_dir, c.dtype, c.shard_bytes);
    for (const char* mode : {"", " --incremental"}) {
      const auto logits = (dir / "logits.f32").string();
      auto r = test::run_command(std::string(UNIWM_CLI) + " forward --model " + model_dir.string() + " --tokens " + tokens +
                                 " --out " + logits + mode + " 2>&1");
      ASSERT_EQ(r.exit_code, 0) << r.out;
      r = test::run_command(ref + model_dir.string() + " " + tokens + " " + logits + " 1e-4 2>&1");
      EXPECT_EQ(r.exit_code, 0) << mode << ": " << r.out;
      EXPECT_NE(r.out.find("max_abs_diff"), std::string::npos) << r.out;
    }
  }
}

TEST(Transformer, IncrementalDecodeMatchesFullPass) {
  const Model m = Model::random(tiny(), 3, 0.3f, 0.5f);
  const RowMatrix full = full_logits(m, kTokens);
  KvCache cache(m.config(), 64);
  const Transformer tf(m);
  // Prefill 5, then one by one.
  RowMatrix first = tf.forward(std::span(kTokens).first(5), cache);
  EXPECT_LT((first - full.topRows(5)).cwiseAbs().maxCoeff(), 1e-4);
  for (std::size_t t = 5; t < kTokens.size(); ++t) {
    const RowMatrix row = tf.forward(std::span(kTokens).subspan(t, 1), cache, nullptr, true);
    EXPECT_LT((row - full.row(t)).cwiseAbs().maxCoeff(), 1e-4) << t;
  }
  EXPECT_EQ(cache.length(), static_cast<int>(kTokens.size()));
}

TEST(Transformer, TruncateReusesAPrefix) {
  const Model m = Model::random(tiny(), 4, 0.3f, 0.5f);
  const Transformer tf(m);
  KvCache cache(m.config(), 64);
  tf.forward(std::vector<int>{1, 2, 3, 4, 5, 6}, cache);
  cache.truncate(3);
  const RowMatrix reused = tf.forward(std::vector<int>{9, 8}, cache);
  const RowMatrix fresh = full_logits(m, std::vector<int>{1, 2, 3, 9, 8});
  EXPECT_LT((reused - fresh.bottomRows(2)).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_THROW(cache.truncate(6), Error);
}

TEST(Transformer, SpanKvIsWhatAttentionUsed) {
  const Model m = Model::random(tiny(), 6, 0.3f, 0.5f);
  const Transformer tf(m);
  KvCache cache(m.config(), 64);
  tf.forward(kTokens, cache);
  const std::vector<int> layers{0, 2};
  const auto kv = tf.span_kv(cache, layers, 3, 7);
  ASSERT_EQ(kv.size(), 2u);
  EXPECT_EQ(kv[1].layer, 2);
  EXPECT_EQ(kv[0].k.rows(), 4);
  EXPECT_EQ(kv[0].k.cols(), m.config().kv_dim());
  EXPECT_EQ(kv[1].v.row(0), cache.values(2).row(3));
  // Causality: the K of positions 3..6 do not depend on later tokens.
  KvCache other(m.config(), 64);
  std::vector<int> changed = kTokens;
  changed.back() = 50;
  tf.forward(changed, other);
  EXPECT_EQ(tf.span_kv(other, layers, 3, 7)[0].k, kv[0].k);
  // Layer 0 keys are k_norm + RoPE of the projected embeddings: RoPE preserves each head's norm.
  EXPECT_THROW_WITH(tf.span_kv(cache, layers, 5, 20), Error, "outside the cached");
  EXPECT_THROW_WITH(tf.span_kv(cache, std::vector<int>{3}, 0, 1), Error, "layer 3");
}

TEST(Transformer, EmptyMemoryIsBitIdenticalToThePlainPass) {
  const Model m = Model::random(tiny(), 7, 0.3f, 0.5f);
  const RowMatrix plain = full_logits(m, kTokens);
  AttentionMemory memory;
  memory.layers.push_back({1, RowMatrix(0, m.config().kv_dim()), RowMatrix(0, m.config().kv_dim())});
  KvCache cache(m.config(), 64);
  const RowMatrix with = Transformer(m).forward(kTokens, cache, &memory);
  EXPECT_TRUE((with.array() == plain.array()).all());
}

// Random inputs of attend() at layer 1: a cache of first + T rows, T queries, M memory rows.
struct AttentionInputs {
  AttentionInputs(const ModelConfig& c, int first, int T, int M, unsigned seed) : rng(seed), cache(c, 16) {
    cache.keys(1).topRows(first + T) = random(first + T, c.kv_dim());
    cache.values(1).topRows(first + T) = random(first + T, c.kv_dim());
    q = random(T, c.hidden_size);
    memory.layers.push_back({1, random(M, c.kv_dim()), random(M, c.kv_dim())});
  }
  RowMatrix random(int rows, int cols) {
    RowMatrix x(rows, cols);
    for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = normal(rng);
    return x;
  }
  std::mt19937 rng;
  std::normal_distribution<float> normal{0.0f, 1.0f};
  KvCache cache;
  RowMatrix q;
  AttentionMemory memory;
};

// attend() against a direct double-precision computation of softmax(q [K_mem; K]^T / sqrt(d)) [V_mem; V].
TEST(Transformer, MemoryAttentionMatchesADirectComputation) {
  const ModelConfig c = tiny(false, 2);
  const Model m = Model::random(c, 8, 0.3f, 0.5f);
  const Transformer tf(m);
  const int first = 4, T = 3, M = 5, d = c.head_dim();
  AttentionInputs in(c, first, T, M, 1);
  KvCache& cache = in.cache;
  const RowMatrix& q = in.q;
  AttentionMemory& memory = in.memory;
  for (int restrict_span : {0, 1}) {
    memory.query_begin = restrict_span ? first + 1 : 0;
    memory.query_end = restrict_span ? first + 2 : 1 << 30;
    RowMatrix out;
    tf.attend(1, q, cache, first, &memory, out);
    for (int i = 0; i < T; ++i) {
      const bool sees = (first + i) >= memory.query_begin && (first + i) < memory.query_end;
      for (int h = 0; h < c.num_attention_heads; ++h) {
        const int g = h / (c.num_attention_heads / c.num_key_value_heads);
        std::vector<double> s;
        std::vector<const float*> vals;
        auto add = [&](const RowMatrix& K, const RowMatrix& V, int row) {
          double dot = 0;
          for (int e = 0; e < d; ++e) dot += double(q(i, h * d + e)) * K(row, g * d + e);
          s.push_back(dot / std::sqrt(double(d)));
          vals.push_back(&V(row, g * d));
        };
        if (sees)
          for (int j = 0; j < M; ++j) add(memory.layers[0].k, memory.layers[0].v, j);
        for (int j = 0; j <= first + i; ++j) add(cache.keys(1), cache.values(1), j);
        const double mx = *std::max_element(s.begin(), s.end());
        double z = 0;
        for (auto& x : s) z += (x = std::exp(x - mx));
        for (int e = 0; e < d; ++e) {
          double o = 0;
          for (std::size_t j = 0; j < s.size(); ++j) o += s[j] / z * vals[j][e];
          EXPECT_NEAR(out(i, h * d + e), o, 1e-5) << "query " << i << " head " << h << " restrict " << restrict_span;
        }
      }
    }
  }
  // Memory of the wrong width is an error naming the layer.
  memory.layers[0].k = in.random(M, c.kv_dim() + 1);
  RowMatrix out;
  EXPECT_THROW_WITH(tf.attend(1, q, cache, first, &memory, out), Error, "layer 1");
}

// The published code's use of the memory (memory_bank.py): the span's queries are replaced by
// softmax(q K_mem^T / sqrt(d)) V_mem (no mask), then attend causally to the sequence alone;
// checked against a direct double-precision computation.
TEST(Transformer, MemoryReplacingTheSpansQueriesMatchesADirectComputation) {
  const ModelConfig c = tiny(false, 2);
  const Model m = Model::random(c, 8, 0.3f, 0.5f);
  const Transformer tf(m);
  const int first = 4, T = 4, M = 6, d = c.head_dim(), group = c.num_attention_heads / c.num_key_value_heads;
  AttentionInputs in(c, first, T, M, 2);
  KvCache& cache = in.cache;
  const RowMatrix& q = in.q;
  AttentionMemory& memory = in.memory;
  memory.query_begin = first + 1;
  memory.query_end = first + 3;
  memory.replace_queries = true;
  RowMatrix out;
  tf.attend(1, q, cache, first, &memory, out);
  // softmax(a K^T / sqrt(d)) V over rows [0, rows) of K, V at kv head g.
  auto attend_rows = [&](const std::vector<double>& a, const RowMatrix& K, const RowMatrix& V, int rows, int g) {
    std::vector<double> s(rows), o(d, 0.0);
    for (int j = 0; j < rows; ++j) {
      double dot = 0;
      for (int e = 0; e < d; ++e) dot += a[e] * K(j, g * d + e);
      s[j] = dot / std::sqrt(double(d));
    }
    const double mx = *std::max_element(s.begin(), s.end());
    double z = 0;
    for (auto& x : s) z += (x = std::exp(x - mx));
    for (int j = 0; j < rows; ++j)
      for (int e = 0; e < d; ++e) o[e] += s[j] / z * V(j, g * d + e);
    return o;
  };
  for (int i = 0; i < T; ++i) {
    const bool in_span = first + i >= memory.query_begin && first + i < memory.query_end;
    for (int h = 0; h < c.num_attention_heads; ++h) {
      const int g = h / group;
      std::vector<double> query(d);
      for (int e = 0; e < d; ++e) query[e] = q(i, h * d + e);
      if (in_span) query = attend_rows(query, memory.layers[0].k, memory.layers[0].v, M, g);
      const auto o = attend_rows(query, cache.keys(1), cache.values(1), first + i + 1, g);
      for (int e = 0; e < d; ++e) EXPECT_NEAR(out(i, h * d + e), o[e], 1e-5) << "query " << i << " head " << h;
    }
  }
  // Outside the span the memory changes nothing: the plain attention, bit for bit.
  RowMatrix plain;
  tf.attend(1, q, cache, first, nullptr, plain);
  EXPECT_TRUE((out.row(0).array() == plain.row(0).array()).all());
  EXPECT_TRUE((out.row(3).array() == plain.row(3).array()).all());
  EXPECT_FALSE((out.row(1).array() == plain.row(1).array()).all());
}

TEST(Transformer, MemoryChangesOnlyWhatItShould) {
  const Model m = Model::random(tiny(), 9, 0.3f, 0.5f);
  const Transformer tf(m);
  KvCache src(m.config(), 64);
  tf.forward(std::vector<int>{30, 31, 32, 33}, src);
  AttentionMemory memory{tf.span_kv(src, std::vector<int>{0, 2}, 0, 4)};
  memory.query_begin = 5;  // only queries at positions >= 5 see it
  KvCache cache(m.config(), 64);
  const RowMatrix with = tf.forward(kTokens, cache, &memory);
  const RowMatrix plain = full_logits(m, kTokens);
  EXPECT_TRUE((with.topRows(5).array() == plain.topRows(5).array()).all());
  EXPECT_GT((with.bottomRows(7) - plain.bottomRows(7)).cwiseAbs().maxCoeff(), 1e-4);
}

TEST(Transformer, SameThreadCountSameBits) {
  const Model m = Model::random(tiny(), 10, 0.3f, 0.5f);
  for (int threads : {1, 2}) {
    set_num_threads(threads);
    const RowMatrix a = full_logits(m, kTokens);
    const RowMatrix b = full_logits(m, kTokens);
    EXPECT_TRUE((a.array() == b.array()).all()) << threads;
  }
  set_num_threads(1);
}

// Models trained here refuse positions past max_position_embeddings; a Chameleon folder's
// config (it has vq_config) computes past them as Hugging Face does, the same in both forwards.
TEST(Transformer, PositionsPastTheMaximumAreRefusedUnlessTheConfigIsAChameleonFolders) {
  std::vector<int> long_tokens(70);
  for (std::size_t i = 0; i < long_tokens.size(); ++i) long_tokens[i] = static_cast<int>((i * 37 + 5) % 97);
  const Model own = Model::random(tiny(), 5);
  KvCache cache(own.config(), 80);
  EXPECT_THROW_WITH(Transformer(own).forward(long_tokens, cache), Error, "70 positions exceeds max_position_embeddings 64");
  EXPECT_EQ(cache.length(), 0);
  EXPECT_THROW_WITH(Transformer(own).forward_sequence(long_tokens), Error, "training: a sequence of 70 positions");

  nlohmann::json j = tiny().to_json();
  EXPECT_FALSE(ModelConfig::from_json(j, "own").positions_past_maximum);
  j["vq_config"] = nlohmann::json::object();
  const ModelConfig chameleon = ModelConfig::from_json(j, "chameleon");
  ASSERT_TRUE(chameleon.positions_past_maximum);
  const Model folder = Model::random(chameleon, 5);
  const Transformer tf(folder);
  KvCache long_cache(folder.config(), 80);
  const RowMatrix inferred = tf.forward(long_tokens, long_cache);
  const RowMatrix trained = tf.forward_sequence(long_tokens);
  EXPECT_TRUE(inferred.cwiseEqual(trained).all());
  EXPECT_TRUE(inferred.allFinite());
  // Causal: the first 64 positions are those of the 64-token forward.
  KvCache short_cache(folder.config(), 64);
  const RowMatrix within = tf.forward(std::span<const int>(long_tokens).first(64), short_cache);
  EXPECT_TRUE(inferred.topRows(64).cwiseEqual(within).all());
}

// A BF16 folder computing its prompts in BF16 (oneDNN) stays near the F32 reference path over
// the same mapped weights: small logit differences, the same top token almost everywhere.
TEST(Transformer, Bf16MatmulsStayNearTheF32ReferenceOverTheSameWeights) {
  test::TempDir dir;
  ModelConfig c = tiny();
  c.hidden_size = 64;
  c.intermediate_size = 160;
  Model::random(c, 8, 0.3f, 0.2f).save(dir / "m", DType::BF16);
  Model m = Model::load(dir / "m", WeightStorage::Mapped);
  std::vector<int> tokens(60);
  for (std::size_t i = 0; i < tokens.size(); ++i) tokens[i] = static_cast<int>((i * 29 + 3) % 97);
  auto logits = [&](MatmulPrecision p) {
    m.set_matmul_precision(p);
    KvCache cache(m.config(), 64);
    return Transformer(m).forward(tokens, cache);
  };
  const RowMatrix f32 = logits(MatmulPrecision::F32), bf16 = logits(MatmulPrecision::BF16);
  ASSERT_EQ(f32.rows(), 60);
  const double spread = std::sqrt((f32.array() - f32.mean()).square().mean());
  const double worst = (f32 - bf16).cwiseAbs().maxCoeff();
  EXPECT_GT(worst, 0.0) << "the BF16 path was not taken";
  EXPECT_LT(worst, 0.05 * spread) << "max |logit difference| " << worst << " against a spread of " << spread;
  int agree = 0;
  for (Eigen::Index t = 0; t < f32.rows(); ++t) {
    Eigen::Index a, b;
    f32.row(t).maxCoeff(&a);
    bf16.row(t).maxCoeff(&b);
    agree += a == b;
  }
  EXPECT_GE(agree, 57) << "top-1 agreement " << agree << " of 60";
}

TEST(Transformer, BadInputNamesTheTensorOrPosition) {
  test::TempDir dir;
  const Model m = Model::random(tiny(), 11);
  const Transformer tf(m);
  KvCache cache(m.config(), 8);
  EXPECT_THROW_WITH(tf.forward(std::vector<int>{1, 97}, cache), Error, "token id 97 at position 1");
  EXPECT_THROW_WITH(tf.forward(std::vector<int>{1, -3}, cache), Error, "token id -3");
  EXPECT_THROW_WITH(tf.forward(std::vector<int>(9, 1), cache), Error, "exceeds the cache of 8");
  EXPECT_EQ(cache.length(), 0);

  m.save(dir / "good");
  const auto weights = dir / "good" / "model.safetensors";
  auto rewrite = [&](const std::string& folder, auto edit) {
    const SafetensorsFile src(weights);
    SafetensorsWriter w;
    for (const auto& t : src.tensors()) edit(w, t, src.read_f32(t.name));
    std::filesystem::create_directories(dir / folder);
    std::filesystem::copy_file(dir / "good" / "config.json", dir / folder / "config.json");
    w.write(dir / folder / "model.safetensors");
  };
  const std::string victim = "model.layers.1.self_attn.k_norm.bias";
  rewrite("missing", [&](SafetensorsWriter& w, const TensorInfo& t, const std::vector<float>& v) {
    if (t.name != victim) w.add_f32(t.name, t.shape, v);
  });
  for (const auto storage : {WeightStorage::Owned, WeightStorage::Mapped, WeightStorage::Resident})
    EXPECT_THROW_WITH(Model::load(dir / "missing", storage), Error, "'" + victim + "' is missing");
  rewrite("shape", [&](SafetensorsWriter& w, const TensorInfo& t, const std::vector<float>& v) {
    w.add_f32(t.name, t.name == victim ? std::vector<std::int64_t>{1, static_cast<std::int64_t>(v.size())} : t.shape, v);
  });
  for (const auto storage : {WeightStorage::Owned, WeightStorage::Mapped, WeightStorage::Resident})
    EXPECT_THROW_WITH(Model::load(dir / "shape", storage), Error, "'" + victim + "' has shape [1, 16], expected [2, 8]");
  rewrite("dtype", [&](SafetensorsWriter& w, const TensorInfo& t, const std::vector<float>& v) {
    if (t.name == victim) w.add_i32(t.name, t.shape, std::vector<std::int32_t>(v.size(), 0));
    else w.add_f32(t.name, t.shape, v);
  });
  for (const auto storage : {WeightStorage::Owned, WeightStorage::Mapped, WeightStorage::Resident})
    EXPECT_THROW_WITH(Model::load(dir / "dtype", storage), Error, "'" + victim + "' has dtype I32");
  rewrite("dtype_matrix", [&](SafetensorsWriter& w, const TensorInfo& t, const std::vector<float>& v) {
    if (t.name == "model.layers.0.self_attn.q_proj.weight") w.add_i32(t.name, t.shape, std::vector<std::int32_t>(v.size(), 0));
    else w.add_f32(t.name, t.shape, v);
  });
  for (const auto storage : {WeightStorage::Owned, WeightStorage::Mapped, WeightStorage::Resident})
    EXPECT_THROW_WITH(Model::load(dir / "dtype_matrix", storage), Error, "'model.layers.0.self_attn.q_proj.weight' has dtype I32");
  rewrite("nan", [&](SafetensorsWriter& w, const TensorInfo& t, std::vector<float> v) {
    if (t.name == "lm_head.weight") v[5] = v[v.size() - 1] = std::nanf("");  // the first is named
    w.add_f32(t.name, t.shape, v);
  });
  for (const auto storage : {WeightStorage::Owned, WeightStorage::Mapped, WeightStorage::Resident})
    EXPECT_THROW_WITH(Model::load(dir / "nan", storage), Error, "'lm_head.weight' holds a non-finite value at element 5");
  std::filesystem::create_directories(dir / "noweights");
  std::filesystem::copy_file(dir / "good" / "config.json", dir / "noweights" / "config.json");
  for (const auto storage : {WeightStorage::Owned, WeightStorage::Mapped, WeightStorage::Resident})
    EXPECT_THROW_WITH(Model::load(dir / "noweights", storage), Error, "no model.safetensors");
  EXPECT_NO_THROW(Model::load(dir / "good"));
  EXPECT_NO_THROW(Model::load(dir / "good", WeightStorage::Mapped));
}

// A BF16 sharded folder used where it lies gives the logits of the same weights widened at
// load, incremental as well, and refuses to be trained or saved.
TEST(Transformer, MappedBf16ShardsGiveTheOwnedLogits) {
  test::TempDir dir;
  Model::random(tiny(false, 2), 21, 0.3f, 0.5f).save(dir / "bf16", DType::BF16, 20000);
  ASSERT_TRUE(std::filesystem::exists(dir / "bf16" / "model.safetensors.index.json"));
  const Model owned = Model::load(dir / "bf16");
  const Model mapped = Model::load(dir / "bf16", WeightStorage::Mapped);
  EXPECT_EQ(mapped.storage(), WeightStorage::Mapped);
  EXPECT_EQ(mapped.matrix("lm_head.weight").dtype(), DType::BF16);
  EXPECT_EQ(mapped.matrix("model.norm.weight").dtype(), DType::F32);
  const RowMatrix a = full_logits(owned, kTokens), b = full_logits(mapped, kTokens);
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-5);
  const Transformer tf(mapped);
  KvCache cache(mapped.config(), 64);
  tf.forward(std::span(kTokens).first(4), cache);
  const RowMatrix next = tf.forward(std::span(kTokens).subspan(4, 1), cache, nullptr, true);
  EXPECT_LT((next - b.row(4)).cwiseAbs().maxCoeff(), 1e-5);
  EXPECT_THROW_WITH(mapped.weights(), Error, "mapped read-only");
  EXPECT_THROW_WITH(mapped.save(dir / "copy"), Error, "mapped read-only");
  // The same bytes copied into huge pages compute the same bits.
  const Model resident = Model::load(dir / "bf16", WeightStorage::Resident);
  EXPECT_EQ(resident.storage(), WeightStorage::Resident);
  EXPECT_EQ(resident.matrix("lm_head.weight").dtype(), DType::BF16);
  EXPECT_TRUE((full_logits(resident, kTokens).array() == b.array()).all());
  EXPECT_THROW_WITH(resident.weights(), Error, "mapped read-only");
}

// A sharded checkpoint (model.safetensors.index.json + shards), as Hugging Face stores 7B models.
TEST(Transformer, LoadsAShardedCheckpoint) {
  test::TempDir dir;
  const Model m = Model::random(tiny(), 12, 0.3f, 0.5f);
  m.save(dir / "single");
  const SafetensorsFile src(dir / "single" / "model.safetensors");
  std::filesystem::create_directories(dir / "sharded");
  std::filesystem::copy_file(dir / "single" / "config.json", dir / "sharded" / "config.json");
  SafetensorsWriter a, b;
  nlohmann::json index = {{"metadata", {{"total_size", 0}}}, {"weight_map", nlohmann::json::object()}};
  for (const auto& t : src.tensors()) {
    const bool first = t.name.find("layers.2") == std::string::npos && t.name != "lm_head.weight";
    (first ? a : b).add_f32(t.name, t.shape, src.read_f32(t.name));
    index["weight_map"][t.name] = first ? "model-00001-of-00002.safetensors" : "model-00002-of-00002.safetensors";
  }
  a.write(dir / "sharded" / "model-00001-of-00002.safetensors");
  b.write(dir / "sharded" / "model-00002-of-00002.safetensors");
  std::ofstream(dir / "sharded" / "model.safetensors.index.json") << index.dump();
  const Model loaded = Model::load(dir / "sharded");
  EXPECT_TRUE(std::equal(loaded.weights().values().begin(), loaded.weights().values().end(), m.weights().values().begin()));
  index["weight_map"].erase("model.norm.weight");
  std::ofstream(dir / "sharded" / "model.safetensors.index.json") << index.dump();
  EXPECT_THROW_WITH(Model::load(dir / "sharded"), Error, "'model.norm.weight' is missing from the index");
}

TEST(ModelConfig, JsonRoundTripAndValidation) {
  test::TempDir dir;
  const ModelConfig c = tiny(true, 2);
  c.save(dir / "config.json");
  const ModelConfig back = ModelConfig::load(dir / "config.json");
  EXPECT_EQ(back.to_json(), c.to_json());
  auto j = c.to_json();
  j["hidden_size"] = 30;
  EXPECT_THROW_WITH(ModelConfig::from_json(j, "config.json"), Error, "not divisible");
  j = c.to_json();
  j.erase("num_hidden_layers");
  EXPECT_THROW_WITH(ModelConfig::from_json(j, "config.json"), Error, "'num_hidden_layers' is missing");
  j = c.to_json();
  j["num_key_value_heads"] = 3;
  EXPECT_THROW_WITH(ModelConfig::from_json(j, "config.json"), Error, "num_key_value_heads");
  j = c.to_json();
  j["swin_norm"] = "yes";
  EXPECT_THROW_WITH(ModelConfig::from_json(j, "config.json"), Error, "'swin_norm'");
}

// The published-code compatibility setting against memory_bank.py's arithmetic written out
// literally in PyTorch (tests/worldmodel/memory_bank_reference.py): the initialisation pass's
// un-normed span K/V, then the prompt with the span's queries replaced and three decoded
// tokens, whose attention covers both copies of every key.
TEST(Transformer, PublishedQuirksMatchMemoryBankPyWrittenOutLiterally) {
  test::TempDir dir;
  const Model m = Model::random(tiny(false, 2), 9, 0.3f, 0.5f);
  m.save(dir / "model", DType::F32, 0);
  const Transformer tf(m);
  const ModelConfig& c = m.config();
  const std::vector<int> layers = {1}, decode = {5, 61, 2};
  const int begin = 3, end = 8, P = static_cast<int>(kTokens.size());
  AttentionMemory marks;
  marks.published_quirks = marks.replace_queries = true;
  for (int l : layers) marks.layers.push_back({l, RowMatrix(0, c.kv_dim()), RowMatrix(0, c.kv_dim())});
  KvCache init(c, P);
  tf.forward(kTokens, init, &marks, true);
  const auto stored = tf.span_kv(init, layers, begin, end, true);
  AttentionMemory memory = marks;
  memory.layers = stored;
  memory.query_begin = begin;
  memory.query_end = end;
  KvCache cache(c, P + 5);
  std::vector<float> out;
  auto put = [&](const RowMatrix& x) { out.insert(out.end(), x.data(), x.data() + x.size()); };
  for (const auto& l : stored) put(l.k), put(l.v);
  const RowMatrix prompt_logits = tf.forward(kTokens, cache, &memory, true);
  put(prompt_logits);
  for (int t : decode) put(tf.forward(std::vector<int>{t}, cache, &memory, true));
  std::ofstream(dir / "ours.f32", std::ios::binary).write(reinterpret_cast<const char*>(out.data()), sizeof(float) * out.size());
  std::ofstream(dir / "case.json") << nlohmann::json{{"prompt", kTokens}, {"span", {begin, end}}, {"layers", layers}, {"decode", decode}}.dump();
  const auto r = test::run_command(std::string(UNIWM_PYTHON) + " " + UNIWM_SOURCE_DIR + "/tests/worldmodel/memory_bank_reference.py " +
                                   (dir / "model").string() + " " + (dir / "case.json").string() + " " + (dir / "ours.f32").string() +
                                   " 1e-4 2>&1");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("max_abs_diff"), std::string::npos) << r.out;
  // Not the setting's absence: the same memory without the quirks gives other logits.
  memory.published_quirks = false;
  KvCache plain(c, P);
  EXPECT_GT((tf.forward(kTokens, plain, &memory, true) - prompt_logits).cwiseAbs().maxCoeff(), 1e-3);
  // Several tokens after the prompt is not what the published code runs: an error saying so.
  memory.published_quirks = true;
  EXPECT_THROW_WITH(tf.forward(std::vector<int>{4, 5}, cache, &memory), Error, "memory_bank.py only prefills from position 0");
}

}  // namespace
}  // namespace uniwm::worldmodel
