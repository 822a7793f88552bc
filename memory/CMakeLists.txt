# The memory library arrives with its issue; the target exists so the layout and link graph are fixed.
add_library(uniwm_memory INTERFACE)
target_link_libraries(uniwm_memory INTERFACE uniwm_worldmodel)
