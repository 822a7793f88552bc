include(GoogleTest)

# uniwm_test(<name> SOURCES ... LIBS ... [LOCK name] [TIMEOUT s]): one GoogleTest binary, each
# test case its own CTest test (killed after TIMEOUT seconds, 120 by default); test cases sharing
# a LOCK never run at the same time.
function(uniwm_test name)
  cmake_parse_arguments(ARG "" "LOCK;TIMEOUT" "SOURCES;LIBS" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 120)
  endif()
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    UNIWM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    UNIWM_SAMPLES_DIR="${UNIWM_SAMPLES_DIR}"
    UNIWM_CLI="$<TARGET_FILE:uniwm>"
    UNIWM_PYTHON="${UNIWM_PYTHON}"
    UNIWM_NODE_MODULES="${UNIWM_NODE_MODULES}")
  set(lock)
  if(ARG_LOCK)
    set(lock RESOURCE_LOCK ${ARG_LOCK})
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${ARG_TIMEOUT} ${lock})
endfunction()

# Debian's interpreter, which has python3-numpy, python3-torch and python3-skimage (a pyenv
# python3 first on PATH would not).
set(UNIWM_PYTHON "/usr/bin/python3" CACHE FILEPATH "Python with numpy/torch/skimage")

# Hugging Face tokenizers for Node.js, the reference for the BPE tests (deploy/test.sh installs it).
set(UNIWM_NODE_MODULES "${PROJECT_BINARY_DIR}/npm/node_modules" CACHE PATH "node_modules with the tokenizers package")

# The real trajectories: $UNIWM_SAMPLES_DIR, else shared/ next to the checkout, else the
# workplace's /work/shared. Tests that need them say so when none is found.
set(_samples_default "")
foreach(candidate "$ENV{UNIWM_SAMPLES_DIR}" "${PROJECT_SOURCE_DIR}/../shared/data/gnm-samples"
                  "${PROJECT_SOURCE_DIR}/shared/data/gnm-samples" "/work/shared/data/gnm-samples")
  if(candidate AND EXISTS "${candidate}/go_stanford" AND NOT _samples_default)
    set(_samples_default "${candidate}")
  endif()
endforeach()
set(UNIWM_SAMPLES_DIR "${_samples_default}" CACHE PATH "gnm-samples folder")
message(STATUS "gnm-samples: ${UNIWM_SAMPLES_DIR}")

uniwm_test(worldmodel_tests
  SOURCES
    worldmodel/safetensors_test.cpp
    worldmodel/mapped_file_test.cpp
    worldmodel/weight_matrix_test.cpp
    worldmodel/action_tokenizer_test.cpp
    worldmodel/vocabulary_test.cpp
    worldmodel/patch_vq_tokenizer_test.cpp
    worldmodel/chameleon_vqgan_test.cpp
    worldmodel/anole_layout_test.cpp
    worldmodel/peft_adapter_test.cpp
    worldmodel/official_prompt_test.cpp
    worldmodel/bpe_tokenizer_test.cpp
    worldmodel/transformer_test.cpp
    worldmodel/generation_test.cpp
    worldmodel/backprop_test.cpp
    worldmodel/optimizer_test.cpp
    worldmodel/quantize_test.cpp
    worldmodel/average_folder_test.cpp
    worldmodel/prefix_cache_test.cpp
    worldmodel/codebook_embeddings_test.cpp
  LIBS uniwm_worldmodel)

# The BF16 fallback, on a CPU capped below AVX-512 BF16 by oneDNN's own switch.
add_test(NAME WeightMatrix.Bf16FallbackOnACpuCappedBelowAvx512Bf16
         COMMAND worldmodel_tests --gtest_filter=WeightMatrix.WithoutBf16InstructionsBf16PrecisionFallsBackToF32)
set_tests_properties(WeightMatrix.Bf16FallbackOnACpuCappedBelowAvx512Bf16 PROPERTIES ENVIRONMENT "ONEDNN_MAX_CPU_ISA=AVX512_CORE" TIMEOUT 60
                     FAIL_REGULAR_EXPRESSION "SKIPPED|No tests ran")

uniwm_test(idl_tests SOURCES idl/idl_test.cpp LIBS uniwm_idl)
uniwm_test(cli_tests SOURCES cli/cli_test.cpp LIBS uniwm_worldmodel)
add_dependencies(cli_tests uniwm)
add_dependencies(worldmodel_tests uniwm)

