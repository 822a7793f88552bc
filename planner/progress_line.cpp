#include "planner/progress_line.h"

#include <unistd.h>

#include <iostream>

namespace uniwm::planner {

ProgressLine::ProgressLine(InFile in_file) : ProgressLine(std::cerr, isatty(STDERR_FILENO) == 1, in_file) {}

ProgressLine::ProgressLine(std::ostream& out, bool terminal, InFile in_file) : out_(out), terminal_(terminal), in_file_(in_file) {}

ProgressLine::~ProgressLine() { finish(); }

void ProgressLine::update(const std::string& text, long long done, long long total) {
  if (terminal_) {
    out_ << "\r" << text << "   " << std::flush;
    line_open_ = true;
    return;
  }
  // A new total (the next dataset of an evaluation) starts its tenths again.
  if (total != last_total_) last_tenth_ = -1, last_total_ = total;
  const long long tenth = total > 0 ? 10 * done / total : 10;
  if (in_file_ == InFile::EveryTenth && tenth == last_tenth_ && done != total) return;
  last_tenth_ = tenth;
  out_ << text << "\n" << std::flush;
}

void ProgressLine::finish() {
  if (line_open_) out_ << "\n" << std::flush;
  line_open_ = false;
}

}  // namespace uniwm::planner
