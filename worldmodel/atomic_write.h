#pragma once
// Writes a file so that a crash never leaves a half-written one: data goes to a temporary file
// in the same folder, is fsync'ed, then renamed over the target.
#include <filesystem>
#include <functional>
#include <ostream>

namespace uniwm::worldmodel {

void write_file_atomically(const std::filesystem::path& path,
                           const std::function<void(std::ostream&)>& write);

}  // namespace uniwm::worldmodel
