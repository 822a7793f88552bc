#include "worldmodel/chameleon_vocabulary_map.h"

#include <nlohmann/json.hpp>

#include "worldmodel/error.h"
#include "worldmodel/json_file.h"

namespace uniwm::worldmodel {

namespace {

constexpr std::string_view kImagePrefix = "IMGIMG";

// "IMGIMGBAZ" -> 10; -1 when the letters between the prefix and the final Z are not A-J.
int code_of_image_name(const std::string& name) {
  if (name.size() < kImagePrefix.size() + 2 || name.back() != 'Z') return -1;
  long code = 0;
  for (std::size_t i = kImagePrefix.size(); i + 1 < name.size(); ++i) {
    const char c = name[i];
    if (c < 'A' || c > 'J') return -1;
    code = code * 10 + (c - 'A');
    if (code > (1 << 24)) return -1;
  }
  return static_cast<int>(code);
}

}  // namespace

ChameleonVocabularyMap ChameleonVocabularyMap::load(const std::filesystem::path& dir, int codebook_size) {
  const auto path = dir / "config.json";
  const nlohmann::json config = read_json_file(path, "model config");
  if (!config.is_object() || !config.contains("vocabulary_map"))
    throw Error(path.string() + ": field 'vocabulary_map' is missing");
  return from_json(config.at("vocabulary_map"), path.string(), codebook_size);
}

ChameleonVocabularyMap ChameleonVocabularyMap::from_json(const nlohmann::json& j, const std::string& where, int codebook_size) {
  if (!j.is_object()) throw Error(where + ": field 'vocabulary_map' must be an object of token name -> id");
  ChameleonVocabularyMap m;
  m.where_ = where;
  std::map<int, int> code_to_id;
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (!it.value().is_number_integer() || it.value().get<long long>() < 0 || it.value().get<long long>() > (1 << 24))
      throw Error(where + ": vocabulary_map entry '" + it.key() + "' is not a token id");
    const int id = it.value().get<int>();
    m.ids_[it.key()] = id;
    m.max_id_ = std::max(m.max_id_, id);
    if (it.key().rfind(kImagePrefix, 0) != 0) continue;
    const int code = code_of_image_name(it.key());
    if (code < 0) throw Error(where + ": vocabulary_map image token '" + it.key() + "' is not IMGIMG<letters A-J>Z");
    if (!code_to_id.emplace(code, id).second)
      throw Error(where + ": vocabulary_map names image code " + std::to_string(code) + " twice ('" + it.key() + "')");
    if (!m.id_to_code_.emplace(id, code).second)
      throw Error(where + ": vocabulary_map gives id " + std::to_string(id) + " to two image tokens ('" + it.key() + "')");
  }
  if (code_to_id.empty()) throw Error(where + ": vocabulary_map has no image tokens (IMGIMG...Z names)");
  const int codes = static_cast<int>(code_to_id.size());
  if (code_to_id.rbegin()->first != codes - 1)
    throw Error(where + ": vocabulary_map image codes are not 0.." + std::to_string(codes - 1) + " (largest " +
                std::to_string(code_to_id.rbegin()->first) + ")");
  if (codebook_size > 0 && codes != codebook_size)
    throw Error(where + ": vocabulary_map has " + std::to_string(codes) + " image tokens, the VQGAN codebook " +
                std::to_string(codebook_size));
  for (const auto& [code, id] : code_to_id) m.code_to_id_.push_back(id);
  return m;
}

int ChameleonVocabularyMap::image_id(int code) const {
  if (code < 0 || code >= image_codes())
    throw Error(where_ + ": image code " + std::to_string(code) + " outside the " + std::to_string(image_codes()) +
                " image tokens of vocabulary_map");
  return code_to_id_[code];
}

int ChameleonVocabularyMap::image_code(int id) const {
  auto it = id_to_code_.find(id);
  if (it == id_to_code_.end()) throw Error(where_ + ": id " + std::to_string(id) + " is not an image token of vocabulary_map");
  return it->second;
}

int ChameleonVocabularyMap::id_of(const std::string& token) const {
  auto it = ids_.find(token);
  if (it == ids_.end()) throw Error(where_ + ": vocabulary_map has no token '" + token + "'");
  return it->second;
}

}  // namespace uniwm::worldmodel
