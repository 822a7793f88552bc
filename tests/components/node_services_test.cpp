// The backbone and memory nodes' request handlers without DDS: K/V named by reference (fusion
// plans, appends of the last fuse's entry, memories composed of the backbone's own extracts)
// gives the same bits as the tensors in full, and what a handler no longer holds is a
// MissingReference error, never a wrong answer.
#include <gtest/gtest.h>

#include <cstring>
#include <nlohmann/json.hpp>

#include "../test_util.h"
#include "components/backbone/backbone_service.h"
#include "components/common/conversions.h"
#include "components/memory/memory_service.h"

namespace uniwm::test {
namespace {

using components::MissingReference;
using worldmodel::LayerKv;
using worldmodel::RowMatrix;

const std::string kModel = std::string(UNIWM_SOURCE_DIR) + "/models/default";

memory::IntraStepMemory entry(int step, int width) {
  memory::IntraStepMemory e;
  e.step = step;
  for (int layer : {0, 3}) {
    RowMatrix k(4, width), v(4, width);
    for (Eigen::Index i = 0; i < k.size(); ++i) {
      k.data()[i] = std::sin(0.37f * static_cast<float>(i + 11 * step + layer));
      v.data()[i] = std::cos(0.23f * static_cast<float>(i + 5 * step - layer));
    }
    e.layers.push_back({layer, std::move(k), std::move(v)});
  }
  return e;
}

std::vector<LayerKv> decode(const std::vector<uniwm::msg::KvBlock>& blocks, std::uint64_t id, std::uint32_t count) {
  components::KvAssembler a;
  for (const auto& b : blocks) a.add(b);
  return a.take(id, count, std::chrono::milliseconds(100));
}

// The reply's status comes from the error's type, not from its text.
TEST(MemoryService, AnUnknownEpisodeIsATypedError) {
  TempDir dir;
  components::MemoryService service(dir.path() / "m.log", memory::MemoryConfig::published_code(), 2);
  uniwm::msg::MemoryRequest rq;
  rq.request_id(1);
  rq.op(uniwm::msg::MEMORY_APPEND);
  rq.episode(4242);
  EXPECT_THROW(service.handle(rq, {}), components::UnknownEpisode);
  rq.op(uniwm::msg::MEMORY_STATS);
  EXPECT_EQ(service.handle(rq, {}).reply.entries(), 0u);
  EXPECT_EQ(components::from_msg(service.handle(rq, {}).reply.fusion()), memory::MemoryConfig::published_code()) << "settings in every reply";
}

TEST(MemoryService, PlanAndAppendByReferenceGiveTheSameBankAndFusionAsTensors) {
  TempDir dir;
  const auto config = memory::MemoryConfig::published_code();
  components::MemoryService by_ref(dir.path() / "a.log", config, 2), in_full(dir.path() / "b.log", config, 2);
  std::uint64_t id = 1;
  auto request = [&](std::uint8_t op, int step, bool want_kv, bool by_reference) {
    uniwm::msg::MemoryRequest rq;
    rq.request_id(id++);
    rq.op(op);
    rq.episode(9);
    rq.step(step);
    rq.want_kv(want_kv);
    rq.by_reference(by_reference);
    return rq;
  };
  by_ref.handle(request(uniwm::msg::MEMORY_RESET, 0, false, false), {});
  in_full.handle(request(uniwm::msg::MEMORY_RESET, 0, false, false), {});
  memory::CrossStepBank copy;  // what a client keeps
  for (int t = 0; t < 6; ++t) {
    const auto cur = entry(t, 8);
    const auto plan = by_ref.handle(request(uniwm::msg::MEMORY_FUSE, t, false, false), std::vector<LayerKv>(cur.layers));
    EXPECT_TRUE(plan.blocks.empty());
    const auto full = in_full.handle(request(uniwm::msg::MEMORY_FUSE, t, true, false), std::vector<LayerKv>(cur.layers));
    memory::FusionPlan p;
    p.current_factor = plan.reply.current_factor();
    p.per_layer.resize(plan.reply.fused_layers());
    for (const auto& pick : plan.reply.picks()) p.per_layer.at(pick.layer_index()).push_back({pick.step(), pick.factor()});
    const auto applied = memory::apply_fusion(cur, copy, p);
    EXPECT_TRUE(components::same_kv(applied.layers, decode(full.blocks, full.reply.request_id() ? full.reply.request_id() : id - 1, 2)))
        << "step " << t;
    by_ref.handle(request(uniwm::msg::MEMORY_APPEND, t, false, true), {});
    in_full.handle(request(uniwm::msg::MEMORY_APPEND, t, false, false), std::vector<LayerKv>(cur.layers));
    copy.append(cur);
  }
  ASSERT_EQ(by_ref.log().bank(9).size(), 6u);
  for (std::size_t i = 0; i < 6; ++i)
    EXPECT_TRUE(components::same_kv(by_ref.log().bank(9).entries()[i].layers, in_full.log().bank(9).entries()[i].layers)) << i;
  // An append by reference needs this step's fuse; nothing is stored otherwise.
  test::expect_error_containing([&] { by_ref.handle(request(uniwm::msg::MEMORY_APPEND, 6, false, true), {}); },
                                {"no current entry of step 6"});
  EXPECT_THROW(by_ref.handle(request(uniwm::msg::MEMORY_APPEND, 6, false, true), {}), MissingReference);
  EXPECT_EQ(by_ref.log().bank(9).size(), 6u);
}

TEST(BackboneService, MemoryComposedOfItsOwnExtractsActsLikeTheTensorsAndEvictionIsAMissingReference) {
  const auto bundle = planner::ModelBundle::load(kModel);
  const auto& cfg = bundle.model->config();
  components::BackboneService service(bundle);
  const std::vector<int> prompt = {bundle.vocab.bos(), 10, 11, 12, 13, 14};
  auto extract = [&](std::uint64_t id, int first) {
    uniwm::msg::BackboneRequest rq;
    rq.request_id(id);
    rq.op(uniwm::msg::BACKBONE_EXTRACT);
    std::vector<int32_t> p(prompt.begin(), prompt.end());
    p[1] = first;
    rq.prompt(p);
    rq.span_offset(1);
    rq.span_size(3);
    rq.layers({0, cfg.num_hidden_layers - 1});
    return decode(service.handle(rq, {}).blocks, id, 2);
  };
  auto a = extract(101, 20), b = extract(102, 30);
  memory::CrossStepBank bank;
  memory::IntraStepMemory past{0, a}, cur{1, b};
  bank.append(past);
  const auto plan = memory::plan_fusion(cur, bank, memory::MemoryConfig::published_code());
  const auto fused = memory::apply_fusion(cur, bank, plan);
  // The planner's provenance registry knows both extracts, so it can name the fused memory.
  components::KvProvenance provenance;
  provenance.extracted(101, a);
  provenance.extracted(102, b);
  EXPECT_EQ(provenance.extract_of(b), std::optional<std::uint64_t>(102));
  components::MemoryComposition composition;
  for (const auto& picks : plan.per_layer) {
    composition.push_back({{102, plan.current_factor}});
    for (const auto& p : picks) composition.back().push_back({p.step == 0 ? 101u : 0u, p.factor});
  }
  provenance.composed(fused, composition);
  ASSERT_NE(provenance.composition_of(fused), nullptr);
  EXPECT_EQ(provenance.composition_of(worldmodel::AttentionMemory{}), nullptr);

  auto generate = [&](std::uint64_t id, const worldmodel::AttentionMemory* m, bool as_parts) {
    uniwm::msg::BackboneRequest rq;
    rq.request_id(id);
    rq.op(uniwm::msg::BACKBONE_GENERATE_ACTION);
    rq.prompt(std::vector<int32_t>(prompt.begin(), prompt.end()));
    rq.decoding(components::to_msg(worldmodel::DecodingSettings{}));
    std::vector<LayerKv> kv;
    if (m && as_parts) {
      components::put_memory_parts(rq, *m, *provenance.composition_of(*m));
    } else if (m) {
      kv = m->layers;
      rq.kv_blocks(static_cast<uint32_t>(kv.size()));
    }
    return service.handle(rq, std::move(kv)).reply.tokens();
  };
  EXPECT_EQ(generate(201, &fused, true), generate(202, &fused, false));
  // A repeated memory by the id of the request that brought it.
  uniwm::msg::BackboneRequest again;
  again.request_id(203);
  again.op(uniwm::msg::BACKBONE_GENERATE_ACTION);
  again.prompt(std::vector<int32_t>(prompt.begin(), prompt.end()));
  again.decoding(components::to_msg(worldmodel::DecodingSettings{}));
  again.memory_ref(202);
  EXPECT_EQ(service.handle(again, {}).reply.tokens(), generate(204, &fused, false));

  // A budget of one extract: the older one is gone, and naming it is a MissingReference.
  const std::size_t one = 2 * sizeof(float) * static_cast<std::size_t>(a[0].k.size() + a[1].k.size());
  components::BackboneService small(bundle, one);
  uniwm::msg::BackboneRequest x;
  x.request_id(301);
  x.op(uniwm::msg::BACKBONE_EXTRACT);
  x.prompt(std::vector<int32_t>(prompt.begin(), prompt.end()));
  x.span_offset(1);
  x.span_size(3);
  x.layers({0, cfg.num_hidden_layers - 1});
  small.handle(x, {});
  x.request_id(302);
  small.handle(x, {});
  // A span whose offset + size overflows an int (the fuzzer's) is outside the prompt, not inside.
  auto overflowing = x;
  overflowing.request_id(399);
  overflowing.span_offset(1543502437);
  overflowing.span_size(1632434269);
  test::expect_error_containing([&] { small.handle(overflowing, {}); }, {"span [1543502437", "not inside the prompt"});
  uniwm::msg::BackboneRequest gone;
  gone.request_id(303);
  gone.op(uniwm::msg::BACKBONE_GENERATE_ACTION);
  gone.prompt(std::vector<int32_t>(prompt.begin(), prompt.end()));
  gone.decoding(components::to_msg(worldmodel::DecodingSettings{}));
  gone.memory_layers(1);
  uniwm::msg::MemoryPart part;
  part.layer(0);
  part.origin(301);
  gone.memory_parts().push_back(part);
  EXPECT_THROW(small.handle(gone, {}), MissingReference);
  gone.memory_parts()[0].origin(302);
  EXPECT_FALSE(small.handle(gone, {}).reply.tokens().empty());
  // More memory layers than the model has is refused before anything is sized for them (the
  // fuzzer's request asked for 2^32 - 1 and made the backbone allocate 86 GB).
  gone.memory_layers(0xFFFFFFFFu);
  test::expect_error_containing([&] { small.handle(gone, {}); }, {"memory_layers", "4294967295", "layers"});
}

}  // namespace
}  // namespace uniwm::test

