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
option(POSA_WITH_PYTHON "The Python package (when Python 3 and pybind11 are found)" ON)
# The library's sources compiled eight to a translation unit: a build from
# scratch under the CI's sanitizer flags takes 166 s instead of 271 s on 2
# cores (each header is parsed and each template instantiated once per
# batch). OFF rebuilds less after a one-file change.
option(POSA_UNITY_BUILD "Compile the library's sources in batches (unity build)" ON)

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
# Every target of this build takes its flags; the installed package
# passes none of them on (a consumer compiles with its own).
target_link_libraries(posa_warnings INTERFACE posa_flags)

# What every program that includes posa's headers must agree on, installed
# with the package (posa::abi):
# - Eigen must not spawn its own threads: posa schedules work itself.
# - One alignment of Eigen's storage whatever the instruction set: by
#   default it follows -march (64 bytes with AVX-512, 16 without), and a
#   consumer compiled without posa's -march=native would then allocate and
#   free posa's matrices with a different aligned allocator, corrupting
#   the heap, and lay out fixed-size members differently.
add_library(posa_abi INTERFACE)
set_target_properties(posa_abi PROPERTIES EXPORT_NAME abi)
target_compile_definitions(posa_abi INTERFACE EIGEN_DONT_PARALLELIZE EIGEN_MAX_ALIGN_BYTES=64
                                              EIGEN_MAX_STATIC_ALIGN_BYTES=64)

include(GNUInstallDirs)
# Models are found relative to the running executable (bin/ -> this path),
# in the build tree and after installation alike.
file(RELATIVE_PATH POSA_MODEL_DIR_FROM_BIN ${CMAKE_INSTALL_FULL_BINDIR}
     ${CMAKE_INSTALL_FULL_DATADIR}/posa/models)

add_subdirectory(src)
add_subdirectory(apps/posa)

# Python: Debian's interpreter, whose numpy and pybind11 come with it (an
# interpreter of its own earlier on PATH would lack them). Not in the
# sanitizer build: an instrumented module needs the sanitizer runtime
# preloaded into the interpreter.
set(POSA_HAVE_PYTHON OFF)
if(POSA_WITH_PYTHON AND NOT POSA_SANITIZE)
  if(NOT Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python3_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(Python3 COMPONENTS Interpreter Development.Module)
  if(Python3_FOUND)
    execute_process(COMMAND ${Python3_EXECUTABLE} -c "import pybind11; print(pybind11.get_cmake_dir())"
                    OUTPUT_VARIABLE POSA_PYBIND11_DIR OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
    find_package(pybind11 2.10 CONFIG HINTS ${POSA_PYBIND11_DIR})
    if(pybind11_FOUND)
      set(POSA_HAVE_PYTHON ON)
    endif()
  endif()
endif()
message(STATUS "posa: Python ${POSA_HAVE_PYTHON}")
include(cmake/install.cmake)

if(POSA_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
  # Install, build the example against the installed package, run it. The
  # sanitizer build is left out: its library needs the sanitizer runtime
  # in every consumer, which an installed package does not impose.
  if(NOT POSA_SANITIZE)
    add_test(NAME install.example COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/test-install.sh
                                          ${PROJECT_BINARY_DIR})
    set_tests_properties(install.example PROPERTIES TIMEOUT 900)
  endif()
endif()
if(POSA_HAVE_PYTHON)
  add_subdirectory(python)
endif()
if(POSA_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
