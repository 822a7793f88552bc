add_executable(pickle_fuzzer pickle_fuzzer.cpp)
target_compile_options(pickle_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_options(pickle_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined)
target_link_libraries(pickle_fuzzer PRIVATE uniwm_dataset)
