find_package(ZLIB REQUIRED)
add_library(uniwm_memory STATIC hierarchical_memory.cpp memory_log.cpp)
target_link_libraries(uniwm_memory PUBLIC uniwm_worldmodel PRIVATE ZLIB::ZLIB)
