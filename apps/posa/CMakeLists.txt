file(GLOB POSA_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(posa_cli ${POSA_APP_SOURCES})
# The whole library, with its symbols exported: environment plugins
# (posa/env/plugin.hpp) take posa's code from the executable that loads them.
set_target_properties(posa_cli PROPERTIES OUTPUT_NAME posa ENABLE_EXPORTS ON)
if(POSA_UNITY_BUILD)
  set_target_properties(posa_cli PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)
endif()
target_link_libraries(posa_cli PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,posa>" CLI11::CLI11 posa_warnings)

# The tuned settings of each task (configs/tuned/<task>.toml), compiled in
# for `posa train --tuned`, so that an installed posa has them. A changed
# file configures again (CMAKE_CONFIGURE_DEPENDS), so the text is current.
file(GLOB POSA_TUNED_CONFIGS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/configs/tuned/*.toml)
set(POSA_TUNED_TABLE "")
foreach(config ${POSA_TUNED_CONFIGS})
  set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${config})
  get_filename_component(task ${config} NAME_WLE)
  file(READ ${config} text)
  string(FIND "${text}" ")posa_tuned\"" clash)
  if(NOT clash EQUAL -1)
    message(FATAL_ERROR "${config} contains the string that ends its embedded text")
  endif()
  string(APPEND POSA_TUNED_TABLE "      {\"${task}\", R\"posa_tuned(${text})posa_tuned\"},\n")
endforeach()
configure_file(${CMAKE_CURRENT_SOURCE_DIR}/tuned_configs.cpp.in
               ${CMAKE_CURRENT_BINARY_DIR}/tuned_configs.cpp @ONLY)
target_sources(posa_cli PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/tuned_configs.cpp)
target_include_directories(posa_cli PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