#include "components/tokenizer/tokenizer_service.h"
#include "worldmodel/anole_layout.h"
#include "worldmodel/chameleon_vqgan.h"

namespace uniwm::test {
namespace {

// The tokenizer node's handler on a Hugging Face Anole folder serves the VQGAN and the
// folder's tokenizer.json, giving what the library gives.
TEST(TokenizerService, ServesAnAnoleFoldersVqganAndText) {
  TempDir dir;
  const nlohmann::json config = {{"vocab_size", 1200}, {"hidden_size", 32}, {"intermediate_size", 48}, {"num_hidden_layers", 1},
                                 {"num_attention_heads", 4}, {"max_position_embeddings", 64},
                                 {"vq_config", {{"embed_dim", 8}, {"num_embeddings", 96}, {"latent_channels", 32}, {"base_channels", 32},
                                                {"channel_multiplier", {1, 2}}, {"num_res_blocks", 1}, {"resolution", 32}}}};
  worldmodel::AnoleLayoutOptions options;
  options.image_size = 32;
  worldmodel::write_anole_folder(dir / "anole", config, options);
  components::TokenizerService service(dir / "anole", 32);
  const cv::Mat image(40, 60, CV_8UC3, cv::Scalar(20, 140, 230));
  uniwm::msg::TokenizerRequest rq;
  rq.op(uniwm::msg::TOKENIZER_ENCODE_IMAGE);
  rq.image(components::to_image_msg(image));
  const auto encoded = service.handle(rq).reply.ids();
  const auto expected = worldmodel::ChameleonVqgan::load(dir / "anole", 32)->encode(image);
  EXPECT_EQ(std::vector<int>(encoded.begin(), encoded.end()), expected);
  rq.op(uniwm::msg::TOKENIZER_DECODE_IMAGE);
  rq.ids(encoded);
  const cv::Mat decoded = components::from_image_msg(service.handle(rq).reply.image());
  EXPECT_EQ(decoded.size(), cv::Size(32, 32));
  // A view re-read: the codes of its decoding.
  rq.op(uniwm::msg::TOKENIZER_REENCODE_IMAGE);
  const auto reread = service.handle(rq).reply.ids();
  EXPECT_EQ(std::vector<int>(reread.begin(), reread.end()), worldmodel::ChameleonVqgan::load(dir / "anole", 32)->encode(decoded));
  rq.op(uniwm::msg::TOKENIZER_ENCODE_TEXT);
  rq.text("<racm3:break>Move by dx");
  EXPECT_EQ(service.handle(rq).reply.ids().front(), 101);
  rq.op(uniwm::msg::TOKENIZER_DECODE_IMAGE);
  rq.ids(std::vector<int32_t>(63, 0));
  EXPECT_THROW_WITH(service.handle(rq), Error, "field 'ids' has 63 codes, an image has 256");
  rq.op(uniwm::msg::TOKENIZER_REENCODE_IMAGE);
  EXPECT_THROW_WITH(service.handle(rq), Error, "field 'ids' has 63 codes, an image has 256");
  rq.ids(std::vector<int32_t>(256, 96));
  EXPECT_THROW_WITH(service.handle(rq), Error, "code 96 outside the codebook of 96");
}

// Decoding settings cross the wire whole: every bin choice comes back as it went, and an
// unknown one is refused naming the field.
TEST(Conversions, DecodingSettingsRoundTripEveryBinChoice) {
  for (const auto bins : {worldmodel::BinChoice::Mode, worldmodel::BinChoice::Median, worldmodel::BinChoice::Mean}) {
    worldmodel::DecodingSettings d;
    d.bins = bins;
    d.stop_threshold = 0.4;
    EXPECT_EQ(components::from_msg(components::to_msg(d)), d) << worldmodel::to_string(bins);
  }
  worldmodel::DecodingSettings nearest;
  nearest.codes = worldmodel::CodeChoice::NearestMean;
  EXPECT_EQ(components::from_msg(components::to_msg(nearest)), nearest);
  auto m = components::to_msg(worldmodel::DecodingSettings{});
  m.bin_choice(3);
  EXPECT_THROW_WITH(components::from_msg(m), Error, "decoding.bin_choice");
  m = components::to_msg(worldmodel::DecodingSettings{});
  m.image_code_choice(2);
  EXPECT_THROW_WITH(components::from_msg(m), Error, "decoding.image_code_choice");
}

}  // namespace
}  // namespace uniwm::test
