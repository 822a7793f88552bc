#include "worldmodel/json_file.h"

#include <algorithm>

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

void reject_unknown_keys(const nlohmann::json& object, std::initializer_list<const char*> known, const std::string& where,
                         const std::string& prefix) {
  const std::string name = prefix.empty() ? "" : prefix + ".";
  if (!object.is_object()) throw Error(where + ": field '" + (prefix.empty() ? std::string("(top level)") : prefix) + "' must be a JSON object");
  for (auto it = object.begin(); it != object.end(); ++it)
    if (std::none_of(known.begin(), known.end(), [&](const char* k) { return it.key() == k; }))
      throw Error(where + ": unknown field '" + name + it.key() + "'");
}

}  // namespace uniwm::worldmodel
