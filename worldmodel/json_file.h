#pragma once
// Reading and writing whole JSON files with errors that name the file.
#include <filesystem>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <string>

namespace uniwm::worldmodel {

// Parses a JSON file; `what` names it in the errors ("config", "vocabulary", ...).
nlohmann::json read_json_file(const std::filesystem::path& path, const std::string& what);
// Writes pretty-printed JSON atomically (see atomic_write.h).
void write_json_file(const std::filesystem::path& path, const nlohmann::json& value);
// The one rule for config objects: every key must be known. Throws uniwm::Error
// "WHERE: unknown field 'PREFIX.key'" (no prefix: 'key') naming the first stranger; an object
// is required.
void reject_unknown_keys(const nlohmann::json& object, std::initializer_list<const char*> known, const std::string& where,
                         const std::string& prefix = "");

}  // namespace uniwm::worldmodel
