uniwm_idl_library(uniwm_idl ROS2_IDLS Ros2Msgs.idl IDLS Uniwm.idl)

# The IDL text itself, for recorders (MCAP schemas with encoding omgidl).
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/Ros2Msgs.idl UNIWM_ROS2_IDL)
file(READ ${CMAKE_CURRENT_SOURCE_DIR}/Uniwm.idl UNIWM_OWN_IDL)
string(REPLACE "#include \"Ros2Msgs.idl\"" "" UNIWM_OWN_IDL "${UNIWM_OWN_IDL}")
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/idl_text.h.in ${CMAKE_CURRENT_BINARY_DIR}/generated/text/idl_text.h @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS Ros2Msgs.idl Uniwm.idl idl_text.h.in)
target_include_directories(uniwm_idl PUBLIC ${CMAKE_CURRENT_BINARY_DIR}/generated/text)
