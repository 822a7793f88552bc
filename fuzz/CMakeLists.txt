# libFuzzer targets (clang, -DUNIWM_FUZZ=ON; see fuzz/README.md).
function(uniwm_fuzzer name source)
  add_executable(${name} ${source})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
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
# Seeds from a recording of real traffic (fuzz/run.sh records one episode and runs this).
add_executable(fuzz_seed_corpus seed_corpus.cpp)
target_link_libraries(fuzz_seed_corpus PRIVATE uniwm_idl uniwm_recording)
target_include_directories(fuzz_seed_corpus PRIVATE ${PROJECT_SOURCE_DIR})
