add_library(uniwm_planner STATIC action_prompt.cpp augmentation.cpp evaluation.cpp sim_views.cpp stop_probe.cpp action_probe.cpp goal_views.cpp token_probe.cpp step_strategy.cpp probe_tasks.cpp local_components.cpp metrics.cpp rollout.cpp model_bundle.cpp trainer.cpp training_sequences.cpp)
target_link_libraries(uniwm_planner PUBLIC uniwm_worldmodel uniwm_dataset uniwm_memory uniwm_sim)
