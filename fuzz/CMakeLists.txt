# libFuzzer targets (clang, -DUNIWM_FUZZ=ON; see fuzz/README.md).
function(uniwm_fuzzer name source)
  add_executable(${name} ${source})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${name} PRIVATE ${ARGN})
endfunction()

uniwm_fuzzer(pickle_fuzzer pickle_fuzzer.cpp uniwm_dataset)
# The CDR decoding of every IDL type.
uniwm_fuzzer(cdr_fuzzer cdr_fuzzer.cpp uniwm_idl)
# Each service's request handler, as its node's server calls it.
foreach(service backbone memory tokenizer)
  uniwm_fuzzer(${service}_fuzzer service_fuzzer.cpp uniwm_node_services uniwm_dds)
endforeach()
target_compile_definitions(backbone_fuzzer PRIVATE UNIWM_FUZZ_SERVICE=1 UNIWM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_compile_definitions(memory_fuzzer PRIVATE UNIWM_FUZZ_SERVICE=2 UNIWM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_compile_definitions(tokenizer_fuzzer PRIVATE UNIWM_FUZZ_SERVICE=3 UNIWM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
