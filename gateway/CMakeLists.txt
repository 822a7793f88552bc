# The gateway library arrives with its issue; the target exists so the layout and link graph are fixed.
add_library(uniwm_gateway INTERFACE)
target_link_libraries(uniwm_gateway INTERFACE uniwm_worldmodel)
