#include "worldmodel/json_file.h"

#include <fstream>

#include "worldmodel/atomic_write.h"
#include "worldmodel/error.h"

namespace uniwm::worldmodel {

nlohmann::json read_json_file(const std::filesystem::path& path, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path.string() + ": cannot open " + what);
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    throw Error(path.string() + ": not valid JSON: " + e.what());
  }
}

void write_json_file(const std::filesystem::path& path, const nlohmann::json& value) {
  write_file_atomically(path, [&](std::ostream& out) { out << value.dump(2) << "\n"; });
}

}  // namespace uniwm::worldmodel