uniwm_test(dataset_tests SOURCES dataset/dataset_test.cpp LIBS uniwm_dataset)
uniwm_test(sim_tests SOURCES sim/sim_test.cpp LIBS uniwm_sim)
uniwm_test(memory_tests SOURCES memory/memory_test.cpp memory/memory_log_test.cpp LIBS uniwm_memory)
# The memory log's crash-consistency campaign (the long runs: docs/RELIABILITY.md), and a short run of it.
add_executable(memory_log_campaign memory/memory_log_campaign.cpp)
target_link_libraries(memory_log_campaign PRIVATE uniwm_memory)
set(_campaign_dir "${CMAKE_CURRENT_BINARY_DIR}/memory_log_campaign_runs")
add_test(NAME MemoryLogCampaign.KilledWritersAndDamagedCopiesLoseNoAcknowledgedEntry
         COMMAND bash -c "rm -rf '${_campaign_dir}' && '$<TARGET_FILE:memory_log_campaign>' kills '${_campaign_dir}' 40 1 && '$<TARGET_FILE:memory_log_campaign>' damage '${_campaign_dir}/memory-0.log' 300 1")
set_tests_properties(MemoryLogCampaign.KilledWritersAndDamagedCopiesLoseNoAcknowledgedEntry PROPERTIES TIMEOUT 120)
uniwm_test(planner_tests SOURCES planner/metrics_test.cpp planner/rollout_test.cpp planner/trainer_test.cpp planner/probes_test.cpp planner/augmentation_test.cpp planner/evaluation_test.cpp planner/official_style_test.cpp planner/imagined_views_test.cpp planner/orderings_test.cpp planner/shipped_configs_test.cpp planner/progress_line_test.cpp planner/imagined_goal_copy_test.cpp LIBS uniwm_planner uniwm_sim)
add_dependencies(planner_tests uniwm)

# The distributed system: real node processes on loopback (a domain id per test).
# Each distributed test runs five node processes: one at a time, so two never share the cores.
# Several navigations end to end per test: 300 s, for a machine that is busy with more.
uniwm_test(components_tests SOURCES components/kv_blocks_test.cpp components/node_services_test.cpp components/distributed_test.cpp components/anole_navigation_test.cpp LIBS uniwm_node_services uniwm_dds uniwm_memory uniwm_recording
  LOCK dds_nodes TIMEOUT 300)
target_compile_definitions(components_tests PRIVATE UNIWM_NODE_DIR="$<TARGET_FILE_DIR:uniwm-backbone>")
add_dependencies(components_tests uniwm uniwm-backbone uniwm-memory uniwm-tokenizer uniwm-logger uniwm-gateway uniwm-planner)
# The nodes on hosts of their own: network namespaces on a bridge (tests/net/hosts.sh, root
# only), under packet loss, bandwidth limits, a partition and a host's loss.
uniwm_test(net_tests SOURCES net/multi_host_test.cpp LIBS uniwm_worldmodel LOCK dds_nodes TIMEOUT 300)
target_compile_definitions(net_tests PRIVATE UNIWM_NODE_DIR="$<TARGET_FILE_DIR:uniwm-backbone>")
add_dependencies(net_tests uniwm uniwm-backbone uniwm-memory uniwm-tokenizer uniwm-logger uniwm-gateway uniwm-planner)
# DDS Security on loopback: identities, governance and permissions from deploy/security/.
uniwm_test(security_tests SOURCES security/security_test.cpp LIBS uniwm_recording LOCK dds_nodes TIMEOUT 300)
target_compile_definitions(security_tests PRIVATE UNIWM_NODE_DIR="$<TARGET_FILE_DIR:uniwm-backbone>")
add_dependencies(security_tests uniwm uniwm-backbone uniwm-memory uniwm-tokenizer uniwm-logger uniwm-gateway uniwm-planner)
# The participant alone (no node processes): QoS profiles, shared-memory port ids.
uniwm_test(dds_tests SOURCES components/participant_test.cpp components/server_presence_test.cpp LIBS uniwm_dds)
uniwm_test(recording_tests SOURCES recording/mcap_test.cpp LIBS uniwm_recording)
uniwm_test(gateway_tests SOURCES gateway/visited_space_test.cpp gateway/episode_tracker_test.cpp LIBS uniwm_gateway)
