add_library(uniwm_sim STATIC generator.cpp navigation.cpp renderer.cpp textures.cpp world.cpp)
target_link_libraries(uniwm_sim PUBLIC uniwm_dataset)
