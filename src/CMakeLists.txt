configure_file(${PROJECT_SOURCE_DIR}/cmake/version.hpp.in ${PROJECT_BINARY_DIR}/generated/posa/version.hpp @ONLY)

file(GLOB_RECURSE POSA_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT POSA_HAVE_MPI)
  list(FILTER POSA_SOURCES EXCLUDE REGEX "/dist/mpi_[^/]*\\.cpp$")
endif()

# The headers and what they need, for the library and for plugins (which
# are built against the headers and take posa's code from the program that
# loads them: posa/env/plugin.hpp).
add_library(posa_headers INTERFACE)
set_target_properties(posa_headers PROPERTIES EXPORT_NAME plugin)
target_include_directories(posa_headers INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include> $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/generated>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(posa_headers INTERFACE Eigen3::Eigen nlohmann_json::nlohmann_json posa_abi
  $<BUILD_INTERFACE:posa_mujoco> $<INSTALL_INTERFACE:posa::mujoco>)
if(POSA_HAVE_MPI)
  target_compile_definitions(posa_headers INTERFACE POSA_HAVE_MPI)
endif()

# Position-independent, so that it links into shared objects (Python
# modules); without semantic interposition, so that the code is the same as
# an executable's (calls inside the library stay direct and inlinable).
add_library(posa STATIC ${POSA_SOURCES})
set_target_properties(posa PROPERTIES POSITION_INDEPENDENT_CODE ON)
if(POSA_UNITY_BUILD)
  set_target_properties(posa PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)
endif()
target_compile_options(posa PRIVATE -fno-semantic-interposition)
target_link_libraries(posa
  PUBLIC posa_headers Threads::Threads ${CMAKE_DL_LIBS}
  PRIVATE $<BUILD_INTERFACE:posa_warnings>)
target_compile_definitions(posa PRIVATE
  POSA_MODEL_DIR_FROM_BIN="${POSA_MODEL_DIR_FROM_BIN}"
  POSA_INSTALLED_MODEL_DIR="${CMAKE_INSTALL_FULL_DATADIR}/posa/models")
if(POSA_HAVE_MPI)
  target_link_libraries(posa PUBLIC MPI::MPI_CXX)
endif()
add_library(posa::posa ALIAS posa)
add_library(posa::plugin ALIAS posa_headers)

# The models beside the build tree's executables, where an installed posa
# has them (share/posa/models).
add_custom_target(posa_models ALL
  COMMAND ${CMAKE_COMMAND} -E copy_directory ${PROJECT_SOURCE_DIR}/models
          ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}/${POSA_MODEL_DIR_FROM_BIN}
  COMMENT "Copying the models beside the executables")
add_dependencies(posa posa_models)
