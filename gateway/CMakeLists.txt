# OctoMap visited-space recorder (DDS-free); the uniwm-gateway node adapts it to DDS.
find_package(octomap REQUIRED)
add_library(uniwm_gateway STATIC visited_space.cpp episode_tracker.cpp navigation_request.cpp)
target_include_directories(uniwm_gateway PUBLIC ${PROJECT_SOURCE_DIR} ${OCTOMAP_INCLUDE_DIRS})
target_link_libraries(uniwm_gateway PUBLIC uniwm_worldmodel ${OCTOMAP_LIBRARIES})
