#pragma once
// Reading and writing whole JSON files with errors that name the file.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

namespace uniwm::worldmodel {

// Parses a JSON file; `what` names it in the errors ("config", "vocabulary", ...).
nlohmann::json read_json_file(const std::filesystem::path& path, const std::string& what);
// Writes pretty-printed JSON atomically (see atomic_write.h).
void write_json_file(const std::filesystem::path& path, const nlohmann::json& value);

}  // namespace uniwm::worldmodel
