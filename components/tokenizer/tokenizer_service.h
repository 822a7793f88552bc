#pragma once
// The tokenizer node's request handler over the model folder's image and text tokenizers: this
// project's folder (image_tokenizer.safetensors, tokenizer.json) or a Hugging Face
// Chameleon/Anole folder (the VQGAN and tokenizer.json).
#include <filesystem>
#include <memory>

#include "components/common/remote_components.h"
#include "worldmodel/bpe_tokenizer.h"
#include "worldmodel/image_tokenizer.h"

namespace uniwm::components {

using TokenizerServer = ServiceServer<uniwm::msg::TokenizerRequestPubSubType, uniwm::msg::TokenizerReplyPubSubType>;

class TokenizerService {
 public:
  // image_size > 0: the VQGAN's processor size (UniWM runs it at 448).
  // official_frames: an Anole folder as an official UniWM model's tokenizer (448 px, frames
  // resized to 256 x 256 first), as `uniwm navigate --model ANOLE_DIR` tokenizes.
  explicit TokenizerService(const std::filesystem::path& model_dir, int image_size = 0, bool official_frames = false);
  TokenizerServer::Answer handle(const uniwm::msg::TokenizerRequest& rq);

 private:
  // The request's ids as one image's codes; throws naming the field for a wrong count or code.
  std::vector<int> image_codes(const uniwm::msg::TokenizerRequest& rq) const;
  std::unique_ptr<worldmodel::ImageTokenizer> images_;
  worldmodel::BpeTokenizer text_;
};

}  // namespace uniwm::components
