// The paper's orderings as paired comparisons (planner/orderings.h) and `uniwm metrics paired`.
#include <gtest/gtest.h>

#include <fstream>

#include "../test_util.h"
#include "planner/metrics.h"
#include "planner/orderings.h"
#include "worldmodel/error.h"

namespace uniwm::planner {
namespace {

// 100 tasks: both succeed on 50, both fail on 38, only `a` on 12. Alone, a's SR 0.62 and b's 0.50
// have overlapping intervals; task by task, a never does worse, so the paired interval is above 0.
std::pair<std::vector<TaskOutcome>, std::vector<TaskOutcome>> a_wins_twelve() {
  std::vector<TaskOutcome> a, b;
  for (int i = 0; i < 100; ++i) {
    const std::string trajectory = "t" + std::to_string(i / 4);
    const int frame = 10 * (i % 4);
    a.push_back({"campus", trajectory, frame, i < 62, 0.5});
    b.push_back({"campus", trajectory, frame, i < 50, 0.7});
  }
  return {a, b};
}

TEST(Orderings, APairedDifferenceShowsWhatOverlappingIntervalsCannot) {
  const auto [a, b] = a_wins_twelve();
  std::vector<double> sa, sb;
  for (const auto& t : a) sa.push_back(t.success);
  for (const auto& t : b) sb.push_back(t.success);
  ASSERT_LT(bootstrap_ci95(sa, 0, kPairedResamples)[0], bootstrap_ci95(sb, 0, kPairedResamples)[1]) << "the separate intervals overlap";
  std::vector<TaskOutcome> shuffled(b.rbegin(), b.rend());  // pairing is by task, not by position
  const auto c = compare_paired(a, shuffled);
  EXPECT_EQ(c["tasks"], 100);
  EXPECT_DOUBLE_EQ(c["sr_a"].get<double>(), 0.62);
  EXPECT_DOUBLE_EQ(c["sr_b"].get<double>(), 0.50);
  EXPECT_NEAR(c["sr_difference"].get<double>(), 0.12, 1e-12);
  EXPECT_GT(c["sr_difference_ci95"][0].get<double>(), 0.0);
  EXPECT_LT(c["sr_difference_ci95"][1].get<double>(), 0.25);
  EXPECT_EQ(verdict(c["sr_difference_ci95"]), "holds");
  EXPECT_NEAR(c["ate_difference"].get<double>(), 0.2, 1e-12) << "b's error minus a's";
  EXPECT_EQ(verdict(c["ate_difference_ci95"]), "holds");
  EXPECT_EQ(verdict(compare_paired(b, a)["sr_difference_ci95"]), "reversed");
  EXPECT_EQ(verdict(compare_paired(a, a)["sr_difference_ci95"]), "not shown");
  EXPECT_EQ(compare_paired(a, b, 3), compare_paired(a, b, 3)) << "seeded: the same tasks give the same interval";
}

TEST(Orderings, OnlyTasksBothSidesRanArePairedAndBadSidesAreRefused) {
  auto [a, b] = a_wins_twelve();
  b.resize(40);  // b ran the first 40 tasks only: both succeed on every one of them
  const auto c = compare_paired(a, b);
  EXPECT_EQ(c["tasks"], 40);
  EXPECT_DOUBLE_EQ(c["sr_difference"].get<double>(), 0.0);
  std::vector<TaskOutcome> other{{"office", "t0", 0, true, 0.1}};
  EXPECT_THROW_WITH(compare_paired(a, other), Error, "no task in common (100 and 1 tasks)");
  a.push_back(a.front());
  EXPECT_THROW_WITH(compare_paired(a, b), Error, "side a holds task campus/t0@0 twice");
}

TEST(Orderings, ThePapersOrderingsAmongTheVariantsRun) {
  using Pairs = std::vector<std::pair<std::string, std::string>>;
  EXPECT_EQ(paper_orderings({"uniwm/none", "uniwm/intra", "uniwm/intra+cross", "uniwm/intra+cross/closed-loop"}),
            (Pairs{{"uniwm/intra+cross", "uniwm/intra"}, {"uniwm/intra", "uniwm/none"}}));
  // A missing link joins its neighbours; predict-both is met with the same memory, in both loops.
  EXPECT_EQ(paper_orderings({"direct-policy", "predict-both/intra+cross", "predict-both/intra+cross/closed-loop", "uniwm/intra+cross",
                             "uniwm/intra+cross/closed-loop"}),
            (Pairs{{"uniwm/intra+cross", "direct-policy"},
                   {"uniwm/intra+cross", "predict-both/intra+cross"},
                   {"uniwm/intra+cross/closed-loop", "predict-both/intra+cross/closed-loop"}}));
  // The fullest memory run also meets the direct policy itself.
  EXPECT_EQ(paper_orderings({"uniwm/none", "uniwm/intra+cross", "direct-policy"}),
            (Pairs{{"uniwm/intra+cross", "uniwm/none"}, {"uniwm/none", "direct-policy"}, {"uniwm/intra+cross", "direct-policy"}}));
  EXPECT_EQ(paper_orderings({"uniwm/none", "separate-pair"}), (Pairs{{"uniwm/none", "separate-pair"}}));
  EXPECT_TRUE(paper_orderings({"uniwm/intra+cross", "uniwm/intra+cross/closed-loop"}).empty());
}

// Writes one trajectories.jsonl line per task of `side` under `variant`.
void write_jsonl(const std::filesystem::path& file, const std::string& variant, const std::vector<TaskOutcome>& side) {
  std::ofstream out(file, std::ios::app);
  for (const TaskOutcome& t : side)
    out << nlohmann::json{{"variant", variant}, {"dataset", t.dataset}, {"trajectory", t.trajectory}, {"first_frame", t.first_frame},
                          {"success", t.success}, {"ate", t.ate}, {"ground_truth", nlohmann::json::array()}}
               .dump()
        << "\n";
}

TEST(Orderings, TheCliComparesTwoEvaluationsTaskByTask) {
  test::TempDir dir;
  const auto [a, b] = a_wins_twelve();
  const auto fa = dir.path() / "a.jsonl", fb = dir.path() / "b.jsonl";
  write_jsonl(fa, "uniwm/intra+cross", a);
  write_jsonl(fb, "uniwm/intra+cross", b);
  write_jsonl(fb, "direct-policy", a);
  const std::string cli = std::string(UNIWM_CLI) + " metrics paired ";
  auto r = test::run_command(cli + fa.string() + " " + fb.string() + " 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("| A:uniwm/intra+cross > B:uniwm/intra+cross | 100 | 0.620 vs 0.500 | +0.120 ["), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("direct-policy"), std::string::npos) << "only the variant both ran: " << r.out;
  r = test::run_command(cli + fa.string() + " " + fb.string() + " --variants uniwm/intra+cross direct-policy --json 2>&1");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j.size(), 1u);
  EXPECT_EQ(j[0]["worse"], "B:direct-policy");
  EXPECT_EQ(j[0]["sr_verdict"], "not shown");
  // Bad input names the file, the line and the field, or the variant.
  r = test::run_command(cli + fa.string() + " " + fb.string() + " --variants uniwm/none direct-policy 2>&1");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.out.find(fa.string() + ": holds no variant 'uniwm/none'"), std::string::npos) << r.out;
  std::ofstream(fb, std::ios::app) << "{\"variant\": \"direct-policy\", \"dataset\": \"campus\"}\n";
  r = test::run_command(cli + fa.string() + " " + fb.string() + " 2>&1");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.out.find(fb.string() + ":201: not a trajectory record: field 'trajectory' is missing"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace uniwm::planner
