cmake_minimum_required(VERSION 3.25)
project(posa VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(POSA_NATIVE "Optimise for the building machine's CPU (-march=native)" ON)
option(POSA_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(POSA_BUILD_TESTS "Build the unit tests" ON)
option(POSA_BUILD_BENCH "Build the Google Benchmark microbenchmarks" ON)
option(POSA_WITH_MPI "Data-parallel training across processes with MPI (when MPI is found)" ON)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
# Debian's mujocoConfig.cmake names an include directory that its package
# does not ship (libqhull_r), which makes the imported target unusable; the
# header and library are all posa needs.
find_path(MUJOCO_INCLUDE_DIR mujoco/mujoco.h REQUIRED)
find_library(MUJOCO_LIBRARY mujoco REQUIRED)
add_library(posa_mujoco INTERFACE)
target_include_directories(posa_mujoco SYSTEM INTERFACE ${MUJOCO_INCLUDE_DIR})
target_link_libraries(posa_mujoco INTERFACE ${MUJOCO_LIBRARY})
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
if(POSA_WITH_MPI)
  # The C API only (Open MPI's C++ bindings are deprecated).
  set(MPI_CXX_SKIP_MPICXX ON)
  find_package(MPI COMPONENTS CXX)
endif()
set(POSA_HAVE_MPI OFF)
if(POSA_WITH_MPI AND MPI_CXX_FOUND)
  set(POSA_HAVE_MPI ON)
endif()
message(STATUS "posa: MPI ${POSA_HAVE_MPI}")

add_library(posa_warnings INTERFACE)
target_compile_options(posa_warnings INTERFACE -Wall -Wextra -Wpedantic -Werror)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # GCC 12 reports a false "may be used uninitialized" inside its own
  # avx512fintrin.h when Eigen's AVX-512 kernels are inlined.
  target_compile_options(posa_warnings INTERFACE -Wno-maybe-uninitialized)
endif()

add_library(posa_flags INTERFACE)
if(POSA_NATIVE)
  target_compile_options(posa_flags INTERFACE -march=native)
endif()
if(POSA_SANITIZE)
  target_compile_options(posa_flags INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer
                                              -fno-sanitize-recover=undefined)
  target_link_options(posa_flags INTERFACE -fsanitize=address,undefined)
endif()
# Eigen must not spawn its own threads: posa schedules work itself.
target_compile_definitions(posa_flags INTERFACE EIGEN_DONT_PARALLELIZE)

add_subdirectory(src)
add_subdirectory(apps/posa)

if(POSA_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(POSA_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
