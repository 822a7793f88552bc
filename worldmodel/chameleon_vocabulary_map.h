#pragma once
// The token ids of a Hugging Face Chameleon/Anole folder, from config.json's vocabulary_map
// (token name -> id), as HF's ChameleonImageVocabularyMapping reads it: image codes are the
// names "IMGIMG<digits>Z" with the letters A-J for the digits 0-9 of the VQ index. The image
// ids are taken from the map, never assumed to follow an offset.
#include <filesystem>
#include <map>
#include <nlohmann/json_fwd.hpp>
#include <span>
#include <string>
#include <vector>

namespace uniwm::worldmodel {

class ChameleonVocabularyMap {
 public:
  // Chameleon's special tokens by name.
  static constexpr const char* kBos = "<s>";
  static constexpr const char* kPad = "<pad>";
  static constexpr const char* kEos = "</s>";
  static constexpr const char* kBeginImage = "<racm3:break>";
  static constexpr const char* kEndImage = "<eoss>";
  static constexpr const char* kEndOfTurn = "<reserved08706>";
  static constexpr const char* kImagePlaceholder = "<image>";

  // config.json of a folder; codebook_size > 0 requires codes 0..codebook_size-1 to be present.
  static ChameleonVocabularyMap load(const std::filesystem::path& dir, int codebook_size = 0);
  static ChameleonVocabularyMap from_json(const nlohmann::json& vocabulary_map, const std::string& where, int codebook_size);

  int image_id(int code) const;   // throws for a code outside the map
  int image_code(int id) const;   // throws for an id that is not an image token
  bool is_image_id(int id) const { return id_to_code_.count(id) != 0; }
  int image_codes() const { return static_cast<int>(code_to_id_.size()); }
  // The id of a named token; throws naming it (and the file) when absent.
  int id_of(const std::string& token) const;
  bool contains(const std::string& token) const { return ids_.count(token) != 0; }
  int size() const { return max_id_ + 1; }

 private:
  std::string where_;
  std::map<std::string, int> ids_;
  std::vector<int> code_to_id_;
  std::map<int, int> id_to_code_;
  int max_id_ = -1;
};

}  // namespace uniwm::worldmodel
