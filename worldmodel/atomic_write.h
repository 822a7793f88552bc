#pragma once
// Writes a file so that a crash never leaves a half-written one: data goes to a temporary file
// in the same folder, is fsync'ed, then renamed over the target.
#include <filesystem>
#include <functional>
#include <ostream>

namespace uniwm::worldmodel {

// sync = false skips the fsyncs (still atomic against a crash of this process, not of the OS).
void write_file_atomically(const std::filesystem::path& path,
                           const std::function<void(std::ostream&)>& write, bool sync = true);

}  // namespace uniwm::worldmodel
