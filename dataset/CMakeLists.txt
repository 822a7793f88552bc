add_library(uniwm_dataset STATIC pickle.cpp pickle_writer.cpp preprocess.cpp trajectory.cpp)
target_link_libraries(uniwm_dataset PUBLIC uniwm_worldmodel)
