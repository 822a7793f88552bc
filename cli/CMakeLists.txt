# The options shared by the CLI and the nodes that run evaluations or fuse memory.
add_library(uniwm_cli_options STATIC eval_options.cpp)
target_include_directories(uniwm_cli_options PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uniwm_cli_options PUBLIC uniwm_planner CLI11::CLI11)

add_executable(uniwm main.cpp cmd_dataset.cpp cmd_eval.cpp cmd_imagine.cpp cmd_inspect.cpp cmd_memory_log.cpp cmd_metrics.cpp cmd_model.cpp cmd_navigate.cpp cmd_replay.cpp cmd_request.cpp cmd_sim.cpp cmd_text.cpp cmd_tokenizer.cpp cmd_train.cpp io_util.cpp)
target_link_libraries(uniwm PRIVATE uniwm_worldmodel uniwm_dataset uniwm_sim uniwm_planner uniwm_remote_navigation uniwm_replay uniwm_cli_options CLI11::CLI11)
