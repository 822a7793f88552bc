# The planner library arrives with its issue; the target exists so the layout and link graph are fixed.
add_library(uniwm_planner INTERFACE)
target_link_libraries(uniwm_planner INTERFACE uniwm_worldmodel)
