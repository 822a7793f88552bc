# uniwm_idl_library(<target> IDLS <file.idl>...)
# Generates Fast DDS type support for each IDL with fastddsgen (-replace -cs) into the build
# tree at build time and builds it as one library. Generated code is never committed.
find_program(FASTDDSGEN fastddsgen REQUIRED)

function(uniwm_idl_library target)
  cmake_parse_arguments(ARG "" "" "IDLS" ${ARGN})
  set(out_dir ${CMAKE_CURRENT_BINARY_DIR}/generated)
  set(sources)
  foreach(idl ${ARG_IDLS})
    get_filename_component(abs ${idl} ABSOLUTE)
    get_filename_component(stem ${idl} NAME_WE)
    set(outputs ${out_dir}/${stem}.h ${out_dir}/${stem}.cxx
                ${out_dir}/${stem}PubSubTypes.h ${out_dir}/${stem}PubSubTypes.cxx)
    add_custom_command(
      OUTPUT ${outputs}
      COMMAND ${CMAKE_COMMAND} -E make_directory ${out_dir}
      COMMAND ${FASTDDSGEN} -replace -cs -I ${CMAKE_CURRENT_SOURCE_DIR} -d ${out_dir} ${abs}
      DEPENDS ${abs}
      COMMENT "fastddsgen ${stem}.idl"
      VERBATIM)
    list(APPEND sources ${out_dir}/${stem}.cxx ${out_dir}/${stem}PubSubTypes.cxx)
  endforeach()
  add_library(${target} STATIC ${sources})
  # Generated code is not ours to warn about.
  target_compile_options(${target} PRIVATE -w)
  target_include_directories(${target} PUBLIC ${out_dir})
  target_link_libraries(${target} PUBLIC fastcdr fastrtps)
endfunction()
