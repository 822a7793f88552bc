#pragma once
// The episodes a `uniwm navigate` or `uniwm eval` run wrote, without timings: what must match
// between runs (in process and through the nodes, before and after a failover).
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace uniwm::test {

inline std::vector<nlohmann::json> episodes_of(const std::filesystem::path& out) {
  std::vector<nlohmann::json> v;
  std::ifstream in(out / "trajectories.jsonl");
  for (std::string line; std::getline(in, line);) {
    nlohmann::json j = nlohmann::json::parse(line);
    j.erase("step_seconds");
    v.push_back(j);
  }
  return v;
}

}  // namespace uniwm::test
