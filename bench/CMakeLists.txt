# Benchmarks: bench/run drives ccap-bench (whole-pipeline accuracy/speed table); ccap-bench-kernels
# holds Google Benchmark microbenchmarks of the hot kernels.
file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
