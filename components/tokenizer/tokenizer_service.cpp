#include "components/tokenizer/tokenizer_service.h"

#include "components/common/conversions.h"
#include "worldmodel/chameleon_vqgan.h"
#include "worldmodel/error.h"

namespace uniwm::components {

TokenizerService::TokenizerService(const std::filesystem::path& dir, int image_size)
    : images_(worldmodel::load_image_tokenizer(worldmodel::is_chameleon_folder(dir) ? dir : dir / "image_tokenizer.safetensors",
                                               image_size)),
      text_(worldmodel::BpeTokenizer::load(dir / "tokenizer.json")) {}

TokenizerServer::Answer TokenizerService::handle(const uniwm::msg::TokenizerRequest& rq) {
  TokenizerServer::Answer a;
  switch (rq.op()) {
    case uniwm::msg::TOKENIZER_ENCODE_IMAGE: {
      const auto ids = images_->encode(from_image_msg(rq.image()));
      a.reply.ids(std::vector<int32_t>(ids.begin(), ids.end()));
      break;
    }
    case uniwm::msg::TOKENIZER_DECODE_IMAGE: {
      const auto& ids = rq.ids();
      if (static_cast<int>(ids.size()) != images_->tokens_per_image())
        throw Error("tokenizer request: field 'ids' has " + std::to_string(ids.size()) + " codes, an image has " +
                    std::to_string(images_->tokens_per_image()));
      for (int id : ids)
        if (id < 0 || id >= images_->codebook_size())
          throw Error("tokenizer request: code " + std::to_string(id) + " outside the codebook of " + std::to_string(images_->codebook_size()));
      a.reply.image(to_image_msg(images_->decode(std::vector<int>(ids.begin(), ids.end()))));
      break;
    }
    case uniwm::msg::TOKENIZER_ENCODE_TEXT: {
      const auto ids = text_.encode(rq.text());
      a.reply.ids(std::vector<int32_t>(ids.begin(), ids.end()));
      break;
    }
    case uniwm::msg::TOKENIZER_DECODE_TEXT: {
      for (int id : rq.ids())
        if (id < 0 || id >= text_.vocab_size()) throw Error("tokenizer request: text id " + std::to_string(id) + " outside the vocabulary");
      a.reply.text(text_.decode(std::vector<int>(rq.ids().begin(), rq.ids().end())));
      break;
    }
    default:
      throw Error("tokenizer request: unknown op " + std::to_string(rq.op()));
  }
  return a;
}

}  // namespace uniwm::components
