#include "components/tokenizer/tokenizer_service.h"

#include "components/common/conversions.h"
#include "worldmodel/chameleon_vqgan.h"
#include "worldmodel/error.h"
#include "worldmodel/official_frames.h"
#include "worldmodel/official_prompt.h"

namespace uniwm::components {

namespace {

std::unique_ptr<worldmodel::ImageTokenizer> open_images(const std::filesystem::path& dir, int image_size, bool official_frames) {
  const bool anole = worldmodel::is_chameleon_folder(dir);
  if (!official_frames) return worldmodel::load_image_tokenizer(anole ? dir : dir / "image_tokenizer.safetensors", image_size);
  if (!anole) throw UsageError(dir.string() + ": --official-frames needs a Hugging Face Chameleon/Anole folder");
  if (image_size != 0 && image_size != worldmodel::official::kImageSize)
    throw UsageError("--official-frames runs the VQGAN at " + std::to_string(worldmodel::official::kImageSize) + " px, not " +
                     std::to_string(image_size));
  return worldmodel::official::load_framed_image_tokenizer(dir);
}

}  // namespace

TokenizerService::TokenizerService(const std::filesystem::path& dir, int image_size, bool official_frames)
    : images_(open_images(dir, image_size, official_frames)), text_(worldmodel::BpeTokenizer::load(dir / "tokenizer.json")) {}

std::vector<int> TokenizerService::image_codes(const uniwm::msg::TokenizerRequest& rq) const {
  const auto& ids = rq.ids();
  if (static_cast<int>(ids.size()) != images_->tokens_per_image())
    throw Error("tokenizer request: field 'ids' has " + std::to_string(ids.size()) + " codes, an image has " +
                std::to_string(images_->tokens_per_image()));
  for (int id : ids)
    if (id < 0 || id >= images_->codebook_size())
      throw Error("tokenizer request: code " + std::to_string(id) + " outside the codebook of " + std::to_string(images_->codebook_size()));
  return {ids.begin(), ids.end()};
}

TokenizerServer::Answer TokenizerService::handle(const uniwm::msg::TokenizerRequest& rq) {
  TokenizerServer::Answer a;
  switch (rq.op()) {
    case uniwm::msg::TOKENIZER_ENCODE_IMAGE: {
      const auto ids = images_->encode(from_image_msg(rq.image()));
      a.reply.ids(std::vector<int32_t>(ids.begin(), ids.end()));
      break;
    }
    case uniwm::msg::TOKENIZER_DECODE_IMAGE: a.reply.image(to_image_msg(images_->decode(image_codes(rq)))); break;
    case uniwm::msg::TOKENIZER_REENCODE_IMAGE: {
      const auto ids = images_->reencode(image_codes(rq));
      a.reply.ids(std::vector<int32_t>(ids.begin(), ids.end()));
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
