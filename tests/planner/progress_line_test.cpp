#include "planner/progress_line.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <sstream>

using uniwm::planner::ProgressLine;

namespace {

int count(const std::string& text, char c) { return static_cast<int>(std::count(text.begin(), text.end(), c)); }

}  // namespace

TEST(ProgressLine, IntoAFileWritesALineAtEachTenthAndAtTheEnd) {
  std::ostringstream out;
  {
    ProgressLine progress(out, false);
    for (int done = 1; done <= 200; ++done) progress.update("episode " + std::to_string(done), done, 200);
  }
  const std::string text = out.str();
  EXPECT_EQ(count(text, '\r'), 0);
  EXPECT_EQ(count(text, '\n'), 11) << text;  // the first, then 20, 40, ..., 200
  EXPECT_EQ(text.find("episode 1\n"), 0u) << text;
  EXPECT_NE(text.find("episode 20\n"), std::string::npos) << text;
  EXPECT_NE(text.find("episode 200\n"), std::string::npos) << text;
  EXPECT_EQ(text.find("episode 21\n"), std::string::npos) << text;
}

TEST(ProgressLine, ASecondLoopOfTheSameLengthIsShownAgain) {
  std::ostringstream out;
  ProgressLine progress(out, false);
  for (int loop = 0; loop < 2; ++loop)
    for (int done = 1; done <= 5; ++done) progress.update("loop " + std::to_string(loop) + " " + std::to_string(done), done, 5);
  const std::string text = out.str();
  EXPECT_EQ(count(text, '\n'), 10) << text;  // five each: every unit is a tenth or more
  EXPECT_NE(text.find("loop 1 5\n"), std::string::npos) << text;
}

TEST(ProgressLine, EveryUpdateWritesEachUpdateIntoAFile) {
  std::ostringstream out;
  ProgressLine progress(out, false, ProgressLine::InFile::EveryUpdate);
  for (int step = 1; step <= 30; ++step) progress.update("step " + std::to_string(step), step, 1000);
  EXPECT_EQ(count(out.str(), '\n'), 30);
}

TEST(ProgressLine, OnATerminalEachUpdateOverwritesOneLine) {
  std::ostringstream out;
  {
    ProgressLine progress(out, true);
    for (int done = 1; done <= 50; ++done) progress.update("episode " + std::to_string(done), done, 50);
  }
  const std::string text = out.str();
  EXPECT_EQ(count(text, '\r'), 50);
  EXPECT_EQ(count(text, '\n'), 1);  // the line is ended once, when the progress ends
  EXPECT_EQ(text.back(), '\n');
}
