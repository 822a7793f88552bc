#pragma once
// Command-line options shared by `uniwm eval`, `uniwm navigate`, the uniwm-planner node and (for
// memory) the uniwm-memory node: defined once, so every entry point spells and checks them alike.
#include <CLI/CLI.hpp>

#include "memory/hierarchical_memory.h"
#include "planner/evaluation.h"
#include "worldmodel/generation.h"

namespace uniwm::cli {

// --stop-threshold, --bin-choice, --temperature, --top-k, --top-p, --sampling-seed
void add_decoding_options(CLI::App& cmd, worldmodel::DecodingOverrides& o);
// --memory-layers, --memory-top-k, --memory-gamma, --memory-history-scale,
// --memory-current-scale, --memory-current-span-only
void add_memory_options(CLI::App& cmd, memory::MemoryOverrides& o);
// Every option of an evaluation run (models, data, variants, splits, decoding and memory).
// require_data false: --data and --out may be left out (a node that can also serve requests).
void add_eval_options(CLI::App& cmd, planner::EvalConfig& c, bool require_data = true);

}  // namespace uniwm::cli
