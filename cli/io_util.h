#pragma once
// Small helpers shared by subcommands: reading whole streams and comma-separated ids.
#include <istream>
#include <string>
#include <vector>

namespace uniwm::cli {

std::string read_all(std::istream& in);
// Parses "1,2, 3" (commas or whitespace); throws UsageError naming the bad entry.
std::vector<int> parse_ids(const std::string& text, const std::string& what);
std::string join_ids(const std::vector<int>& ids);

}  // namespace uniwm::cli
