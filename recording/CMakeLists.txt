# Recording formats (DDS-free): MCAP.
add_library(uniwm_recording STATIC mcap.cpp)
target_include_directories(uniwm_recording PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uniwm_recording PUBLIC uniwm_worldmodel)
