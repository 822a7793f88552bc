# uniwm_idl_library(<target> IDLS <file.idl>... [ROS2_IDLS <file.idl>...])
# Generates Fast DDS type support for each IDL with fastddsgen (-replace -cs) into the build
# tree at build time and builds it as one library. ROS2_IDLS get -typeros2 (ROS 2 type names,
# pkg::msg::dds_::Name_). Generated code is never committed.
find_program(FASTDDSGEN fastddsgen REQUIRED)

function(uniwm_idl_library target)
  cmake_parse_arguments(ARG "" "" "IDLS;ROS2_IDLS" ${ARGN})
  set(sources)
  set(include_dirs)
  foreach(idl ${ARG_ROS2_IDLS} ${ARG_IDLS})
    get_filename_component(abs ${idl} ABSOLUTE)
    get_filename_component(stem ${idl} NAME_WE)
    # One folder per IDL: fastddsgen also writes the files of every included IDL, and those
    # copies (without -typeros2) must not replace the real ones. Headers are identical.
    set(out_dir ${CMAKE_CURRENT_BINARY_DIR}/generated/${stem})
    list(APPEND include_dirs ${out_dir})
    set(outputs ${out_dir}/${stem}.h ${out_dir}/${stem}.cxx
                ${out_dir}/${stem}PubSubTypes.h ${out_dir}/${stem}PubSubTypes.cxx)
    set(flags)
    if(idl IN_LIST ARG_ROS2_IDLS)
      set(flags -typeros2)  # must come before the other options in fastddsgen 2.3
    endif()
    add_custom_command(
      OUTPUT ${outputs}
      COMMAND ${CMAKE_COMMAND} -E make_directory ${out_dir}
      COMMAND ${FASTDDSGEN} ${flags} -replace -cs -I ${CMAKE_CURRENT_SOURCE_DIR} -d ${out_dir} ${abs}
      DEPENDS ${abs} ${ARG_ROS2_IDLS}
      COMMENT "fastddsgen ${stem}.idl"
      VERBATIM)
    list(APPEND sources ${out_dir}/${stem}.cxx ${out_dir}/${stem}PubSubTypes.cxx)
  endforeach()
  add_library(${target} STATIC ${sources})
  # Generated code is not ours to warn about.
  target_compile_options(${target} PRIVATE -w)
  target_include_directories(${target} PUBLIC ${include_dirs})
  target_link_libraries(${target} PUBLIC fastcdr fastrtps)
endfunction()
