configure_file(${PROJECT_SOURCE_DIR}/cmake/version.hpp.in ${PROJECT_BINARY_DIR}/generated/posa/version.hpp @ONLY)

file(GLOB_RECURSE POSA_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT POSA_HAVE_MPI)
  list(FILTER POSA_SOURCES EXCLUDE REGEX "/dist/mpi_[^/]*\\.cpp$")
endif()
add_library(posa STATIC ${POSA_SOURCES})
target_include_directories(posa PUBLIC ${PROJECT_SOURCE_DIR}/include ${PROJECT_BINARY_DIR}/generated)
target_link_libraries(posa
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json Threads::Threads posa_mujoco posa_flags
  PRIVATE posa_warnings)
target_compile_definitions(posa PUBLIC POSA_MODEL_DIR="${PROJECT_SOURCE_DIR}/models")
if(POSA_HAVE_MPI)
  target_link_libraries(posa PUBLIC MPI::MPI_CXX)
  target_compile_definitions(posa PUBLIC POSA_HAVE_MPI)
endif()
