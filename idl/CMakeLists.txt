uniwm_idl_library(uniwm_idl ROS2_IDLS Ros2Msgs.idl IDLS Uniwm.idl)
