#include "cli/eval_options.h"

namespace uniwm::cli {

void add_decoding_options(CLI::App& cmd, worldmodel::DecodingOverrides& o) {
  cmd.add_option("--stop-threshold", o.stop_threshold,
                 "decide Stop when its probability against moving exceeds this (default: the model's decoding.stop_threshold)")
      ->check(CLI::Range(0.0, 1.0));
  cmd.add_option_function<std::string>(
      "--bin-choice", [&o](const std::string& name) { o.bins = worldmodel::bin_choice_from(name, "--bin-choice"); },
      "how a bin is picked inside an action dimension: mode, median or mean (default: the model's decoding.bin_choice)");
  cmd.add_option("--temperature", o.temperature, "sampling temperature (default 0: greedy)")->check(CLI::Range(0.0, 100.0));
  cmd.add_option("--top-k", o.top_k, "sample among the k most likely ids (default 0: off)")->check(CLI::NonNegativeNumber);
  cmd.add_option("--top-p", o.top_p, "sample within this probability mass (default 1: off)")->check(CLI::Range(0.0, 1.0));
  cmd.add_option("--sampling-seed", o.seed, "seed of every sampled generation (default 0)");
}

void add_image_decoding_options(CLI::App& cmd, worldmodel::DecodingOverrides& o) {
  cmd.add_option("--image-temperature", o.temperature, "the image substep's sampling temperature (the official code: 0.7; default: as the actions)")
      ->check(CLI::Range(0.0, 100.0));
  cmd.add_option("--image-top-k", o.top_k, "the image substep's top-k (default: as the actions)")->check(CLI::NonNegativeNumber);
  cmd.add_option("--image-top-p", o.top_p, "the image substep's top-p (the official code: 0.9; default: as the actions)")
      ->check(CLI::Range(0.0, 1.0));
  cmd.add_option_function<std::string>(
      "--image-code-choice", [&o](const std::string& name) { o.codes = worldmodel::code_choice_from(name, "--image-code-choice"); },
      "how greedy decoding picks an imagined view's code: mode, or nearest_mean (the code nearest the expected codebook vector) "
      "(default: the model's decoding.image_code_choice)");
}

void add_memory_options(CLI::App& cmd, memory::MemoryOverrides& o) {
  cmd.add_option("--memory-layers", o.layers, "layers whose K/V the memory keeps (default: the model's uniwm.json memory.layers)")
      ->expected(1, 256);
  cmd.add_option("--memory-top-k", o.top_k, "past steps fused per layer (default: memory.top_k)")->check(CLI::NonNegativeNumber);
  cmd.add_option("--memory-gamma", o.gamma, "temporal decay of the fused steps' weights (default: memory.gamma)")
      ->check(CLI::NonNegativeNumber);
  cmd.add_option("--memory-history-scale", o.history_scale, "factor on the fused history (default: memory.history_scale)");
  cmd.add_option("--memory-current-scale", o.current_scale, "factor on the current entry once history exists (default: memory.current_scale)");
  cmd.add_option("--memory-current-span-only", o.current_span_only,
                 "memory attention for the current-observation queries only: true or false (default: memory.current_span_only)");
  cmd.add_option("--memory-replace-queries", o.replace_queries,
                 "the memory's attention output replaces the span's queries (the published code) instead of joining the keys: "
                 "true or false (default: memory.replace_queries)");
  cmd.add_option("--memory-published-quirks", o.published_quirks,
                 "with replace queries: memory_bank.py's arithmetic as it is (no q/k norm in the memory path, K/V appended twice), "
                 "to run a model trained by the official code exactly as it ran: true or false (default: memory.published_quirks)");
}

void add_eval_options(CLI::App& cmd, planner::EvalConfig& c, bool require_data) {
  cmd.add_option("--model", c.model, "model folder: this project's, or a Hugging Face Anole folder (official UniWM conventions)")->required();
  cmd.add_option("--adapter", c.adapter, "PEFT LoRA adapter folder (adapter_config.json) for --model, run unmerged")
      ->check(CLI::ExistingDirectory);
  cmd.add_flag("--merge", c.merge_adapter, "merge --adapter into the weights (widens them to F32 in memory)");
  cmd.add_option("--matmul", c.matmul, "what --model's mapped BF16 matrices compute prompts in: f32 (the reference) or bf16 (oneDNN)")
      ->transform(CLI::CheckedTransformer(std::map<std::string, worldmodel::MatmulPrecision>{
                     {"f32", worldmodel::MatmulPrecision::F32}, {"bf16", worldmodel::MatmulPrecision::BF16}}));
  cmd.add_flag("--resident-weights", c.resident_weights,
               "copy an Anole folder's weights into huge pages instead of mapping them: about twice the decode speed of a 7B model, "
               "in memory that is neither shared nor evictable");
  cmd.add_flag("--prefix-reuse,!--no-prefix-reuse", c.reuse_prefixes,
               "reuse the K/V of an episode's shared prompt prefixes (the default), or recompute every prompt whole; the results are the same");
  cmd.add_option("--data", c.data, "dataset folders")->required(require_data);
  cmd.add_option("--out", c.out, "output folder")->required(require_data);
  cmd.add_option("--baseline", c.baseline, "direct-policy model folder (trained with planner_only)");
  cmd.add_option("--predict-both", c.predict_both, "model folder trained with step_strategy predict_both, evaluated beside UniWM with the last --memory variant");
  cmd.add_option("--memory", c.memory_modes, "memory variants: none, intra, intra+cross")->capture_default_str();
  cmd.add_option("--max-steps", c.max_steps, "step limit per episode")->capture_default_str();
  cmd.add_option("--max-episodes", c.max_episodes, "episodes per dataset")->capture_default_str();
  cmd.add_option("--image-episodes", c.image_episodes, "episodes per dataset for the imagination metrics")->capture_default_str();
  cmd.add_option("--map-episodes", c.map_episodes, "episodes per dataset and variant drawn over their world's map (generated datasets; maps/)")
      ->capture_default_str();
  cmd.add_option("--test-fraction", c.test_fraction, "test split of generated datasets")->capture_default_str();
  cmd.add_option("--split-seed", c.split_seed, "seed of the split")->capture_default_str();
  cmd.add_flag("--training-split", c.training_split,
               "use the training split of generated datasets instead of the test split (to calibrate, e.g. --stop-threshold)");
  cmd.add_option("--threads", c.threads, "threads")->capture_default_str();
  cmd.add_option_function<std::vector<std::string>>(
         "--pair",
         [&c](const std::vector<std::string>& dirs) {
           c.pair_planner = dirs.at(0);
           c.pair_world = dirs.at(1);
         },
         "the separate planner + world-model pair: PLANNER_DIR WORLD_DIR (trained with roles planner / world)")
      ->expected(2);
  cmd.add_option("--task-steps", c.task_steps,
                 "cut longer test trajectories to tasks of this many steps (the paper's task-level rollouts: 10); 0: whole trajectories, or a v2 dataset's own task length (v2 cuts every trajectory into consecutive tasks)")
      ->capture_default_str();
  cmd.add_option("--closed-loop", c.closed_loop, "also run the last memory variant closed loop in the simulator")->capture_default_str();
  add_decoding_options(cmd, c.decoding);
  add_image_decoding_options(cmd, c.image_decoding);
  add_memory_options(cmd, c.memory);
}

}  // namespace uniwm::cli
