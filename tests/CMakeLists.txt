find_package(GTest REQUIRED)
include(GoogleTest)

# Environment plugins of the tests (posa/env/plugin.hpp): built against the
# headers only, as a user's are.
set(POSA_TEST_PLUGINS broken_env duplicate_id wrong_abi no_entry)
foreach(plugin ${POSA_TEST_PLUGINS})
  add_library(posa_test_${plugin} MODULE plugins/${plugin}_plugin.cpp)
  target_link_libraries(posa_test_${plugin} PRIVATE posa::plugin posa_warnings)
endforeach()

file(GLOB POSA_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(posa_tests ${POSA_TEST_SOURCES})
# Loads the test plugins, so it exports the whole library as posa does.
set_target_properties(posa_tests PROPERTIES ENABLE_EXPORTS ON)
target_link_libraries(posa_tests PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,posa>" GTest::gtest
                                         GTest::gtest_main posa_warnings)
target_compile_definitions(posa_tests PRIVATE POSA_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
                                              POSA_CLI_PATH="$<TARGET_FILE:posa_cli>"
                                              POSA_TEST_PLUGIN_DIR="$<TARGET_FILE_DIR:posa_test_broken_env>")
add_dependencies(posa_tests posa_cli)
# The headers every test file parses, compiled once: about 2 s of compiler
# time less per test file (test_gae.cpp 6.9 s to 5.1 s, test_spec.cpp
# 28.2 s to 24.8 s), which the release and the sanitizer builds both pay.
target_precompile_headers(posa_tests PRIVATE <gtest/gtest.h> <Eigen/Dense> <nlohmann/json.hpp>
                          <functional> <string> <vector>)
if(POSA_UNITY_BUILD)
  # Four test files to a translation unit (see POSA_UNITY_BUILD).
  set_target_properties(posa_tests PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 4)
endif()
foreach(plugin ${POSA_TEST_PLUGINS})
  add_dependencies(posa_tests posa_test_${plugin})
endforeach()
if(POSA_SANITIZE)
  # Fewer repeats of the slowest process-level loops (test_fault_injection.cpp).
  target_compile_definitions(posa_tests PRIVATE POSA_TESTS_SANITIZED)
  # Leaks inside system libraries the tests load (lsan.supp says which).
  gtest_discover_tests(posa_tests DISCOVERY_TIMEOUT 60
    PROPERTIES ENVIRONMENT "LSAN_OPTIONS=suppressions=${CMAKE_CURRENT_SOURCE_DIR}/lsan.supp")
else()
  gtest_discover_tests(posa_tests DISCOVERY_TIMEOUT 60)
endif()

# The allocation-counting test replaces the C allocator, which the
# sanitizers replace too: only in builds without them.
if(NOT POSA_SANITIZE)
  add_executable(posa_alloc_tests alloc/test_no_allocation.cpp)
  target_link_libraries(posa_alloc_tests PRIVATE posa GTest::gtest GTest::gtest_main posa_warnings)
  gtest_discover_tests(posa_alloc_tests DISCOVERY_TIMEOUT 60)
endif()

# Distributed training, on one machine with 2 ranks over shared memory and
# loopback (builds with MPI only; Open MPI's own allocations would be
# reported by the sanitizer build, which is built without MPI).
if(POSA_HAVE_MPI AND NOT POSA_SANITIZE)
  set(POSA_MPIRUN_FLAGS --allow-run-as-root --oversubscribe --mca btl self,vader
                        --mca btl_vader_single_copy_mechanism none)
  add_executable(posa_mpi_tests mpi/test_mpi_training.cpp)
  target_link_libraries(posa_mpi_tests PRIVATE posa GTest::gtest posa_warnings)
  add_test(NAME mpi.training COMMAND ${MPIEXEC_EXECUTABLE} ${POSA_MPIRUN_FLAGS} -np 2
                                     $<TARGET_FILE:posa_mpi_tests>)
  set_tests_properties(mpi.training PROPERTIES TIMEOUT 600 PROCESSORS 2)

  list(JOIN POSA_MPIRUN_FLAGS " " POSA_MPIRUN_FLAGS_TEXT)
  add_executable(posa_mpi_cli_tests mpi/test_mpi_cli.cpp)
  target_link_libraries(posa_mpi_cli_tests PRIVATE posa GTest::gtest GTest::gtest_main posa_warnings)
  target_compile_definitions(posa_mpi_cli_tests PRIVATE POSA_CLI_PATH="$<TARGET_FILE:posa_cli>"
                             POSA_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
                             POSA_MPIRUN="${MPIEXEC_EXECUTABLE} ${POSA_MPIRUN_FLAGS_TEXT}")
  add_dependencies(posa_mpi_cli_tests posa_cli)
  gtest_discover_tests(posa_mpi_cli_tests DISCOVERY_TIMEOUT 60 PROPERTIES PROCESSORS 2)
endif()
