#pragma once
// `uniwm model quantize`: a model folder (this project's or a Hugging Face Anole folder) written
// again with its weights in another dtype, everything else copied: BF16 (every floating tensor),
// or int8 weight-only (the linear layers, the embedding and lm_head as I8 with F32 row scales,
// int8_quantization.h; the rest as stored). The folder loads as it is, without quantising again,
// mapped (the int8 kernels read it where it lies) or owned (dequantised to F32).
#include <cstddef>
#include <filesystem>

#include "worldmodel/dtype.h"

namespace uniwm::worldmodel {

// dtype: BF16 or I8. shard_bytes 0: as the input (one file, or Anole's 5 GB shards).
void quantize_folder(const std::filesystem::path& in, const std::filesystem::path& out, DType dtype, std::size_t shard_bytes = 0);

}  // namespace uniwm::worldmodel
