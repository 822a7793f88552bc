#include "planner/rollout.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <chrono>

#include "planner/action_prompt.h"
#include "worldmodel/error.h"
#include "worldmodel/official_prompt.h"
#include "worldmodel/prefix_cache.h"

namespace uniwm::planner {

using namespace worldmodel;

MemoryMode parse_memory_mode(const std::string& name) {
  if (name == "none") return MemoryMode::None;
  if (name == "intra") return MemoryMode::Intra;
  if (name == "intra+cross") return MemoryMode::IntraCross;
  throw UsageError("unknown memory mode '" + name + "' (none, intra, intra+cross)");
}

std::string memory_mode_name(MemoryMode m) {
  switch (m) {
    case MemoryMode::None: return "none";
    case MemoryMode::Intra: return "intra";
    case MemoryMode::IntraCross: return "intra+cross";
  }
  return "?";
}

Prompt image_prompt(const RolloutContext& ctx, StepStrategy strategy, const PromptInputs& in, std::span<const ActionBin> bins) {
  if (strategy == StepStrategy::Interleave)
    return visualization_prompt(ctx.vocab, ctx.text, ctx.prompt_template, world_model_inputs(in, ctx.world_anchor), bins);
  Prompt p = action_prompt(ctx.vocab, ctx.text, ctx.prompt_template, in);
  for (const ActionBin& b : bins) p.tokens.push_back(ctx.vocab.action_token(b));
  return p;
}

namespace {

// The text of generated ids as the official code reads it (batch_decode keeping special
// tokens, then strip), without the turn's closing <reserved08706> or </s>. An id the text
// tokenizer does not know decodes to nothing, as in Hugging Face.
std::string official_text(const RolloutContext& ctx, std::span<const int> ids) {
  std::string text;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    const int id = ids[i];
    if (i + 1 == ids.size() && (id == ctx.vocab.end_of_turn() || id == ctx.vocab.eos())) break;
    try {
      text += ctx.text.decode(std::span<const int>(&id, 1));
    } catch (const Error&) {
    }
  }
  const auto first = text.find_first_not_of(" \t\n\r"), last = text.find_last_not_of(" \t\n\r");
  return first == std::string::npos ? "" : text.substr(first, last - first + 1);
}

}  // namespace

std::optional<std::vector<ActionBin>> read_action(const RolloutContext& ctx, std::span<const int> act) {
  if (act.empty()) throw Error("rollout: the backbone returned no action tokens");
  if (ctx.prompt_template != PromptTemplate::Official) {
    if (ctx.vocab.has_stop() && act[0] == ctx.vocab.stop()) return std::nullopt;
    std::vector<ActionBin> bins;
    for (int id : act) bins.push_back(ctx.vocab.action_bin(id));
    return bins;
  }
  std::string text = official_text(ctx, act);
  std::string lower = text;
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (lower == "stop") return std::nullopt;
  const auto values = official::parse_action_text(text);
  if (!values || (*values == std::array<double, 3>{0.0, 0.0, 0.0})) return std::nullopt;  // navigation.py stops on a zero move
  return ctx.vocab.actions().encode(*values);
}

std::optional<std::vector<int>> read_view(const Vocabulary& vocab, std::span<const int> output, int image_tokens) {
  const auto boi = std::find(output.begin(), output.end(), vocab.begin_image());
  if (boi == output.end()) return std::nullopt;
  const auto first = boi + 1;
  if (output.end() - first < image_tokens + 1 || first[image_tokens] != vocab.end_image())
    throw Error("rollout: the image substep's output holds no image of " + std::to_string(image_tokens) + " codes closed by " +
                vocab.describe(vocab.end_image()));
  std::vector<int> codes;
  for (auto it = first; it != first + image_tokens; ++it) codes.push_back(vocab.image_code(*it));
  return codes;
}

namespace {
// The episode's prefix handle, given to the backbone for the rollout and released however it ends.
class PrefixScope {
 public:
  PrefixScope(Backbone& backbone, std::uint64_t handle) : backbone_(backbone), handle_(handle) { backbone_.use_prefix_handle(handle_); }
  ~PrefixScope() {
    try {
      backbone_.release_prefix_handle(handle_);
      backbone_.use_prefix_handle(worldmodel::kNoPrefixHandle);
    } catch (...) {  // a backbone that went away keeps nothing to release
    }
  }
  PrefixScope(const PrefixScope&) = delete;
  PrefixScope& operator=(const PrefixScope&) = delete;

 private:
  Backbone& backbone_;
  std::uint64_t handle_;
};
}  // namespace

std::vector<int> reread_view(const RolloutContext& ctx, std::vector<int> codes, int times) {
  if (ctx.prompt_template != PromptTemplate::Official) return codes;
  if (!ctx.images) throw Error("rollout: the official template re-reads every view through the image tokenizer, and none was given");
  for (int i = 0; i < times; ++i) codes = ctx.images->reencode(codes);
  return codes;
}

