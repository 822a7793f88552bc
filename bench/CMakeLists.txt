add_executable(backbone_bench backbone_bench.cpp)
target_link_libraries(backbone_bench PRIVATE uniwm_worldmodel benchmark::benchmark)
add_executable(sim_bench sim_bench.cpp)
target_link_libraries(sim_bench PRIVATE uniwm_sim benchmark::benchmark)
