add_library(uniwm_worldmodel STATIC
  action_tokenizer.cpp
  anole_layout.cpp
  atomic_write.cpp
  backprop.cpp block.cpp
  bf16_matmul.cpp
  buffer_pool.cpp
  bpe_tokenizer.cpp
  chameleon_image_processor.cpp
  chameleon_vocabulary_map.cpp
  chameleon_vqgan.cpp
  codebook_embeddings.cpp
  checkpoint.cpp
  conv2d.cpp
  cpu_features.cpp
  dtype.cpp
  generation.cpp
  code_choice.cpp
  image_io.cpp
  image_tokenizer.cpp
  int8_quantization.cpp
  json_file.cpp
  kv_cache.cpp
  layers.cpp
  lora.cpp
  losses.cpp
  mapped_file.cpp
  model.cpp
  model_config.cpp
  official_prompt.cpp
  official_frames.cpp
  onednn_engine.cpp
  optimizer.cpp
  prefix_cache.cpp
  parameters.cpp
  peft_adapter.cpp
  patch_vq_tokenizer.cpp
  pillow_resample.cpp
  prompt.cpp
  quantize_folder.cpp
  average_folder.cpp
  safetensors.cpp
  tensor_source.cpp
  transformer.cpp
  vocabulary.cpp
  vqgan_blocks.cpp
  weight_matrix.cpp
  widening_gemv.cpp)
target_include_directories(uniwm_worldmodel PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR}/generated)
target_link_libraries(uniwm_worldmodel PUBLIC Eigen3::Eigen ${OpenCV_LIBS} nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX PRIVATE DNNL::dnnl PkgConfig::PCRE2)
target_include_directories(uniwm_worldmodel SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})

# AdamW's update takes the square root of a non-negative value: without errno to set, GCC
# vectorises the loop (IEEE square roots and divisions, so the same bits as the scalar code).
set_source_files_properties(optimizer.cpp PROPERTIES COMPILE_OPTIONS -fno-math-errno)
