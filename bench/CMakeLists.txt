file(GLOB POSA_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(posa_bench ${POSA_BENCH_SOURCES})
target_link_libraries(posa_bench PRIVATE posa benchmark::benchmark benchmark::benchmark_main posa_warnings)

# The partition study is a measurement program, not a microbenchmark: it
# lives in its own directory so that the glob above leaves it out.
add_executable(posa_partition_study ${CMAKE_CURRENT_SOURCE_DIR}/partition_study/partition_study.cpp)
target_link_libraries(posa_partition_study PRIVATE posa posa_warnings)

# How many of a quadratic task's blocks a rank-r factorization machine can show.
add_executable(posa_rank_study ${CMAKE_CURRENT_SOURCE_DIR}/rank_study/rank_study.cpp)
target_link_libraries(posa_rank_study PRIVATE posa posa_warnings)

# The cost of an all-reduce through posa's communicator (run under mpirun).
if(POSA_HAVE_MPI)
  add_executable(posa_allreduce_cost ${CMAKE_CURRENT_SOURCE_DIR}/allreduce/allreduce_cost.cpp)
  target_link_libraries(posa_allreduce_cost PRIVATE posa posa_warnings)
endif()
