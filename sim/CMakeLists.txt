add_library(uniwm_sim STATIC driving.cpp generator.cpp navigation.cpp renderer.cpp textures.cpp world.cpp)
target_link_libraries(uniwm_sim PUBLIC uniwm_dataset)
