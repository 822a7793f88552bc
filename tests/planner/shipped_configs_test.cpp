// Every training config shipped in configs/ must parse: docs/RESULTS.md gives them as the
// commands that reproduce each result, so one that a user cannot run is a broken record.
#include <gtest/gtest.h>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "planner/trainer.h"
#include "worldmodel/prompt.h"

namespace {

namespace fs = std::filesystem;
using namespace uniwm;

std::vector<fs::path> shipped_configs() {
  std::vector<fs::path> paths;
  for (const auto& entry : fs::directory_iterator(fs::path(UNIWM_SOURCE_DIR) / "configs"))
    if (entry.path().extension() == ".json") paths.push_back(entry.path());
  return paths;
}

// The model part as the trainer completes it (the vocabulary comes from the data).
void expect_model_parses(const planner::TrainConfig& c, const std::string& where) {
  if (!c.init_from.empty()) return;  // the architecture is the initial model's
  EXPECT_NO_THROW(c.new_model_config(2048)) << where;
}

TEST(ShippedConfigs, EveryTrainingConfigParses) {
  const auto paths = shipped_configs();
  ASSERT_GT(paths.size(), 10u) << "configs/ holds the configs that reproduce docs/RESULTS.md";
  for (const auto& path : paths) {
    SCOPED_TRACE(path.string());
    planner::TrainConfig c;
    ASSERT_NO_THROW(c = planner::TrainConfig::read(path));
    EXPECT_FALSE(c.out.empty());
    EXPECT_NO_THROW(worldmodel::parse_prompt_template(c.prompt_template));
    expect_model_parses(c, path.string());
  }
}

// Two configs writing to one folder would resume each other's checkpoints.
TEST(ShippedConfigs, NoTwoConfigsWriteTheSameFolder) {
  std::map<std::string, fs::path> by_out;
  for (const auto& path : shipped_configs()) {
    const auto c = planner::TrainConfig::read(path);
    const auto [it, fresh] = by_out.emplace(c.out, path);
    EXPECT_TRUE(fresh) << path << " and " << it->second << " both write " << c.out;
  }
}

}  // namespace
