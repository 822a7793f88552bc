#include "worldmodel/image_tokenizer.h"

#include "worldmodel/chameleon_vqgan.h"
#include "worldmodel/error.h"
#include "worldmodel/patch_vq_tokenizer.h"
#include "worldmodel/safetensors.h"

namespace uniwm::worldmodel {

std::unique_ptr<ImageTokenizer> load_image_tokenizer(const std::filesystem::path& path, int image_size) {
  if (std::filesystem::is_directory(path)) {
    if (!std::filesystem::exists(path / "config.json"))
      throw Error(path.string() + ": a folder without config.json is not a model folder");
    return ChameleonVqgan::load(path, image_size);
  }
  std::string kind;
  {
    SafetensorsFile file(path);
    auto it = file.metadata().find("uniwm.tokenizer");
    if (it == file.metadata().end()) throw Error(path.string() + ": metadata field 'uniwm.tokenizer' is missing (not an image tokenizer?)");
    kind = it->second;
  }
  if (kind == PatchVqTokenizer::kKind) {
    auto tok = std::make_unique<PatchVqTokenizer>(PatchVqTokenizer::load(path));
    if (image_size > 0 && image_size != tok->image_size())
      throw Error(path.string() + ": the patch codebook is fixed at " + std::to_string(tok->image_size()) + " px, not " +
                  std::to_string(image_size));
    return tok;
  }
  throw Error(path.string() + ": unknown image tokenizer kind '" + kind + "'");
}

}  // namespace uniwm::worldmodel