RolloutResult rollout(const RolloutContext& ctx, Backbone& backbone, MemoryStore& store, const RolloutInputs& in,
                      const RolloutConfig& config) {
  const PrefixScope prefixes(backbone, config.reuse_prefixes ? in.episode + 1 : worldmodel::kNoPrefixHandle);
  // The official code re-reads each view before it becomes the current one: the start once, an
  // imagined view twice (sanitised once as generated, once when the prompt encodes it again).
  const bool official = ctx.prompt_template == PromptTemplate::Official;
  auto reread = [&](std::vector<int> view, int times) { return reread_view(ctx, std::move(view), times); };
  RolloutResult r;
  r.poses.push_back(in.start_pose);
  const std::vector<int> start_view = reread(in.start, 1);
  std::vector<int> current = start_view;
  store.reset(in.episode);
  for (int t = 0; t < config.max_steps; ++t) {
    const auto t0 = std::chrono::steady_clock::now();
    PromptInputs pin;
    pin.start = in.start;
    pin.goal = in.goal;
    pin.current = config.imagine ? std::span<const int>(current) : std::span<const int>(start_view);
    pin.start_pose = {in.start_pose.x, in.start_pose.y, in.start_pose.yaw};
    pin.current_pose = PosePrompt{r.poses.back().x, r.poses.back().y, r.poses.back().yaw};  // dead-reckoned from the actions taken
    pin.dataset = in.dataset;
    const Prompt ap = action_prompt(ctx.vocab, ctx.text, ctx.prompt_template, pin);

    // Intra-step memory of the current observation, fused with the cross-step bank.
    AttentionMemory fused;
    memory::IntraStepMemory intra;
    const std::vector<int>& layers = config.memory_config.layers;
    const bool use_memory = config.memory != MemoryMode::None && !layers.empty();
    if (use_memory) {
      intra.step = t;
      intra.layers = backbone.extract(ap.tokens, ap.current_span, layers, config.memory_config.published_quirks);
      if (config.memory == MemoryMode::IntraCross) {
        fused = store.fuse(in.episode, intra);
      } else {
        fused.layers = intra.layers;
      }
      if (config.memory_config.current_span_only || config.memory_config.replace_queries) {
        fused.query_begin = ap.current_span.offset;
        fused.query_end = ap.current_span.offset + ap.current_span.size;
      }
      fused.replace_queries = config.memory_config.replace_queries;
      fused.published_quirks = config.memory_config.published_quirks;
    }
    const AttentionMemory* mem = use_memory ? &fused : nullptr;
    const std::vector<int> act = backbone.generate(ap.tokens, Role::Action, config.decoding, mem);
    RolloutStep step;
    auto record = [&] {
      step.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (config.on_step) config.on_step(t, step);
      r.steps.push_back(std::move(step));
    };
    const auto move = read_action(ctx, act);
    if (!move) {
      step.stop = true;
      step.pose = r.poses.back();
      record();
      r.stopped = true;
      break;
    }
    const std::vector<ActionBin>& bins = *move;
    const auto values = ctx.vocab.actions().decode(bins);
    step.action = {values.at(0), values.size() > 1 ? values[1] : 0.0, values.size() > 2 ? values[2] : 0.0};
    // The official code adds the move to the pose as it is (x += dx, y += dy, yaw += dyaw).
    step.pose = ctx.prompt_template == PromptTemplate::Official
                    ? dataset::Pose2{r.poses.back().x + step.action.x(), r.poses.back().y + step.action.y(), r.poses.back().yaw + step.action.z()}
                    : dataset::apply_action(r.poses.back(), step.action);
    r.poses.push_back(step.pose);
    // Imagine the next observation with the same fused memory (the official code imagines no
    // view after its last step's action).
    const bool last = t + 1 == config.max_steps;
    if (config.imagine && !(official && last)) {
      pin.current = current;
      const Prompt ip = image_prompt(ctx, config.step_strategy, pin, bins);
      // The memory's query span is the current observation in this prompt (it moves with the text).
      AttentionMemory image_memory;
      const AttentionMemory* image_mem = mem;
      if (mem && mem->query_begin == ap.current_span.offset && mem->query_end == ap.current_span.offset + ap.current_span.size) {
        image_memory = fused;
        image_memory.query_begin = ip.current_span.offset;
        image_memory.query_end = ip.current_span.offset + ip.current_span.size;
        image_mem = &image_memory;
      }
      const std::vector<int> img =
          backbone.generate(ip.tokens, Role::Image, config.image_decoding.value_or(config.decoding), image_mem);
      if (auto view = read_view(ctx.vocab, img, static_cast<int>(in.start.size()))) step.imagined = std::move(*view);
      else step.view_failed = true;
    }
    // Open loop, a step that imagined nothing leaves nothing to go on from: the official code
    // ends the trajectory there, before it stores the step's memory.
    if (step.view_failed && !in.execute) {
      record();
      r.view_failed = true;
      break;
    }
    if (use_memory && config.memory == MemoryMode::IntraCross) store.append(in.episode, intra);
    if (in.execute) current = reread(in.execute(step.action), 1);
    else if (config.imagine && !step.imagined.empty()) current = reread(step.imagined, 2);
    record();
  }
  return r;
}

}  // namespace uniwm::planner
