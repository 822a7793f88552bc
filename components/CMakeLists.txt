# One folder per DDS node process; each node is a thin adapter from DDS to a library.
# common/: the participant, typed endpoints, request/reply, KV blocks and the remote
# implementations of the rollout's interfaces (used by the planner and the CLI).
add_library(uniwm_dds STATIC
  common/participant.cpp
  common/shm_ports.cpp
  common/kv_blocks.cpp
  common/kv_provenance.cpp
  common/service.cpp
  common/conversions.cpp
  common/remote_components.cpp
  common/node_runtime.cpp
  common/raw_type.cpp)
target_include_directories(uniwm_dds PUBLIC ${PROJECT_SOURCE_DIR})
# Where the endpoint QoS profiles are when neither --qos-profiles nor UNIWM_QOS_PROFILES names them.
target_compile_definitions(uniwm_dds PRIVATE UNIWM_DEFAULT_QOS_PROFILES="${PROJECT_SOURCE_DIR}/deploy/fastdds/qos.xml")
target_link_libraries(uniwm_dds PUBLIC uniwm_idl uniwm_planner uniwm_gateway CLI11::CLI11 Threads::Threads)

add_library(uniwm_node_services STATIC
  backbone/backbone_service.cpp
  memory/memory_service.cpp
  tokenizer/tokenizer_service.cpp
  logger/recorder.cpp)
target_link_libraries(uniwm_node_services PUBLIC uniwm_dds uniwm_memory uniwm_recording)

foreach(node backbone memory tokenizer logger)
  add_executable(uniwm-${node} ${node}/main.cpp)
  target_link_libraries(uniwm-${node} PRIVATE uniwm_node_services)
endforeach()
target_link_libraries(uniwm-memory PRIVATE uniwm_cli_options)

add_library(uniwm_remote_navigation STATIC planner/remote_navigation.cpp planner/navigation_service.cpp)
target_link_libraries(uniwm_remote_navigation PUBLIC uniwm_dds)
add_executable(uniwm-planner planner/main.cpp)
target_link_libraries(uniwm-planner PRIVATE uniwm_remote_navigation uniwm_cli_options)

add_executable(uniwm-gateway gateway/main.cpp)
target_link_libraries(uniwm-gateway PRIVATE uniwm_dds uniwm_gateway)

add_library(uniwm_replay STATIC replay/replayer.cpp replay/verifier.cpp)
target_link_libraries(uniwm_replay PUBLIC uniwm_dds uniwm_recording)
