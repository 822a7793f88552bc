#pragma once
// The planner tests' shared data: two tiny generated datasets and a tiny training config.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "../test_util.h"
#include "planner/probe_tasks.h"
#include "sim/generator.h"

namespace uniwm::planner {

// Two tiny generated datasets shared by the planner tests (trainer, probes).
class TrainerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir();
    for (sim::Style s : {sim::Style::Corridor, sim::Style::Park}) {
      sim::GenerateConfig g;
      g.style = s;
      g.trajectories = 6;
      g.seed = 4;
      sim::generate_dataset(g, dir_->path() / sim::style_name(s));
    }
  }
  static void TearDownTestSuite() { delete dir_; }
  static nlohmann::json config(const std::string& out, int steps) {
    return {{"data", {(dir_->path() / "corridor").string(), (dir_->path() / "park").string()}},
            {"out", (dir_->path() / out).string()},
            {"tokenizer", {{"codebook_size", 32}, {"kmeans_iterations", 3}}},
            {"model", {{"hidden_size", 32}, {"intermediate_size", 48}, {"num_hidden_layers", 2}, {"num_attention_heads", 2}}},
            {"steps", steps},
            {"batch", 2},
            {"checkpoint_every", 2},
            {"seed", 9},
            {"threads", 1}};
  }
  // The diagnostics' tasks: the first 3 park trajectories, all in the test split.
  static ProbeConfig probe_config() {
    ProbeConfig c;
    c.data = {(dir_->path() / "park").string()};
    c.test_fraction = 1.0;
    c.max_tasks = 3;
    return c;
  }
  static inline test::TempDir* dir_ = nullptr;
};

}  // namespace uniwm::planner
