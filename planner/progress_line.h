#pragma once
// Progress of a long command on stderr. On a terminal each update overwrites one line; into a
// file (a background run's log) each shown update is a line of its own, so that the log reads
// with tail, grep and awk, and a long loop writes only every tenth of its work there.
#include <ostream>
#include <string>

namespace uniwm::planner {

class ProgressLine {
 public:
  enum class InFile { EveryTenth, EveryUpdate };
  // Writes to std::cerr; a terminal when stderr is one.
  explicit ProgressLine(InFile in_file = InFile::EveryTenth);
  ProgressLine(std::ostream& out, bool terminal, InFile in_file = InFile::EveryTenth);
  ~ProgressLine();
  ProgressLine(const ProgressLine&) = delete;
  ProgressLine& operator=(const ProgressLine&) = delete;

  // `text` describes `done` of `total` units of work. Into a file it is written when `done`
  // reaches a new tenth of `total` (or `total` itself), or every time with InFile::EveryUpdate.
  void update(const std::string& text, long long done, long long total);
  // Ends the terminal's line, if one is open; the next update starts a new one.
  void finish();

 private:
  std::ostream& out_;
  bool terminal_;
  InFile in_file_;
  bool line_open_ = false;
  long long last_tenth_ = -1;
  long long last_total_ = -1;
};

}  // namespace uniwm::planner
