find_package(GTest REQUIRED)
include(GoogleTest)

file(GLOB POSA_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(posa_tests ${POSA_TEST_SOURCES})
target_link_libraries(posa_tests PRIVATE posa GTest::gtest GTest::gtest_main posa_warnings)
target_compile_definitions(posa_tests PRIVATE POSA_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
                                              POSA_CLI_PATH="$<TARGET_FILE:posa_cli>")
add_dependencies(posa_tests posa_cli)
gtest_discover_tests(posa_tests DISCOVERY_TIMEOUT 60)

# The allocation-counting test replaces the C allocator, which the
# sanitizers replace too: only in builds without them.
if(NOT POSA_SANITIZE)
  add_executable(posa_alloc_tests alloc/test_no_allocation.cpp)
  target_link_libraries(posa_alloc_tests PRIVATE posa GTest::gtest GTest::gtest_main posa_warnings)
  gtest_discover_tests(posa_alloc_tests DISCOVERY_TIMEOUT 60)
endif()
