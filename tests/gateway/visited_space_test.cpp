#include "gateway/visited_space.h"

#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <cmath>

#include "../test_util.h"

namespace uniwm::gateway {
namespace {

TEST(VisitedSpace, CountsVisitedVoxelsRevisitsAndPathLength) {
  VisitedSpace v(0.25);
  v.add_pose(0.1, 0.1);
  v.add_pose(1.1, 0.1);   // 1 m east: the segment marks the voxels between
  v.add_pose(1.12, 0.12); // same voxel again
  v.add_pose(0.1, 0.1);   // back to the start
  const auto& s = v.stats();
  EXPECT_EQ(s.poses, 4);
  EXPECT_EQ(s.revisits, 2);
  EXPECT_NEAR(s.path_length_m, 1.0 + std::hypot(0.02, 0.02) + std::hypot(1.02, 0.02), 1e-9);
  EXPECT_GE(s.visited_voxels, 5u);  // 1 m at 0.25 m: at least 5 voxels along the segment
  EXPECT_LE(s.visited_voxels, 6u);
  EXPECT_NEAR(s.coverage_m2, s.visited_voxels * 0.0625, 1e-12);
}

TEST(VisitedSpace, BtFileReadsBackWithOctomap) {
  test::TempDir dir;
  VisitedSpace v(0.2);
  v.add_pose(0, 0);
  v.add_pose(2, 0);
  v.add_depth_row(0, 0, 0, {3.0f, 3.0f, -1.0f, 3.0f}, 1.0, 10.0);
  v.write_bt(dir / "episode.bt");
  octomap::OcTree back(0.1);
  ASSERT_TRUE(back.readBinary((dir / "episode.bt").string()));
  EXPECT_DOUBLE_EQ(back.getResolution(), 0.2);
  // Column 1 of 4 over a 1 rad field of view looks 0.125 rad left of the heading.
  const auto* hit = back.search(octomap::point3d(3.0f * std::cos(0.125f), 3.0f * std::sin(0.125f), 0.25f));
  ASSERT_NE(hit, nullptr);
  EXPECT_TRUE(back.isNodeOccupied(hit));
  const auto* free_cell = back.search(octomap::point3d(2.5f * std::cos(0.125f), 2.5f * std::sin(0.125f), 0.25f));
  ASSERT_NE(free_cell, nullptr);
  EXPECT_FALSE(back.isNodeOccupied(free_cell));
}

TEST(VisitedSpace, NonFinitePosesAreRejected) {
  VisitedSpace v;
  test::expect_error_containing([&] { v.add_pose(std::nan(""), 0); }, {"not finite"});
  EXPECT_EQ(v.stats().poses, 0);
}

}  // namespace
}  // namespace uniwm::gateway
