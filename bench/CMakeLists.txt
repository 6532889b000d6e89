# Benchmarks: bench/run drives ccap-bench (the whole-pipeline accuracy / effort / speed report,
# docs/benchmarks.md); ccap-bench-kernels holds Google Benchmark microbenchmarks of the hot kernels.
add_library(ccap_bench_core STATIC metrics.cpp baselines.cpp process.cpp truth.cpp report.cpp)
target_include_directories(ccap_bench_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# The LK baseline is the solve's own LK step (lib/src/solver/flow_tracks.hpp, a private header).
target_include_directories(ccap_bench_core PRIVATE ${PROJECT_SOURCE_DIR}/lib/src)
target_link_libraries(ccap_bench_core PUBLIC ccap ccap_synth PRIVATE ccap_warnings)

add_executable(ccap-bench ccap_bench.cpp)
target_link_libraries(ccap-bench PRIVATE ccap_bench_core CLI11::CLI11 OpenImageIO::OpenImageIO ccap_warnings)
target_compile_definitions(ccap-bench PRIVATE
  CCAP_BENCH_TOOLS_DIR="$<TARGET_FILE_DIR:ccap-label>"
  CCAP_BENCH_KERNELS="$<TARGET_FILE_DIR:ccap-label>/../bench/ccap-bench-kernels"
  CCAP_BENCH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The stages it times are the real tools; bench/run builds them separately so that one tool that
# does not build is reported as missing instead of stopping the benchmark.

find_package(benchmark QUIET)
if(benchmark_FOUND)
  # Other modules may add their own kernels as bench/bench_<module>.cpp (no main()).
  file(GLOB module_kernels CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
  add_executable(ccap-bench-kernels kernels.cpp ${module_kernels})
  target_link_libraries(ccap-bench-kernels PRIVATE ccap ccap_synth benchmark::benchmark ccap_warnings)
  add_dependencies(ccap-bench ccap-bench-kernels)
else()
  message(STATUS "Google Benchmark not found: ccap-bench-kernels is not built")
endif()

# tests/test_bench.cpp checks the metrics and the truth readers; it links the bench core when the test suite is built.
if(TARGET test_bench)
  target_link_libraries(test_bench PRIVATE ccap_bench_core)
  add_dependencies(test_bench ccap-label)  # it labels a shared shot into a scratch folder
endif()

# Re-solve latency of ccap-edit's warm SolveSession (docs/benchmarks.md, "Re-solve latency (ccap-edit)").
add_executable(ccap-bench-resolve resolve_latency.cpp)
target_link_libraries(ccap-bench-resolve PRIVATE ccap ccap_synth CLI11::CLI11 ccap_warnings)
